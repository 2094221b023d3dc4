//! The two predictions drawn beside a measured std (docs/experiments.md#predictions): the
//! Cramer-Rao bound and the linearised least-squares error of each method (the sandwich of
//! docs/method/bounds.md#least-squares-prediction), both averaged over pixel phase as the
//! measured std averages over the stars' random phases.

use crate::center::predict::{self, Analytic};
use crate::center::{NoiseModel, cramer_rao};
use crate::lsq::Weighting;
use crate::psf::Epsf;

/// What one star of a ladder frame is, for the predictions.
#[derive(Clone, Copy)]
pub struct Star<'a> {
    pub psf: &'a dyn Epsf,
    pub flux: f64,
    pub pedestal: f64,
    pub sigma_b: f64,
    /// The pedestal is a Poisson sky (its variance adds to every pixel's).
    pub poisson_sky: bool,
    pub sigma_p: f64,
    pub r_f_px: f64,
}

/// Phases per axis of the average (16 x 16 reproduces the bound table to 1 %, 4 x 4 to 0.3 % of
/// that).
const PHASES: usize = 8;

fn phases() -> impl Iterator<Item = (f64, f64)> {
    let p = |a: usize| -0.5 + (a as f64 + 0.5) / PHASES as f64;
    (0..PHASES).flat_map(move |a| (0..PHASES).map(move |b| (p(a), p(b))))
}

fn rms(vars: impl Iterator<Item = Option<f64>>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in vars {
        match v {
            Some(v) if v.is_finite() => {
                sum += v;
                n += 1;
            }
            _ => return f64::NAN,
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// The full bound per axis (x, y, flux and background free), px.
pub fn bound_x(s: &Star) -> f64 {
    let noise = NoiseModel::synthetic(s.sigma_b);
    let sky = if s.poisson_sky { s.pedestal } else { 0.0 };
    rms(phases().map(|(px, py)| {
        cramer_rao(
            s.psf,
            50.0 + px,
            50.0 + py,
            s.flux,
            sky,
            &noise,
            s.r_f_px,
            true,
        )
        .map(|b| b.0 * b.0)
    }))
}

impl<'a> Star<'a> {
    fn with<T>(&self, f: impl FnOnce(&predict::Star) -> T) -> T {
        let noise = NoiseModel {
            sky_adu: Some(if self.poisson_sky { self.pedestal } else { 0.0 }),
            ..NoiseModel::synthetic(self.sigma_b)
        };
        f(&predict::Star {
            psf: self.psf,
            flux: self.flux,
            background: self.pedestal,
            noise: &noise,
            // The paper's tables are the linearised error (docs/experiments.md#predictions).
            weight_draws: 0,
        })
    }
}

/// The std of x of a fit of the star's own profile with the background held (E, T), px.
pub fn profile_fit_x(s: &Star, w: Weighting) -> f64 {
    s.with(|star| {
        rms(phases()
            .map(|ph| predict::profile_fit(star, ph, s.r_f_px, w, &|_, _| 0.0).map(|p| p.var[0])))
    })
}

/// The std of x of a sampled-Gaussian fit (G with unit weights, wG with 1/M), px: the noise
/// part of its error, with the Jacobian taken where the weighted fit converges on the
/// noise-free star, over the pixels within R_f of the star.
pub fn gaussian_fit_x(s: &Star, w: Weighting) -> f64 {
    let model = Analytic::Gaussian {
        sigma_px: s.sigma_p,
    };
    s.with(|star| {
        rms(phases()
            .map(|ph| predict::analytic_fit(star, ph, s.r_f_px, w, model).map(|p| p.var[0])))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::profile::PixelGaussian;

    fn set1(flux: f64, sigma_b: f64, rf: f64) -> (PixelGaussian, f64, f64, f64) {
        (PixelGaussian::new(3.0), flux, sigma_b, rf)
    }

    /// docs/method/bounds.md's set-1 reference table (ref. calc., linearised): G, wG = E (1/M),
    /// E (1/V) and the bound.
    #[test]
    fn predictions_reproduce_the_set1_reference_table() {
        for (sb, f, rf, g, wg, ev) in [
            (1.0, 1e4, 2.5, 0.0410, 0.0403, 0.0339),
            (1.0, 1e6, 2.5, 0.00407, 0.00338, 0.00334),
            (1.0, 3.42e6, 2.5, 0.00220, 0.00181, 0.00180),
            (1.0, 3.42e6, 3.5, 0.00217, 0.00168, 0.00164),
            (100.0, 1e6, 2.5, 0.00613, 0.00637, 0.00598),
        ] {
            let (psf, flux, sigma_b, rf) = set1(f, sb, rf);
            let s = Star {
                psf: &psf,
                flux,
                pedestal: 1000.0,
                sigma_b,
                poisson_sky: false,
                sigma_p: 3.0,
                r_f_px: rf * 3.0,
            };
            let got = [
                gaussian_fit_x(&s, Weighting::Unit),
                gaussian_fit_x(&s, Weighting::Counts),
                profile_fit_x(&s, Weighting::Counts),
                profile_fit_x(&s, Weighting::Model),
                bound_x(&s),
            ];
            eprintln!("sigma_B {sb} F {f:e} R_f {rf}: G wG E(1/M) E(1/V) CR {got:.5?}");
            for (name, v, want) in [
                ("G", got[0], g),
                ("wG", got[1], wg),
                ("E 1/M", got[2], wg),
                ("E 1/V", got[3], ev),
            ] {
                assert!(
                    (v / want - 1.0).abs() < 0.01,
                    "{name} {v} vs {want} (sigma_B {sb} F {f} R_f {rf})"
                );
            }
            assert!(
                got[4] <= got[3] * 1.01,
                "bound {} above E(1/V) {}",
                got[4],
                got[3]
            );
        }
    }
}
