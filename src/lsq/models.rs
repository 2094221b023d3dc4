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
    /// The expected variance (ADU^2) of a pixel whose model value is `model`.
    pub fn variance(&self, model: f64) -> f64 {
        (model - self.background_adu).max(0.0) / self.gain_e_per_adu + self.floor_adu2
    }

    fn weight(&self, model: f64) -> f64 {
        1.0 / self.variance(model).max(1e-12)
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

/// The circular Moffat in its Gaussian-limit form (docs/method/centering.md#moffat):
/// alpha (1 + u r^2 / (2 s^2))^(-1/u) + c, parameters (x_c, y_c, alpha, s, u, c) with u = 1/beta.
/// It is Moffat's alpha (1 + r^2 / r0^2)^(-beta) + c with r0^2 = 2 s^2 beta, and tends to the
/// Gaussian of sigma s as u -> 0. In (r0, beta) a star whose core is Gaussian-like sends beta
/// and r0 to infinity together along a curved valley the solver creeps through for hundreds of
/// iterations; in (s, u) that star sits at u = 0, the closed lower bound, at a finite point.
#[derive(Debug, Clone, Copy)]
pub struct Moffat {
    pub variance: Option<VarianceModel>,
}

/// Bounds of u = 1/beta: 0 is the Gaussian limit (beta -> infinity); beta below 0.5 leaves no
/// useful core.
pub const MOFFAT_U_RANGE: (f64, f64) = (0.0, 2.0);

/// Below this |u q| (q = r^2 / (2 s^2)) the u-derivative is summed as its series, where the
/// closed form cancels.
const SERIES_BELOW: f64 = 1e-3;

impl Model<6> for Moffat {
    #[inline]
    fn eval(&self, p: &[f64; 6], x: f64, y: f64, g: &mut [f64; 6]) -> f64 {
        let (dx, dy) = (x - p[0], y - p[1]);
        let inv_s2 = 1.0 / (p[3] * p[3]);
        let q = 0.5 * (dx * dx + dy * dy) * inv_s2;
        let u = p[4];
        let t = u * q;
        let ln1p = t.ln_1p();
        // (1 + t)^(-1/u) = exp(-ln(1 + t) / u), exp(-q) at u = 0.
        let f = if u != 0.0 {
            (-ln1p / u).exp()
        } else {
            (-q).exp()
        };
        let af = p[2] * f;
        // d f / d q = -f / (1 + t).
        let k = af / (1.0 + t);
        g[0] = k * dx * inv_s2;
        g[1] = k * dy * inv_s2;
        g[2] = f;
        g[3] = k * 2.0 * q / p[3];
        // d ln f / d u = [ln(1 + t) - t / (1 + t)] / u^2 = q^2 (1/2 - 2t/3 + 3t^2/4 - ...).
        let dlnf_du = if t.abs() < SERIES_BELOW {
            q * q * (0.5 - t * (2.0 / 3.0 - t * (0.75 - 0.8 * t)))
        } else {
            (ln1p - t / (1.0 + t)) / (u * u)
        };
        g[4] = af * dlnf_du;
        g[5] = 1.0;
        af + p[5]
    }

    fn weight(&self, pixel: &Pixel, model: f64) -> f64 {
        weight_of(self.variance.as_ref(), pixel, model)
    }

    fn model_weights(&self) -> bool {
        self.variance.is_some()
    }

    fn admissible(&self, p: &[f64; 6]) -> bool {
        p[3] > 0.05
    }

    fn bounds(&self) -> [(f64, f64); 6] {
        let free = (f64::NEG_INFINITY, f64::INFINITY);
        [free, free, free, free, MOFFAT_U_RANGE, free]
    }
}

/// Moffat FWHM = 2 r0 sqrt(2^(1/beta) - 1).
pub fn moffat_fwhm(r0: f64, beta: f64) -> f64 {
    2.0 * r0 * (2f64.powf(1.0 / beta) - 1.0).sqrt()
}

/// The same FWHM in the (s, u) form of [`Moffat`]: 2 s sqrt(2 (2^u - 1) / u), which is the
/// Gaussian's 2 s sqrt(2 ln 2) at u = 0.
pub fn moffat_fwhm_su(s: f64, u: f64) -> f64 {
    let ratio = if u > 0.0 {
        (u * std::f64::consts::LN_2).exp_m1() / u
    } else {
        std::f64::consts::LN_2
    };
    2.0 * s * (2.0 * ratio).sqrt()
}

/// Total flux of the (s, u) Moffat of amplitude `alpha`: pi alpha r0^2 / (beta - 1) =
/// 2 pi alpha s^2 / (1 - u), infinite for u >= 1 (beta <= 1).
pub fn moffat_total_su(alpha: f64, s: f64, u: f64) -> f64 {
    if u < 1.0 {
        2.0 * std::f64::consts::PI * alpha * s * s / (1.0 - u)
    } else {
        f64::INFINITY
    }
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
        // u = 1/2.8 (closed form), u = 1e-4 (series) and u = 0 (the Gaussian limit).
        for u in [1.0 / 2.8, 1e-4, 0.0] {
            check_grad(
                &Moffat { variance: None },
                [2.9, -0.4, 800.0, 2.2, u, 100.0],
            );
        }
    }

    /// The (s, u) form is Moffat's (r0, beta) profile with r0^2 = 2 s^2 beta, and the Gaussian
    /// at u = 0; its FWHM and flux are Moffat's.
    #[test]
    fn su_form_is_the_moffat_and_the_gaussian_limit() {
        let (alpha, s, beta): (f64, f64, f64) = (800.0, 1.7, 2.8);
        let r0 = s * (2.0 * beta).sqrt();
        let mut g = [0.0; 6];
        for (x, y) in [(0.0, 0.0), (1.3, -0.4), (3.0, 2.0), (6.0, 0.5)] {
            let r2: f64 = x * x + y * y;
            let m = Moffat { variance: None }.eval(
                &[0.0, 0.0, alpha, s, 1.0 / beta, 0.0],
                x,
                y,
                &mut g,
            );
            let want = alpha * (1.0 + r2 / (r0 * r0)).powf(-beta);
            assert!(
                (m - want).abs() <= 1e-12 * want,
                "({x}, {y}): {m} vs {want}"
            );
            let gauss =
                Moffat { variance: None }.eval(&[0.0, 0.0, alpha, s, 0.0, 0.0], x, y, &mut g);
            let want = alpha * (-r2 / (2.0 * s * s)).exp();
            assert!((gauss - want).abs() <= 1e-12 * want, "u = 0 at ({x}, {y})");
        }
        assert!((moffat_fwhm_su(s, 1.0 / beta) - moffat_fwhm(r0, beta)).abs() < 1e-12);
        assert!((moffat_fwhm_su(s, 0.0) - 2.354820045 * s).abs() < 1e-8);
        let total = std::f64::consts::PI * alpha * r0 * r0 / (beta - 1.0);
        assert!((moffat_total_su(alpha, s, 1.0 / beta) - total).abs() < 1e-9 * total);
    }

    #[test]
    fn moffat_fwhm_matches_science_table() {
        // docs/method/simulation.md#moffat-width: FWHM = 1.7684 r0 for beta = 1.2.
        assert!((moffat_fwhm(1.0, 1.2) - 1.7684).abs() < 1e-4);
    }
}
