//! The analytic centering models of docs/method/centering.md#gauss-and-wgauss: a sampled circular Gaussian and a circular
//! Moffat, each plus a flat baseline, evaluated at pixel centres with analytic derivatives.

use super::{Model, Pixel};

/// Expected pixel variance in ADU^2 for model weights (`weights = "model"`):
/// V = max(model - b_ref, 0) / G + var_floor, with b_ref the star's local background and
/// var_floor = sky / G + (read noise / G)^2.
#[derive(Debug, Clone, Copy)]
pub struct VarianceModel {
    pub gain_e_per_adu: f64,
    pub background_adu: f64,
    pub floor_adu2: f64,
}

impl VarianceModel {
    fn weight(&self, model: f64) -> f64 {
        let v = (model - self.background_adu).max(0.0) / self.gain_e_per_adu + self.floor_adu2;
        1.0 / v.max(1e-12)
    }
}

/// A pixel's weight: from the model's variance when the fit weights by it, else the pixel's own
/// (unit or 1/M) weight; both analytic models weight alike.
fn weight_of(variance: Option<&VarianceModel>, pixel: &Pixel, model: f64) -> f64 {
    match variance {
        Some(v) => v.weight(model),
        None => pixel.weight,
    }
}

/// alpha * exp(-r^2 / (2 s^2)) + beta; parameters (x_c, y_c, alpha, s, beta).
#[derive(Debug, Clone, Copy)]
pub struct Gaussian {
    pub variance: Option<VarianceModel>,
}

impl Model<5> for Gaussian {
    #[inline]
    fn eval(&self, p: &[f64; 5], x: f64, y: f64, g: &mut [f64; 5]) -> f64 {
        let (dx, dy) = (x - p[0], y - p[1]);
        let inv_s2 = 1.0 / (p[3] * p[3]);
        let r2 = dx * dx + dy * dy;
        let e = (-0.5 * r2 * inv_s2).exp();
        let ae = p[2] * e;
        g[0] = ae * dx * inv_s2;
        g[1] = ae * dy * inv_s2;
        g[2] = e;
        g[3] = ae * r2 * inv_s2 / p[3];
        g[4] = 1.0;
        ae + p[4]
    }

    fn weight(&self, pixel: &Pixel, model: f64) -> f64 {
        weight_of(self.variance.as_ref(), pixel, model)
    }

    fn model_weights(&self) -> bool {
        self.variance.is_some()
    }

    fn admissible(&self, p: &[f64; 5]) -> bool {
        p[3] > 0.05
    }
}

/// alpha * (1 + r^2 / r0^2)^(-b) + c; parameters (x_c, y_c, alpha, r0, b, c), b the Moffat beta.
#[derive(Debug, Clone, Copy)]
pub struct Moffat {
    pub variance: Option<VarianceModel>,
}

/// Admissible Moffat beta range: below 0.5 the profile has no useful core, above 50 it is a
/// Gaussian already and beta is no longer constrained.
pub const MOFFAT_BETA_RANGE: (f64, f64) = (0.5, 50.0);

impl Model<6> for Moffat {
    #[inline]
    fn eval(&self, p: &[f64; 6], x: f64, y: f64, g: &mut [f64; 6]) -> f64 {
        let (dx, dy) = (x - p[0], y - p[1]);
        let inv_r02 = 1.0 / (p[3] * p[3]);
        let r2 = dx * dx + dy * dy;
        let u = 1.0 + r2 * inv_r02;
        let ln_u = u.ln();
        let pw = (-p[4] * ln_u).exp();
        let apw = p[2] * pw;
        // d/dr^2 of alpha u^-b = -alpha b u^(-b-1) / r0^2
        let common = apw * p[4] / u * 2.0 * inv_r02;
        g[0] = common * dx;
        g[1] = common * dy;
        g[2] = pw;
        g[3] = common * r2 / p[3];
        g[4] = -apw * ln_u;
        g[5] = 1.0;
        apw + p[5]
    }

    fn weight(&self, pixel: &Pixel, model: f64) -> f64 {
        weight_of(self.variance.as_ref(), pixel, model)
    }

    fn model_weights(&self) -> bool {
        self.variance.is_some()
    }

    fn admissible(&self, p: &[f64; 6]) -> bool {
        p[3] > 0.05 && p[4] > MOFFAT_BETA_RANGE.0 && p[4] < MOFFAT_BETA_RANGE.1
    }
}

/// Moffat FWHM = 2 r0 sqrt(2^(1/beta) - 1).
pub fn moffat_fwhm(r0: f64, beta: f64) -> f64 {
    2.0 * r0 * (2f64.powf(1.0 / beta) - 1.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_grad<const N: usize, M: Model<N>>(m: &M, p: [f64; N]) {
        let (x, y) = (3.7, -1.2);
        let mut g = [0.0; N];
        m.eval(&p, x, y, &mut g);
        let mut scratch = [0.0; N];
        for k in 0..N {
            let h = 1e-6 * p[k].abs().max(1.0);
            let (mut a, mut b) = (p, p);
            a[k] += h;
            b[k] -= h;
            let num = (m.eval(&a, x, y, &mut scratch) - m.eval(&b, x, y, &mut scratch)) / (2.0 * h);
            assert!(
                (num - g[k]).abs() <= 1e-6 * num.abs().max(1e-3),
                "param {k}: analytic {} numeric {num}",
                g[k]
            );
        }
    }

    #[test]
    fn analytic_gradients_match_differences() {
        check_grad(&Gaussian { variance: None }, [2.9, -0.4, 800.0, 1.7, 100.0]);
        check_grad(
            &Moffat { variance: None },
            [2.9, -0.4, 800.0, 2.2, 2.8, 100.0],
        );
    }

    #[test]
    fn moffat_fwhm_matches_science_table() {
        // docs/method/simulation.md#moffat-width: FWHM = 1.7684 r0 for beta = 1.2.
        assert!((moffat_fwhm(1.0, 1.2) - 1.7684).abs() < 1e-4);
    }
}
