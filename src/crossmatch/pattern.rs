//! Scale- and rotation-invariant triangle matching with voting for a similarity transform,
//! for frames whose orientation, parity or pointing is unknown or wrong.
//!
//! Triangles are formed from the brightest detections (pixels) and the brightest catalogue
//! stars of the search area (tangent plane). A triangle's sides a <= b <= c give the invariants
//! (a/c, b/c), which are unchanged by translation, rotation, scale and reflection; the sign of
//! the oriented area tells the two parities apart. Each pair of triangles with close invariants
//! gives a similarity transform through its three vertex pairs; the transforms vote in bins of
//! (parity, log scale, rotation, centre offset) and the fullest bins become hypotheses, which
//! the caller verifies against all stars (Valdes et al. 1995, PASP 107, 1119; Groth 1986, AJ 91, 1244).

use std::collections::HashMap;

use super::nearest::PointTree;
use super::similarity::{Parity, Similarity};

/// Tolerance on each side ratio when pairing triangles.
const RATIO_EPS: f64 = 0.005;
/// Triangles whose oriented area is below this fraction of c^2 are too flat for a stable orientation.
const MIN_FLATNESS: f64 = 0.02;
/// Vote bin sizes: 1 % in scale, 1 degree in rotation, `OFFSET_BIN_PX` pixels in centre offset.
const LN_SCALE_BIN: f64 = 0.01;
const ROTATION_BIN_RAD: f64 = std::f64::consts::PI / 180.0;
const OFFSET_BIN_PX: f64 = 16.0;
/// The vote stops once a bin holds this many votes: random bins hold a handful, and the
/// triangles of the brightest stars, which come first, are the most likely to be shared.
const ENOUGH_VOTES: u32 = 30;

/// Vote bin (parity, ln-scale, rotation, offset xi, offset eta) -> (votes, sum of c, sum of t).
type Bins = HashMap<(i8, i32, i32, i32, i32), (u32, [f64; 2], [f64; 2])>;

#[derive(Debug, Clone, Copy)]
struct Triangle {
    /// Vertex k is opposite the k-th shortest side.
    v: [usize; 3],
    inv: [f64; 2],
    orientation: f64,
}

fn triangles(pts: &[[f64; 2]], min_side: f64, max_side: f64) -> Vec<Triangle> {
    let n = pts.len();
    // Pairwise distances once: the triple loop below visits each pair ~n times.
    let mut dist = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let d = (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]);
            dist[i * n + j] = d;
            dist[j * n + i] = d;
        }
    }
    let ok = |s: f64| s >= min_side && s <= max_side;
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let dij = dist[i * n + j];
            if !ok(dij) {
                continue;
            }
            for k in j + 1..n {
                let (dik, djk) = (dist[i * n + k], dist[j * n + k]);
                if !ok(dik) || !ok(djk) {
                    continue;
                }
                // (side opposite, vertex)
                let mut s = [(djk, i), (dik, j), (dij, k)];
                s.sort_by(|a, b| a.0.total_cmp(&b.0));
                let (a, b, c) = (s[0].0, s[1].0, s[2].0);
                // Near-equal sides make the vertex labels ambiguous.
                if (b - a) < 2.0 * RATIO_EPS * c || (c - b) < 2.0 * RATIO_EPS * c {
                    continue;
                }
                let v = [s[0].1, s[1].1, s[2].1];
                let e1 = [pts[v[1]][0] - pts[v[0]][0], pts[v[1]][1] - pts[v[0]][1]];
                let e2 = [pts[v[2]][0] - pts[v[0]][0], pts[v[2]][1] - pts[v[0]][1]];
                let cross = e1[0] * e2[1] - e1[1] * e2[0];
                if cross.abs() < MIN_FLATNESS * c * c {
                    continue;
                }
                out.push(Triangle {
                    v,
                    inv: [a / c, b / c],
                    orientation: cross.signum(),
                });
            }
        }
    }
    out
}

