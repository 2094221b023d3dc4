//! Mutual nearest-neighbour matching in the tangent plane (docs/method/matching.md#k-d-tree-matching).

use crate::catalog::KdTree;

/// A 2-D point set with the catalogue module's k-d tree over it. Empty sets are allowed and
/// match nothing; non-finite points are left out.
pub struct PointTree {
    tree: Option<KdTree>,
}

impl PointTree {
    pub fn new(points: &[[f64; 2]]) -> Self {
        let pts: Vec<(f64, f64)> = points.iter().map(|p| (p[0], p[1])).collect();
        // KdTree::new fails only beyond 2^32 points.
        PointTree {
            tree: KdTree::new(&pts).ok(),
        }
    }

    /// Index and distance of the nearest point.
    pub fn nearest(&self, p: &[f64; 2]) -> Option<(usize, f64)> {
        let n = self.tree.as_ref()?.nearest((p[0], p[1]))?;
        Some((n.index, n.distance))
    }

    /// Indices of all points within `radius` of `p`, nearest first.
    pub fn within(&self, p: &[f64; 2], radius: f64) -> Vec<usize> {
        self.within_dist(p, radius)
            .into_iter()
            .map(|(i, _)| i)
            .collect()
    }

    /// (index, distance) of all points within `radius` of `p`, nearest first.
    pub fn within_dist(&self, p: &[f64; 2], radius: f64) -> Vec<(usize, f64)> {
        match self.tree.as_ref() {
            None => Vec::new(),
            Some(t) => t
                .within_radius((p[0], p[1]), radius)
                .into_iter()
                .map(|n| (n.index, n.distance))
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
        // Exactly one catalogue star within the radius: the nearest, with no second candidate.
        let near = cat_tree.within_dist(p, radius);
        let [(j, d1)] = near[..] else {
            continue;
        };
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
