//! Predicted S/N (Merline & Howell 1995, docs/method/simulation.md#noise-model) and the Cramer-Rao bound on the centre
//! (docs/method/bounds.md#cramer-rao-bound), so that every method's error can be read against the best possible one.

use crate::lsq::linalg::spd_inverse;
use crate::lsq::window::disc;
use crate::psf::Epsf;

/// Quantisation noise of an integer-valued pixel, 1/sqrt(12) ADU.
pub const QUANTISATION_ADU: f64 = 0.288_675_134_594_812_9;

/// The noise of a frame's pixels: V = lambda / G + sky / G + (read noise / G)^2 (+ quantisation),
/// in ADU^2, lambda the expected source counts in ADU.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseModel {
    pub gain_e_per_adu: f64,
    pub read_noise_e: f64,
    /// Sky level per pixel (ADU) that contributes Poisson noise. `None`: each star's fitted
    /// background (bias-subtracted real frames). `Some(0.0)` for the synthetic frames, whose
    /// 1000-count pedestal is noiseless.
    pub sky_adu: Option<f64>,
    /// Quantisation noise sigma_f (ADU); 0 for unquantised synthetic frames.
    pub quantisation_adu: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            gain_e_per_adu: 1.0,
            read_noise_e: 0.0,
            sky_adu: None,
            quantisation_adu: QUANTISATION_ADU,
        }
    }
}

impl NoiseModel {
    /// The synthetic frames of docs/method/simulation.md#frame-layout: gain 1, noiseless pedestal, Gaussian noise sigma_B
    /// in the role of read noise, no quantisation.
    pub fn synthetic(sigma_b_adu: f64) -> Self {
        NoiseModel {
            gain_e_per_adu: 1.0,
            read_noise_e: sigma_b_adu,
            sky_adu: Some(0.0),
            quantisation_adu: 0.0,
        }
    }

    /// Sky level that makes noise at a star whose local background is `background_adu`.
    pub fn sky_at(&self, background_adu: f64) -> f64 {
        self.sky_adu.unwrap_or(background_adu).max(0.0)
    }

    /// Variance (ADU^2) of a pixel with no source light.
    pub fn floor_adu2(&self, sky_adu: f64) -> f64 {
        let g = self.gain_e_per_adu;
        sky_adu / g + (self.read_noise_e / g).powi(2) + self.quantisation_adu.powi(2)
    }
}

/// Merline & Howell (1995) S/N of an aperture: all counts in electrons, `n_b` the number of
/// background pixels (`None` = infinitely many).
#[allow(clippy::too_many_arguments)]
pub fn merline_howell_snr(
    star_e: f64,
    n_pix: f64,
    n_b: Option<f64>,
    sky_e: f64,
    dark_e: f64,
    read_e: f64,
    gain_e_per_adu: f64,
    quantisation_adu: f64,
) -> f64 {
    let bfactor = 1.0 + n_b.map_or(0.0, |nb| n_pix / nb);
    let per_pix = sky_e + dark_e + read_e * read_e + (gain_e_per_adu * quantisation_adu).powi(2);
    let var = star_e + n_pix * bfactor * per_pix;
    if var > 0.0 { star_e / var.sqrt() } else { 0.0 }
}

/// Predicted S/N of a star of `flux_in_aperture_adu` over `n_pix` pixels (docs/method/simulation.md#noise-model, n_B -> inf).
pub fn predicted_snr(
    noise: &NoiseModel,
    flux_in_aperture_adu: f64,
    n_pix: usize,
    sky_adu: f64,
) -> f64 {
    let g = noise.gain_e_per_adu;
    merline_howell_snr(
        flux_in_aperture_adu.max(0.0) * g,
        n_pix as f64,
        None,
        sky_adu * g,
        0.0,
        noise.read_noise_e,
        g,
        noise.quantisation_adu,
    )
}

/// Per-axis Cramer-Rao bounds (sigma_x, sigma_y) in px for a star of total `flux_adu` with
/// unit-flux profile `psf` centred at (xc, yc), summing the Fisher matrix over the pixels whose
/// centres lie within `radius_px` (the fitting window). Parameters x_c, y_c, f and, if
/// `with_background`, the background level. `None` if the Fisher matrix is singular.
#[allow(clippy::too_many_arguments)]
pub fn cramer_rao(
    psf: &dyn Epsf,
    xc: f64,
    yc: f64,
    flux_adu: f64,
    sky_adu: f64,
    noise: &NoiseModel,
    radius_px: f64,
    with_background: bool,
) -> Option<(f64, f64)> {
    let floor = noise.floor_adu2(sky_adu);
    let g = noise.gain_e_per_adu;
    let mut fisher = [[0.0; 4]; 4];
    for (_, _, dx, dy) in disc(xc, yc, radius_px) {
        let (psi, gx, gy) = psf.value_grad(dx, dy);
        let lambda = flux_adu * psi;
        let v = lambda.max(0.0) / g + floor;
        if v <= 0.0 {
            continue;
        }
        // d lambda / d x_c = -f dpsi/ddx (psi is a function of i - x_c).
        let d = [-flux_adu * gx, -flux_adu * gy, psi, 1.0];
        for a in 0..4 {
            for b in 0..4 {
                fisher[a][b] += d[a] * d[b] / v;
            }
        }
    }
    if with_background {
        let inv = spd_inverse(&fisher)?;
        Some((inv[0][0].sqrt(), inv[1][1].sqrt()))
    } else {
        let mut f3 = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                f3[a][b] = fisher[a][b];
            }
        }
        let inv = spd_inverse(&f3)?;
        Some((inv[0][0].sqrt(), inv[1][1].sqrt()))
    }
}