/// A transform proposed by the vote.
#[derive(Debug, Clone, Copy)]
pub struct Hypothesis {
    pub sim: Similarity,
    pub votes: u32,
}

/// What the vote saw, for the report and the false-match probability.
#[derive(Debug, Clone, Copy, Default)]
pub struct VoteStats {
    pub n_det_triangles: usize,
    pub n_cat_triangles: usize,
    pub n_votes: usize,
    pub n_bins: usize,
}

pub struct VoteInput<'a> {
    /// Pixel positions, brightest first.
    pub det_px: &'a [[f64; 2]],
    /// Tangent-plane positions (rad), brightest first.
    pub cat_rad: &'a [[f64; 2]],
    pub xc_px: f64,
    pub yc_px: f64,
    pub scale_rad_per_px: f64,
    /// Accepted |ln(scale / hint)|.
    pub ln_scale_tolerance: f64,
    pub parity: Option<Parity>,
    pub min_side_px: f64,
    pub max_side_px: f64,
    pub n_keep: usize,
}

/// The `n_keep` fullest vote bins, fullest first, each as the mean transform of its votes.
pub fn vote(inp: &VoteInput) -> (Vec<Hypothesis>, VoteStats) {
    let s0 = inp.scale_rad_per_px;
    let grow = inp.ln_scale_tolerance.exp();
    let mut det_tri = triangles(inp.det_px, inp.min_side_px, inp.max_side_px);
    // Brightest first: order by the faintest vertex (stable sort keeps the rest deterministic).
    det_tri.sort_by_key(|t| t.v.iter().copied().max().unwrap_or(0));
    let cat_tri = triangles(
        inp.cat_rad,
        inp.min_side_px * s0 / grow,
        inp.max_side_px * s0 * grow,
    );
    let mut stats = VoteStats {
        n_det_triangles: det_tri.len(),
        n_cat_triangles: cat_tri.len(),
        ..VoteStats::default()
    };
    if det_tri.is_empty() || cat_tri.is_empty() {
        return (Vec::new(), stats);
    }
    let inv_pts: Vec<[f64; 2]> = cat_tri.iter().map(|t| t.inv).collect();
    let tree = PointTree::new(&inv_pts);
    let mut bins: Bins = HashMap::new();
    let offset_bin = OFFSET_BIN_PX * s0;
    let mut pix = [[0.0; 2]; 3];
    let mut tan = [[0.0; 2]; 3];
    let mut top = 0u32;
    for dt in &det_tri {
        if top >= ENOUGH_VOTES {
            break;
        }
        for ci in tree.within(&dt.inv, RATIO_EPS) {
            let ct = &cat_tri[ci];
            let parity = Parity::from_sign(dt.orientation * ct.orientation);
            if inp.parity.is_some_and(|p| p != parity) {
                continue;
            }
            for k in 0..3 {
                pix[k] = inp.det_px[dt.v[k]];
                tan[k] = inp.cat_rad[ct.v[k]];
            }
            let Some(sim) = Similarity::fit(inp.xc_px, inp.yc_px, parity, &pix, &tan) else {
                continue;
            };
            let ln_s = (sim.scale_rad_per_px() / s0).ln();
            if ln_s.abs() > inp.ln_scale_tolerance {
                continue;
            }
            stats.n_votes += 1;
            let key = (
                parity.sign() as i8,
                (ln_s / LN_SCALE_BIN).round() as i32,
                (sim.rotation_rad() / ROTATION_BIN_RAD).round() as i32,
                (sim.t[0] / offset_bin).round() as i32,
                (sim.t[1] / offset_bin).round() as i32,
            );
            let e = bins.entry(key).or_insert((0, [0.0; 2], [0.0; 2]));
            e.0 += 1;
            top = top.max(e.0);
            e.1[0] += sim.c[0];
            e.1[1] += sim.c[1];
            e.2[0] += sim.t[0];
            e.2[1] += sim.t[1];
        }
    }
    stats.n_bins = bins.len();
    let mut ranked: Vec<_> = bins.into_iter().collect();
    // Ties broken by key so the result does not depend on hash order.
    ranked.sort_by(|a, b| b.1.0.cmp(&a.1.0).then(a.0.cmp(&b.0)));
    let hyps = ranked
        .into_iter()
        .take(inp.n_keep)
        .map(|(key, (n, c, t))| {
            let nf = n as f64;
            Hypothesis {
                sim: Similarity {
                    xc_px: inp.xc_px,
                    yc_px: inp.yc_px,
                    parity: Parity::from_sign(key.0 as f64),
                    c: [c[0] / nf, c[1] / nf],
                    t: [t[0] / nf, t[1] / nf],
                },
                votes: n,
            }
        })
        .collect();
    (hyps, stats)
}

