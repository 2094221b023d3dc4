//! A 2-D k-d tree over projected positions (pixels or standard coordinates), wrapping kiddo's immutable
//! tree. Indices returned are positions in the slice the tree was built from; non-finite points (e.g. the
//! NaN that [`super::Catalog::project`] gives for stars beyond 90 degrees) are left out of the tree.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

pub struct KdTree {
    tree: Option<ImmutableKdTree<f64, 2>>,
    /// Tree item -> index in the caller's slice.
    index: Vec<usize>,
}

/// A neighbour: index into the slice the tree was built from, and Euclidean distance (not squared).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub index: usize,
    pub distance: f64,
}

impl KdTree {
    /// Builds the tree. Fails only for more than 2^32 points.
    pub fn new(points: &[(f64, f64)]) -> Result<KdTree, super::Error> {
        let mut pts = Vec::with_capacity(points.len());
        let mut index = Vec::with_capacity(points.len());
        for (i, &(x, y)) in points.iter().enumerate() {
            if x.is_finite() && y.is_finite() {
                pts.push([x, y]);
                index.push(i);
            }
        }
        let tree = if pts.is_empty() {
            None
        } else {
            Some(
                ImmutableKdTree::<f64, 2>::new_from_slice(&pts)
                    .map_err(|e| super::Error::KdTree(e.into()))?,
            )
        };
        Ok(KdTree { tree, index })
    }

    /// Number of points in the tree (finite ones).
    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The nearest point to `p`, or None if the tree is empty. Ties go to either point.
    pub fn nearest(&self, p: (f64, f64)) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let r = tree
            .query(&[p.0, p.1])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Some(Neighbour {
            index: self.index[r.item as usize],
            distance: r.distance.sqrt(),
        })
    }

    /// All points within `radius` of `p` (inclusive), nearest first.
    pub fn within_radius(&self, p: (f64, f64), radius: f64) -> Vec<Neighbour> {
        let Some(tree) = self.tree.as_ref() else {
            return Vec::new();
        };
        if radius.is_nan() || radius < 0.0 || !p.0.is_finite() || !p.1.is_finite() {
            return Vec::new();
        }
        // kiddo's `within` takes the squared radius for SquaredEuclidean.
        let mut out: Vec<Neighbour> = tree
            .query(&[p.0, p.1])
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .execute()
            .into_iter()
            .map(|r| Neighbour {
                index: self.index[r.item as usize],
                distance: r.distance.sqrt(),
            })
            .collect();
        // Stable order for equal distances, so that results never depend on the tree's layout.
        out.sort_by(|a, b| {
            a.distance
                .total_cmp(&b.distance)
                .then(a.index.cmp(&b.index))
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    #[test]
    fn agrees_with_brute_force() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut pts: Vec<(f64, f64)> = (0..2000)
            .map(|_| (rng.random_range(0.0..2048.0), rng.random_range(0.0..2048.0)))
            .collect();
        // Coincident points (more than one bucket's worth) and a NaN must not upset the tree.
        pts.extend(std::iter::repeat_n((100.0, 100.0), 70));
        pts.push((f64::NAN, 5.0));
        let tree = KdTree::new(&pts).unwrap();
        assert_eq!(tree.len(), pts.len() - 1);
        for _ in 0..300 {
            let q = (
                rng.random_range(-10.0..2060.0),
                rng.random_range(-10.0..2060.0),
            );
            let d = |p: &(f64, f64)| (p.0 - q.0).hypot(p.1 - q.1);
            let best = pts
                .iter()
                .filter(|p| p.0.is_finite())
                .map(d)
                .fold(f64::INFINITY, f64::min);
            let n = tree.nearest(q).unwrap();
            assert!((n.distance - best).abs() < 1e-9 && (d(&pts[n.index]) - best).abs() < 1e-9);
            let r = 40.0;
            let mut want: Vec<usize> = (0..pts.len()).filter(|&i| d(&pts[i]) <= r).collect();
            let got = tree.within_radius(q, r);
            assert!(got.windows(2).all(|w| w[0].distance <= w[1].distance));
            let mut got_idx: Vec<usize> = got.iter().map(|n| n.index).collect();
            got_idx.sort();
            want.sort();
            assert_eq!(got_idx, want);
        }
        let around = tree.within_radius((100.0, 100.0), 1e-9);
        assert!(around.len() >= 70);
    }

    #[test]
    fn empty_tree() {
        let tree = KdTree::new(&[(f64::NAN, f64::NAN)]).unwrap();
        assert!(tree.is_empty());
        assert_eq!(tree.nearest((0.0, 0.0)), None);
        assert!(tree.within_radius((0.0, 0.0), 10.0).is_empty());
    }
}