/// A sampled circular Gaussian of unit total flux, as an ePSF for the bound of a G/wG fit.
#[derive(Debug, Clone, Copy)]
pub struct SampledGaussian {
    pub sigma: f64,
}

impl Epsf for SampledGaussian {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        let s2 = self.sigma * self.sigma;
        (-(dx * dx + dy * dy) / (2.0 * s2)).exp() / (2.0 * std::f64::consts::PI * s2)
    }
    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let v = self.value(dx, dy);
        let s2 = self.sigma * self.sigma;
        (v, -v * dx / s2, -v * dy / s2)
    }
    fn support_radius(&self) -> f64 {
        8.0 * self.sigma
    }
}

/// A sampled circular Moffat of unit total flux (beta > 1), as an ePSF for the bound of a Moffat fit.
#[derive(Debug, Clone, Copy)]
pub struct SampledMoffat {
    pub r0: f64,
    pub beta: f64,
}

impl Epsf for SampledMoffat {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        let r02 = self.r0 * self.r0;
        let u = 1.0 + (dx * dx + dy * dy) / r02;
        u.powf(-self.beta) * (self.beta - 1.0) / (std::f64::consts::PI * r02)
    }
    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let r02 = self.r0 * self.r0;
        let u = 1.0 + (dx * dx + dy * dy) / r02;
        let v = u.powf(-self.beta) * (self.beta - 1.0) / (std::f64::consts::PI * r02);
        let k = -2.0 * self.beta * v / (u * r02);
        (v, k * dx, k * dy)
    }
    fn support_radius(&self) -> f64 {
        20.0 * self.r0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::profile::PixelGaussian;

    /// Mean over pixel phases of the per-axis variance bound, as the tables average over stars.
    fn mean_bound(flux: f64, sigma_b: f64, rf_sigma: f64, with_bg: bool) -> f64 {
        let psf = PixelGaussian::new(3.0);
        let noise = NoiseModel::synthetic(sigma_b);
        let n = 16;
        let mut var = 0.0;
        for a in 0..n {
            for b in 0..n {
                let px = -0.5 + (a as f64 + 0.5) / n as f64;
                let py = -0.5 + (b as f64 + 0.5) / n as f64;
                let (sx, _) = cramer_rao(
                    &psf,
                    50.0 + px,
                    50.0 + py,
                    flux,
                    0.0,
                    &noise,
                    rf_sigma * 3.0,
                    with_bg,
                )
                .unwrap();
                var += sx * sx;
            }
        }
        (var / (n * n) as f64).sqrt()
    }

    #[test]
    fn bound_matches_science_table_6_1() {
        // Full bound, sigma_B = 1, at (R_f / sigma, F) (docs/method/bounds.md#cramer-rao-bound, ref. calc.).
        for (rf, f, want) in [
            (2.5, 1e4, 0.0339),
            (2.5, 1e5, 0.01057),
            (2.5, 1e6, 0.00334),
            (2.5, 3.42e6, 0.00180),
            (3.5, 1e4, 0.0316),
            (3.5, 1e5, 0.00965),
            (3.5, 1e6, 0.00304),
            (3.5, 3.42e6, 0.00164),
        ] {
            let got = mean_bound(f, 1.0, rf, true);
            assert!(
                (got / want - 1.0).abs() < 0.01,
                "R_f {rf}, F {f}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn source_dominated_bound_tends_to_sigma_over_sqrt_f() {
        // V = lambda, no truncation: sigma_CR^2 = sigma_eff^2 / F, sigma_eff^2 = s^2 + 1/12 for a
        // pixel-integrated Gaussian at fine sampling.
        let psf = SampledGaussian { sigma: 3.0 };
        let noise = NoiseModel {
            gain_e_per_adu: 1.0,
            read_noise_e: 0.0,
            sky_adu: Some(0.0),
            quantisation_adu: 0.0,
        };
        let (sx, sy) = cramer_rao(&psf, 40.2, 40.4, 1e6, 0.0, &noise, 30.0, false).unwrap();
        assert!(
            (sx / 0.003 - 1.0).abs() < 1e-3 && (sy / 0.003 - 1.0).abs() < 1e-3,
            "{sx} {sy}"
        );
    }

    #[test]
    fn merline_howell_reduces_to_poisson_and_read_noise() {
        assert!((merline_howell_snr(1e4, 0.0, None, 0.0, 0.0, 0.0, 1.0, 0.0) - 100.0).abs() < 1e-9);
        let s = merline_howell_snr(100.0, 10.0, Some(10.0), 0.0, 0.0, 3.0, 1.0, 0.0);
        assert!((s - 100.0 / (100.0f64 + 10.0 * 2.0 * 9.0).sqrt()).abs() < 1e-12);
    }
}
