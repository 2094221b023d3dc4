//! Paired method differences (docs/method/premium.md#method-differences): how much per-star
//! error a method removes against a reference method, on the same pairs and the same frames, so
//! that the image motion and catalogue errors both share cancel out of the difference and only
//! the centering remains.

use std::collections::HashMap;

use rayon::prelude::*;

use super::bootstrap::{draws, sample_std};
use super::pairs::{bin_index, bin_slots, counted_std, pair_sigma};
use super::{Params, Premium};
use crate::stats::median;

/// One separation bin of a method against the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    pub sep_lo_arcsec: f64,
    /// Pairs of the bin that both methods kept, on at least `min_frames` frames that both kept.
    pub n_pairs: usize,
    /// The median over those pairs of (sigma_ref^2 - sigma^2) / 2 on their common frames (mas^2
    /// per star): positive where the method is the more precise. NaN with too few common pairs.
    pub d2_mas2: f64,
    /// Its bootstrap standard error (mas^2).
    pub d2_err_mas2: f64,
    /// The bootstrap standard error of [`Difference::d_center_mas`] (mas).
    pub d_err_mas: f64,
}

impl Difference {
    /// sqrt(|d2|) with the sign of d2: the per-star error the method removes (mas).
    pub fn d_center_mas(&self) -> f64 {
        signed_sqrt(self.d2_mas2)
    }

    /// d2 over its error: the difference in standard errors.
    pub fn z(&self) -> f64 {
        self.d2_mas2 / self.d2_err_mas2
    }
}

/// sqrt(|v|) with the sign of v: a difference of squares back in the units of its terms.
pub fn signed_sqrt(v: f64) -> f64 {
    v.signum() * v.abs().sqrt()
}

/// A pair's separation residuals on the frames where both methods measured both stars:
/// (frame, reference dxi, deta, method dxi, deta).
struct Common {
    slot: usize,
    frames: Vec<(usize, [f64; 4])>,
}

/// The differences of `method` against `reference`, one per bin of `method` in its order.
pub fn paired(
    reference: &Premium,
    method: &Premium,
    n_frames: usize,
    params: &Params,
) -> Vec<Difference> {
    let slots = bin_slots(&method.bins, params);
    let min_frames = params.min_frames_for(n_frames).max(2);
    // A frame left out of a pair by either method is left out of the pair's difference.
    let reference_rejected: HashMap<(i64, i64), &[usize]> = reference
        .pairs
        .iter()
        .zip(&reference.rejected)
        .map(|(p, r)| ((p.a, p.b), &r[..]))
        .collect();
    let commons: Vec<Common> = method
        .pairs
        .iter()
        .zip(&method.rejected)
        .filter_map(|(p, skip)| {
            let slot = *slots.get(&bin_index(p.sep_arcsec, params))?;
            let skip_ref = reference_rejected.get(&(p.a, p.b))?;
            let (ra, rb) = (&reference.series[&p.a], &reference.series[&p.b]);
            let (ma, mb) = (&method.series[&p.a], &method.series[&p.b]);
            let frames: Vec<(usize, [f64; 4])> = (0..n_frames)
                .filter(|k| !skip.contains(k) && !skip_ref.contains(k))
                .filter_map(|k| {
                    let (x, y, u, v) = (ra[k]?, rb[k]?, ma[k]?, mb[k]?);
                    Some((k, [x.0 - y.0, x.1 - y.1, u.0 - v.0, u.1 - v.1]))
                })
                .collect();
            (frames.len() >= min_frames).then_some(Common { slot, frames })
        })
        .collect();
    let nbins = method.bins.len();
    let point = bin_d2(&commons, nbins, None);
    let replicates: Vec<Vec<f64>> = draws(n_frames, params.bootstrap)
        .par_iter()
        .map(|counts| {
            bin_d2(&commons, nbins, Some(counts))
                .into_iter()
                .map(|(_, d2)| d2)
                .collect()
        })
        .collect();
    let spread = |b: usize, f: fn(f64) -> f64| {
        let v: Vec<f64> = replicates
            .iter()
            .map(|r| f(r[b]))
            .filter(|v| v.is_finite())
            .collect();
        sample_std(&v)
    };
    method
        .bins
        .iter()
        .zip(point)
        .enumerate()
        .map(|(b, (bin, (n_pairs, d2)))| {
            let enough = n_pairs >= params.min_pairs_per_bin;
            Difference {
                sep_lo_arcsec: bin.sep_lo_arcsec,
                n_pairs,
                d2_mas2: if enough { d2 } else { f64::NAN },
                d2_err_mas2: if enough { spread(b, |v| v) } else { f64::NAN },
                d_err_mas: if enough {
                    spread(b, signed_sqrt)
                } else {
                    f64::NAN
                },
            }
        })
        .collect()
}

/// Per bin: the common pairs with two or more counted frames, and d2, the median over them of
/// (sigma_ref^2 - sigma^2) / 2. Each pair's difference is taken first, so that what both
/// methods share on that pair (its image motion above all) leaves the difference; a difference
/// of the two bins' medians would keep the pair-to-pair scatter of the motion.
fn bin_d2(commons: &[Common], nbins: usize, counts: Option<&[u32]>) -> Vec<(usize, f64)> {
    let mut per_bin: Vec<Vec<f64>> = vec![Vec::new(); nbins];
    for c in commons {
        let weight = |k: usize| counts.map_or(1, |c| c[k]);
        let axis =
            |i: usize| counted_std(c.frames.iter().map(|(k, d)| (weight(*k), d[i], d[i + 1])));
        let ((n, rx, ry), (_, mx, my)) = (axis(0), axis(2));
        if n >= 2 {
            let (r, m) = (pair_sigma(rx, ry), pair_sigma(mx, my));
            per_bin[c.slot].push(0.5 * (r * r - m * m));
        }
    }
    per_bin.iter().map(|v| (v.len(), median(v))).collect()
}