/// log10 of P(X >= k) for X ~ Poisson(lambda): the chance that k or more of the detections
/// land within the match radius of some catalogue star by accident.
pub fn log10_poisson_tail(k: usize, lambda: f64) -> f64 {
    if lambda <= 0.0 {
        return if k == 0 { 0.0 } else { f64::NEG_INFINITY };
    }
    let kf = k as f64;
    if kf <= lambda + 1.0 {
        return 0.0;
    }
    // pmf(k) / (1 - lambda/(k+1)) bounds the tail from above (geometric series of ratios).
    let ln_pmf = -lambda + kf * lambda.ln() - libm::lgamma(kf + 1.0);
    let ln_tail = ln_pmf - (1.0 - lambda / (kf + 1.0)).ln();
    (ln_tail / std::f64::consts::LN_10).min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    #[test]
    fn triangle_vote_finds_a_mirrored_rotated_scaled_shift() {
        let mut rng = Pcg64::seed_from_u64(4);
        let truth = Similarity::new(1023.5, 1023.5, 2.8e-6, 2.1, Parity::Mirrored, [3e-4, -1e-4]);
        let det: Vec<[f64; 2]> = (0..40)
            .map(|_| [rng.random_range(0.0..2048.0), rng.random_range(0.0..2048.0)])
            .collect();
        // Catalogue: the same stars with 0.2 px noise, minus 8 (missing), plus 15 field stars.
        let mut cat: Vec<[f64; 2]> = det[8..]
            .iter()
            .map(|p| {
                truth.apply(
                    p[0] + rng.random_range(-0.2..0.2),
                    p[1] + rng.random_range(-0.2..0.2),
                )
            })
            .collect();
        for _ in 0..15 {
            cat.push(truth.apply(
                rng.random_range(-800.0..2800.0),
                rng.random_range(-800.0..2800.0),
            ));
        }
        let inp = VoteInput {
            det_px: &det,
            cat_rad: &cat,
            xc_px: 1023.5,
            yc_px: 1023.5,
            scale_rad_per_px: 2.8e-6 * 1.05,
            ln_scale_tolerance: 0.15,
            parity: None,
            min_side_px: 50.0,
            max_side_px: 1024.0,
            n_keep: 3,
        };
        let (h, stats) = vote(&inp);
        assert!(stats.n_votes > 0);
        let best = h[0];
        assert_eq!(best.sim.parity, Parity::Mirrored);
        assert!((best.sim.scale_rad_per_px() / 2.8e-6 - 1.0).abs() < 0.005);
        assert!((best.sim.rotation_rad() - 2.1).abs() < 0.005);
        let d = best.sim.apply(100.0, 1900.0);
        let t = truth.apply(100.0, 1900.0);
        assert!(
            (d[0] - t[0]).hypot(d[1] - t[1]) < 5.0 * 2.8e-6,
            "off by more than 5 px"
        );
        assert!(best.votes > 10 * h.get(1).map_or(1, |x| x.votes.max(1)) / 10);
    }

    #[test]
    fn poisson_tail_is_sane() {
        assert_eq!(log10_poisson_tail(2, 5.0), 0.0);
        // P(X >= 10 | lambda = 1) = 1.114e-7
        let p = log10_poisson_tail(10, 1.0);
        assert!((p - 1.114e-7f64.log10()).abs() < 0.05, "{p}");
    }
}
