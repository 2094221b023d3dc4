//! The logistic precision-premium curve of docs/method/premium.md#curve:
//! sigma(s) = S_inf + (S_0 - S_inf) / (1 + exp((s - s_0) / w)), fitted by weighted least squares
//! to the binned medians, each bin weighted by its number of pairs over its value squared
//! (the relative error of a median of n values falls as 1/sqrt(n)).

use super::Bin;
use crate::lsq::{self, Model, Pixel};

/// Fitted curve parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curve {
    /// Level at large separation (mas).
    pub s_inf_mas: f64,
    /// Level at small separation (mas).
    pub s_0_mas: f64,
    /// Separation of the transition (arcsec).
    pub s0_arcsec: f64,
    /// Width of the transition (arcsec).
    pub w_arcsec: f64,
}

impl Curve {
    pub fn eval(&self, s_arcsec: f64) -> f64 {
        self.s_inf_mas
            + (self.s_0_mas - self.s_inf_mas)
                / (1.0 + ((s_arcsec - self.s0_arcsec) / self.w_arcsec).exp())
    }
}

/// The logistic model, restricted to transitions inside the sampled separations and positive
/// levels: outside them the four parameters are not determined by the bins.
struct Logistic {
    s_lo: f64,
    s_hi: f64,
}

impl Model<4> for Logistic {
    fn eval(&self, p: &[f64; 4], s: f64, _y: f64, g: &mut [f64; 4]) -> f64 {
        // p = [s0, w, S_inf, S_0]; s0 and w lead because the solver's position tolerance
        // watches parameters 0 and 1.
        let e = ((s - p[0]) / p[1]).exp();
        let d = 1.0 + e;
        let amp = p[3] - p[2];
        g[0] = amp * e / (p[1] * d * d);
        g[1] = amp * e * (s - p[0]) / (p[1] * p[1] * d * d);
        g[2] = 1.0 - 1.0 / d;
        g[3] = 1.0 / d;
        p[2] + amp / d
    }

    fn admissible(&self, p: &[f64; 4]) -> bool {
        let span = self.s_hi - self.s_lo;
        p.iter().all(|v| v.is_finite())
            && p[0] >= self.s_lo - 0.5 * span
            && p[0] <= self.s_hi + 0.5 * span
            && p[1] > 1e-3 * span
            && p[1] < 2.0 * span
            && p[2] > 0.0
            && p[3] > 0.0
    }
}

/// Fits the curve; None when there are fewer than five bins or the fit does not converge
/// inside the admissible region (a flat run of bins does not fix s_0 and w).
pub fn fit_curve(bins: &[Bin]) -> Option<Curve> {
    if bins.len() < 5 {
        return None;
    }
    let pts: Vec<Pixel> = bins
        .iter()
        .map(|b| Pixel {
            x: 0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec),
            y: 0.0,
            value: b.median_mas,
            weight: b.n_pairs as f64 / b.median_mas.max(1e-6).powi(2),
        })
        .collect();
    let lo = pts.first()?;
    let hi = pts.last()?;
    let span = hi.x - lo.x;
    let p0 = [lo.x + span / 4.0, span / 8.0, hi.value, lo.value];
    let opts = lsq::Options {
        max_iter: 200,
        tol_position_px: 1e-6,
        tol_chi2_rel: 1e-12,
    };
    let model = Logistic {
        s_lo: lo.x,
        s_hi: hi.x,
    };
    let sol = lsq::solve(&model, &pts, p0, &opts).ok()?;
    let p = sol.params;
    // A fit that stopped against the admissible region (a step in the data sharper than a bin,
    // a level at zero) describes no transition the bins can show.
    let spacing = pts
        .windows(2)
        .map(|w| w[1].x - w[0].x)
        .fold(f64::INFINITY, f64::min);
    let min_value = pts.iter().map(|q| q.value).fold(f64::INFINITY, f64::min);
    let curve = Curve {
        s0_arcsec: p[0],
        w_arcsec: p[1],
        s_inf_mas: p[2],
        s_0_mas: p[3],
    };
    if !sol.converged || p[1] < 0.5 * spacing || curve.eval(lo.x) < 0.5 * min_value {
        return None;
    }
    Some(curve)
}
