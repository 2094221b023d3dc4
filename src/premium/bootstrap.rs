//! The error of each bin by a bootstrap over frames (docs/method/premium.md#bin-errors): the
//! frames are drawn with replacement, every pair's std is recomputed on the drawn frames and
//! every bin's median again. Drawing whole frames keeps what a frame shares between its pairs
//! (image motion, the plate's errors), which a bootstrap over pairs would treat as independent.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use super::pairs::{Series, bin_index, bin_slots, pair_sigma, pair_std};
use super::{Bin, PairStat, Params};
use crate::stats::median;

/// Fixed, so that a run's products do not change from one run to the next.
const SEED: u64 = 0x5eed_0ff4_a3e5;

/// Each of `replicates` draws' bin medians (mas), in the order of `bins`; none with fewer than
/// two replicates.
pub(super) fn replicate_medians(
    series: &Series,
    pairs: &[PairStat],
    rejected: &[Vec<usize>],
    bins: &[Bin],
    n_frames: usize,
    params: &Params,
    replicates: usize,
) -> Vec<Vec<f64>> {
    if replicates < 2 || bins.is_empty() || n_frames == 0 {
        return Vec::new();
    }
    let slot = bin_slots(bins, params);
    let members: Vec<(usize, &PairStat, &[usize])> = pairs
        .iter()
        .zip(rejected)
        .filter_map(|(p, r)| {
            slot.get(&bin_index(p.sep_arcsec, params))
                .map(|&b| (b, p, &r[..]))
        })
        .collect();
    draws(n_frames, replicates)
        .par_iter()
        .map(|counts| {
            let mut per_bin: Vec<Vec<f64>> = vec![Vec::new(); bins.len()];
            for &(b, p, skip) in &members {
                let (n, sxi, seta) = pair_std(&series[&p.a], &series[&p.b], skip, counts);
                if n >= 2 {
                    per_bin[b].push(pair_sigma(sxi, seta));
                }
            }
            per_bin.iter().map(|v| median(v)).collect()
        })
        .collect()
}

/// The std over the replicates of each of `n_bins` bins' medians; NaN with fewer than two.
pub(super) fn bin_errors(replicates: &[Vec<f64>], n_bins: usize) -> Vec<f64> {
    (0..n_bins)
        .map(|b| {
            let m: Vec<f64> = replicates
                .iter()
                .map(|r| r[b])
                .filter(|v| v.is_finite())
                .collect();
            sample_std(&m)
        })
        .collect()
}

/// The frame counts of each replicate, in one seeded sequence, so that the parallel replicates
/// repeat and two methods of a run see the same draws.
pub(super) fn draws(n_frames: usize, replicates: usize) -> Vec<Vec<u32>> {
    let mut rng = Pcg64::seed_from_u64(SEED);
    (0..replicates)
        .map(|_| {
            let mut counts = vec![0u32; n_frames];
            for _ in 0..n_frames {
                counts[rng.random_range(0..n_frames)] += 1;
            }
            counts
        })
        .collect()
}

pub(super) fn sample_std(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// How well errors cover the spread of repeated measurements: for each bin measured on at least
/// 15 nights, each night's deviation from the bin's mean over the nights in units of its error
/// (scaled by sqrt(n / (n - 1)) for the mean's own share). Returns the number of bin-nights,
/// the std of those deviations (1 for right errors) and the fraction within one error (68 %).
/// For checking bin errors against many seeded nights (docs/method/premium.md#bin-errors).
pub fn error_coverage<'a>(
    bins: impl IntoIterator<Item = &'a Vec<(f64, f64)>>,
) -> (usize, f64, f64) {
    let mut z = Vec::new();
    for v in bins.into_iter().filter(|v| v.len() >= 15) {
        let mean = v.iter().map(|p| p.0).sum::<f64>() / v.len() as f64;
        let shrink = (v.len() as f64 / (v.len() - 1) as f64).sqrt();
        z.extend(v.iter().map(|p| shrink * (p.0 - mean) / p.1));
    }
    let std = (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64).sqrt();
    let within = z.iter().filter(|x| x.abs() < 1.0).count() as f64 / z.len() as f64;
    (z.len(), std, within)
}
