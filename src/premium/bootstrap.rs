//! The error of each bin by a bootstrap over frames (docs/method/premium.md#bin-errors): the
//! frames are drawn with replacement, every pair's std is recomputed on the drawn frames and
//! every bin's median again. Drawing whole frames keeps what a frame shares between its pairs
//! (image motion, the plate's errors), which a bootstrap over pairs would treat as independent.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use super::pairs::{Series, bin_index};
use super::{Bin, PairStat, Params};
use crate::stats::median;

/// Fixed, so that a run's products do not change from one run to the next.
const SEED: u64 = 0x5eed_0ff4_a3e5;

/// The std over `replicates` draws of each bin's median (mas), in the order of `bins`; NaN with
/// fewer than two replicates.
pub(super) fn bin_errors(
    series: &Series,
    pairs: &[PairStat],
    bins: &[Bin],
    n_frames: usize,
    params: &Params,
    replicates: usize,
) -> Vec<f64> {
    if replicates < 2 || bins.is_empty() || n_frames == 0 {
        return vec![f64::NAN; bins.len()];
    }
    let w = params.bin_width_arcsec;
    let slot = |p: &PairStat| {
        let k = bin_index(p, params);
        bins.iter()
            .position(|b| ((b.sep_lo_arcsec / w).round() as usize) == k)
    };
    let members: Vec<(usize, &PairStat)> = pairs
        .iter()
        .filter_map(|p| slot(p).map(|b| (b, p)))
        .collect();
    // The draws first, in one seeded sequence, so that the parallel replicates repeat.
    let mut rng = Pcg64::seed_from_u64(SEED);
    let draws: Vec<Vec<u32>> = (0..replicates)
        .map(|_| {
            let mut counts = vec![0u32; n_frames];
            for _ in 0..n_frames {
                counts[rng.random_range(0..n_frames)] += 1;
            }
            counts
        })
        .collect();
    let replicate_medians: Vec<Vec<f64>> = draws
        .par_iter()
        .map(|counts| {
            let mut per_bin: Vec<Vec<f64>> = vec![Vec::new(); bins.len()];
            for &(b, p) in &members {
                if let Some(s) = drawn_sigma(&series[&p.a], &series[&p.b], counts) {
                    per_bin[b].push(s);
                }
            }
            per_bin.iter().map(|v| median(v)).collect()
        })
        .collect();
    (0..bins.len())
        .map(|b| {
            let m: Vec<f64> = replicate_medians
                .iter()
                .map(|r| r[b])
                .filter(|v| v.is_finite())
                .collect();
            sample_std(&m)
        })
        .collect()
}

/// sqrt((sigma_xi^2 + sigma_eta^2) / 2) of the pair on the drawn frames, each frame counted as
/// often as it was drawn; None with fewer than two frames in common.
fn drawn_sigma(a: &[Option<(f64, f64)>], b: &[Option<(f64, f64)>], counts: &[u32]) -> Option<f64> {
    let (mut n, mut mx, mut my, mut sx, mut sy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((ra, rb), &c) in a.iter().zip(b).zip(counts) {
        if c == 0 {
            continue;
        }
        if let (Some(p), Some(q)) = (ra, rb) {
            // Weighted Welford: the pair's mean is large against its scatter.
            let c = f64::from(c);
            let (dx, dy) = (p.0 - q.0, p.1 - q.1);
            n += c;
            let (ex, ey) = (dx - mx, dy - my);
            mx += c * ex / n;
            my += c * ey / n;
            sx += c * ex * (dx - mx);
            sy += c * ey * (dy - my);
        }
    }
    (n >= 2.0).then(|| ((sx + sy) / (2.0 * (n - 1.0))).sqrt())
}

fn sample_std(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}
