//! Test-only frames of isolated stars on a grid (docs/method/simulation.md#frame-layout on a reduced grid spacing), so that
//! the centering claims can be checked on small seeded frames with known truth.

use crate::image::Image;
use crate::psf::Epsf;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, Poisson};
use rand_pcg::Pcg64;

pub const PEDESTAL: f64 = 1000.0;

/// A frame of `n` x `n` stars of flux `flux` spaced `spacing` px apart, each at a uniform random
/// pixel phase: M = B0 + Poisson(F psi) + Normal(0, sigma_b^2) (noise-free when `noisy` is
/// false). Returns the frame and the true centres (0-based).
pub fn grid_frame(
    psf: &dyn Epsf,
    flux: f64,
    sigma_b: f64,
    n: usize,
    spacing: f64,
    seed: u64,
    noisy: bool,
) -> (Image, Vec<(f64, f64)>) {
    let size = (n as f64 * spacing).round() as usize;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut img = Image::filled(size, size, PEDESTAL);
    let mut truth = Vec::with_capacity(n * n);
    for b in 0..n {
        for a in 0..n {
            let px: f64 = rng.random_range(-0.5..0.5);
            let py: f64 = rng.random_range(-0.5..0.5);
            let x = ((a as f64 + 0.5) * spacing).round() + px;
            let y = ((b as f64 + 0.5) * spacing).round() + py;
            truth.push((x, y));
        }
    }
    let half = (spacing / 2.0).floor() as i64;
    for &(x, y) in &truth {
        let (ic, jc) = (x.round() as i64, y.round() as i64);
        for j in jc - half..jc + half {
            for i in ic - half..ic + half {
                if i < 0 || j < 0 || i >= size as i64 || j >= size as i64 {
                    continue;
                }
                let lambda = flux * psf.value(i as f64 - x, j as f64 - y);
                let v = if noisy && lambda > 0.0 {
                    Poisson::new(lambda).map_or(lambda, |p| p.sample(&mut rng))
                } else {
                    lambda
                };
                let p = j as usize * size + i as usize;
                img.data[p] += v;
            }
        }
    }
    if noisy && sigma_b > 0.0 {
        let nd = Normal::new(0.0, sigma_b).expect("positive sigma");
        for v in img.data.iter_mut() {
            *v += nd.sample(&mut rng);
        }
    }
    (img, truth)
}

/// The index of the true star nearest to (x, y), if within `max_px`.
pub fn nearest(truth: &[(f64, f64)], x: f64, y: f64, max_px: f64) -> Option<usize> {
    truth
        .iter()
        .enumerate()
        .map(|(k, &(tx, ty))| (k, (tx - x).hypot(ty - y)))
        .filter(|&(_, d)| d <= max_px)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

/// Sample standard deviation (N - 1) and mean.
pub fn std_mean(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    (s, m)
}
