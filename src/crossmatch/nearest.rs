//! Mutual nearest-neighbour matching in the tangent plane (science.md 8.1 step 3).

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A 2-D point set with a k-d tree over it. Empty sets are allowed and match nothing.
pub struct PointTree {
    tree: Option<ImmutableKdTree<f64, 2>>,
}

impl PointTree {
    pub fn new(points: &[[f64; 2]]) -> Self {
        let tree = if points.is_empty() {
            None
        } else {
            ImmutableKdTree::<f64, 2>::new_from_slice(points).ok()
        };
        PointTree { tree }
    }

    /// Index and distance of the nearest point and the distance of the second nearest
    /// (infinite when there is none).
    pub fn nearest_two(&self, p: &[f64; 2]) -> Option<(usize, f64, f64)> {
        let tree = self.tree.as_ref()?;
        let two = NonZeroUsize::new(2)?;
        let res = tree
            .query(p)
            .nearest_n::<SquaredEuclidean<f64>>(two)
            .execute();
        let first = res.first()?;
        let second = res.get(1).map_or(f64::INFINITY, |r| r.distance.sqrt());
        Some((first.item as usize, first.distance.sqrt(), second))
    }

    pub fn nearest(&self, p: &[f64; 2]) -> Option<(usize, f64)> {
        let tree = self.tree.as_ref()?;
        let r = tree
            .query(p)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Some((r.item as usize, r.distance.sqrt()))
    }

    /// Indices of all points within `radius` of `p`.
    pub fn within(&self, p: &[f64; 2], radius: f64) -> Vec<usize> {
        match self.tree.as_ref() {
            None => Vec::new(),
            Some(tree) => tree
                .query(p)
                .within::<SquaredEuclidean<f64>>(radius * radius)
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect(),
        }
    }
}

/// One detection-catalogue pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    pub det: usize,
    pub cat: usize,
    /// Separation in the units of the points.
    pub dist: f64,
}

/// Pairs (detection, catalogue star) such that the catalogue star is the detection's nearest
/// within `radius`, no second catalogue star lies within `radius` of the detection, and the
/// detection is the catalogue star's nearest detection (mutual). Sorted by detection index.
pub fn mutual_matches(
    det: &[[f64; 2]],
    cat_tree: &PointTree,
    cat: &[[f64; 2]],
    radius: f64,
) -> Vec<Pair> {
    let det_tree = PointTree::new(det);
    let mut out = Vec::new();
    for (i, p) in det.iter().enumerate() {
        let Some((j, d1, d2)) = cat_tree.nearest_two(p) else {
            continue;
        };
        if d1 > radius || d2 <= radius {
            continue;
        }
        match det_tree.nearest(&cat[j]) {
            Some((back, _)) if back == i => out.push(Pair {
                det: i,
                cat: j,
                dist: d1,
            }),
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutual_and_unique_rules() {
        let cat = vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [10.5, 0.0],
            [20.0, 0.0],
            [30.0, 0.0],
        ];
        let tree = PointTree::new(&cat);
        let det = vec![
            [0.3, 0.0],  // clean match to 0
            [10.2, 0.0], // two candidates within r: rejected
            [20.4, 0.0], // loses to the next one: not mutual
            [20.1, 0.0], // match to 3
            [50.0, 0.0], // nothing within r
        ];
        let m = mutual_matches(&det, &tree, &cat, 1.0);
        let got: Vec<(usize, usize)> = m.iter().map(|p| (p.det, p.cat)).collect();
        assert_eq!(got, vec![(0, 0), (3, 3)]);
        assert!((m[0].dist - 0.3).abs() < 1e-12);
        assert!(mutual_matches(&det, &PointTree::new(&[]), &[], 1.0).is_empty());
    }
}
