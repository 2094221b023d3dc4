//! The logistic precision-premium curve of docs/method/premium.md#curve:
//! sigma(s) = S_inf + (S_0 - S_inf) / (1 + exp((s - s_0) / w)), fitted by weighted least squares
//! to the binned medians, each bin weighted by its number of pairs over its value squared
//! (the relative error of a median of n values falls as 1/sqrt(n)). The levels are linear
//! parameters, so a grid over (s_0, w) with the levels solved exactly finds the global minimum
//! that a start-value fit can miss.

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

/// The logistic model, restricted to transitions inside the sampled separations, widths inside
/// the grid's and positive levels: outside them the bins do not determine the four parameters.
struct Logistic {
    s_lo: f64,
    s_hi: f64,
    w_lo: f64,
    w_hi: f64,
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
        p.iter().all(|v| v.is_finite())
            && (self.s_lo..=self.s_hi).contains(&p[0])
            && (self.w_lo..=self.w_hi).contains(&p[1])
            && p[2] > 0.0
            && p[3] > 0.0
    }
}

/// Why a run has no curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoCurve {
    /// `fit_curve = false`.
    NotAsked,
    /// Fewer than [`MIN_BINS`] bins.
    TooFewBins(usize),
    /// A constant describes the bins as well: the F statistic of the three extra parameters
    /// is below [`MIN_F`].
    Flat { f: f64 },
    /// The best transition lies at the end of the sampled separations: the bins show one side
    /// of it only.
    AtEdge { s0_arcsec: f64 },
    /// A level of the best fit is not positive.
    NonPositive,
    /// The best fit falls with separation, where the premium can only rise: pairs further apart
    /// share less of the frame's errors.
    Falls { s_0_mas: f64, s_inf_mas: f64 },
}

impl std::fmt::Display for NoCurve {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoCurve::NotAsked => write!(f, "fit_curve = false"),
            NoCurve::TooFewBins(n) => write!(f, "{n} bins (a curve needs {MIN_BINS})"),
            NoCurve::Flat { f: v } => write!(
                f,
                "the bins are flat: a constant fits them as well (F = {v:.1}, a curve needs {MIN_F})"
            ),
            NoCurve::AtEdge { s0_arcsec } => write!(
                f,
                "the best transition, s_0 = {s0_arcsec:.0}\", is at the end of the sampled separations"
            ),
            NoCurve::NonPositive => write!(f, "the best fit has a level <= 0"),
            NoCurve::Falls { s_0_mas, s_inf_mas } => write!(
                f,
                "the best fit falls with separation (S_0 {s_0_mas:.2} mas above S_inf {s_inf_mas:.2} mas)"
            ),
        }
    }
}

/// A fitted curve and its weighted chi2 (weights n_pairs / value^2) over `n_bins` bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveFit {
    pub curve: Curve,
    pub chi2: f64,
    pub n_bins: usize,
}

/// Four parameters and at least one degree of freedom.
pub const MIN_BINS: usize = 5;
/// The F statistic (3 and n - 4 degrees of freedom) a curve needs over a constant: about the
/// 1 % point for 10 or more bins, stricter for fewer.
pub const MIN_F: f64 = 5.0;
/// Grid nodes over s_0 (inside the sampled separations) and over w (log-spaced from half the
/// bin spacing to twice the span).
const GRID_S0: usize = 81;
const GRID_W: usize = 61;

/// The levels (S_inf, S_0) that minimise the weighted chi2 for a given (s_0, w), and that chi2:
/// the model is linear in them, y = S_inf + (S_0 - S_inf) f with f = 1 / (1 + exp((s - s_0)/w)).
fn levels(pts: &[Pixel], s0: f64, w: f64) -> Option<(f64, f64, f64)> {
    let (mut sw, mut sf, mut sff, mut sy, mut sfy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let f = 1.0 / (1.0 + ((p.x - s0) / w).exp());
        sw += p.weight;
        sf += p.weight * f;
        sff += p.weight * f * f;
        sy += p.weight * p.value;
        sfy += p.weight * f * p.value;
    }
    let det = sw * sff - sf * sf;
    if det.is_nan() || det <= 1e-12 * sw * sw {
        return None;
    }
    let a = (sff * sy - sf * sfy) / det;
    let b = (sw * sfy - sf * sy) / det;
    let chi2 = pts
        .iter()
        .map(|p| {
            let f = 1.0 / (1.0 + ((p.x - s0) / w).exp());
            p.weight * (p.value - a - b * f).powi(2)
        })
        .sum();
    Some((a, a + b, chi2))
}

/// Fits the curve: the weighted chi2 is minimised over a grid of (s_0, w) with the two levels
/// solved exactly at each node, then refined by Levenberg-Marquardt from the best node (kept
/// only where it lowers the chi2 inside the grid's bounds). No curve, with the reason, when the
/// bins are too few, flat, or show one side of the transition only
/// (docs/method/premium.md#curve).
pub fn fit_curve(bins: &[Bin]) -> Result<CurveFit, NoCurve> {
    if bins.len() < MIN_BINS {
        return Err(NoCurve::TooFewBins(bins.len()));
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
    let (lo, hi) = (pts[0].x, pts[pts.len() - 1].x);
    let span = hi - lo;
    let spacing = pts
        .windows(2)
        .map(|w| w[1].x - w[0].x)
        .fold(f64::INFINITY, f64::min);
    let (w_lo, w_hi) = (0.5 * spacing, 2.0 * span);
    let mut best: Option<(f64, f64, f64, f64, f64)> = None;
    for i in 0..GRID_S0 {
        let s0 = lo + span * i as f64 / (GRID_S0 - 1) as f64;
        for j in 0..GRID_W {
            let w = w_lo * (w_hi / w_lo).powf(j as f64 / (GRID_W - 1) as f64);
            if let Some((s_inf, s_0, chi2)) = levels(&pts, s0, w) {
                if best.is_none_or(|b| chi2 < b.4) {
                    best = Some((s0, w, s_inf, s_0, chi2));
                }
            }
        }
    }
    let Some((s0, w, s_inf, s_0, mut chi2)) = best else {
        return Err(NoCurve::Flat { f: 0.0 });
    };
    let mut curve = Curve {
        s0_arcsec: s0,
        w_arcsec: w,
        s_inf_mas: s_inf,
        s_0_mas: s_0,
    };
    let model = Logistic {
        s_lo: lo,
        s_hi: hi,
        w_lo,
        w_hi,
    };
    let opts = lsq::Options {
        max_iter: 200,
        tol_position_px: 1e-9,
        tol_chi2_rel: 1e-14,
    };
    if let Ok(sol) = lsq::solve(&model, &pts, [s0, w, s_inf, s_0], &opts) {
        if sol.chi2 < chi2 && model.admissible(&sol.params) {
            let p = sol.params;
            chi2 = sol.chi2;
            curve = Curve {
                s0_arcsec: p[0],
                w_arcsec: p[1],
                s_inf_mas: p[2],
                s_0_mas: p[3],
            };
        }
    }
    let wsum: f64 = pts.iter().map(|p| p.weight).sum();
    let mean = pts.iter().map(|p| p.weight * p.value).sum::<f64>() / wsum;
    let chi2_const: f64 = pts
        .iter()
        .map(|p| p.weight * (p.value - mean).powi(2))
        .sum();
    let dof = (pts.len() - 4) as f64;
    let f = if chi2 > 0.0 {
        (chi2_const - chi2) / 3.0 / (chi2 / dof)
    } else {
        f64::INFINITY
    };
    if f < MIN_F {
        return Err(NoCurve::Flat { f });
    }
    // A minimum on the bound of s_0: the chi2 would fall further outside the data.
    let on_bound = 1e-9 * span;
    if curve.s0_arcsec <= lo + on_bound || curve.s0_arcsec >= hi - on_bound {
        return Err(NoCurve::AtEdge {
            s0_arcsec: curve.s0_arcsec,
        });
    }
    if !(curve.s_0_mas > 0.0 && curve.s_inf_mas > 0.0) {
        return Err(NoCurve::NonPositive);
    }
    if curve.s_0_mas >= curve.s_inf_mas {
        return Err(NoCurve::Falls {
            s_0_mas: curve.s_0_mas,
            s_inf_mas: curve.s_inf_mas,
        });
    }
    Ok(CurveFit {
        curve,
        chi2,
        n_bins: pts.len(),
    })
}

/// The spread of the curve over the bootstrap's replicates (docs/method/premium.md#curve).
#[derive(Debug, Clone, PartialEq)]
pub struct CurveErrors {
    /// Standard deviations over the replicates of S_0, S_inf (mas), s_0 and w (arcsec).
    pub s_0_mas: f64,
    pub s_inf_mas: f64,
    pub s0_arcsec: f64,
    pub w_arcsec: f64,
    /// Replicates whose bins gave a curve, of those drawn.
    pub fitted: usize,
    pub drawn: usize,
    /// (s, 16th, 84th percentile of the replicates' curves) at 101 separations over the bins.
    pub band: Vec<(f64, f64, f64)>,
}

/// The curve fitted again to each replicate's bin medians; None without replicates, NaN errors
/// and no band with fewer than ten that give a curve. Only the draws that pass the fit's rules
/// count, so where many fail the errors are lower bounds (docs/method/premium.md#curve).
pub fn errors(bins: &[Bin], replicates: &[Vec<f64>]) -> Option<CurveErrors> {
    use rayon::prelude::*;
    let curves: Vec<Curve> = replicates
        .par_iter()
        .filter_map(|r| {
            let b: Vec<Bin> = bins
                .iter()
                .zip(r)
                .filter(|(_, m)| m.is_finite())
                .map(|(b, &m)| Bin {
                    median_mas: m,
                    ..*b
                })
                .collect();
            fit_curve(&b).ok().map(|f| f.curve)
        })
        .collect();
    if replicates.is_empty() {
        return None;
    }
    if curves.len() < 10 {
        return Some(CurveErrors {
            s_0_mas: f64::NAN,
            s_inf_mas: f64::NAN,
            s0_arcsec: f64::NAN,
            w_arcsec: f64::NAN,
            fitted: curves.len(),
            drawn: replicates.len(),
            band: Vec::new(),
        });
    }
    let std = |f: fn(&Curve) -> f64| {
        super::bootstrap::sample_std(&curves.iter().map(f).collect::<Vec<_>>())
    };
    let centre = |b: &Bin| 0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec);
    let (lo, hi) = (centre(bins.first()?), centre(bins.last()?));
    let band = (0..=100)
        .map(|k| {
            let s = lo + (hi - lo) * k as f64 / 100.0;
            let mut v: Vec<f64> = curves.iter().map(|c| c.eval(s)).collect();
            v.sort_by(f64::total_cmp);
            let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
            (s, q(0.16), q(0.84))
        })
        .collect();
    Some(CurveErrors {
        s_0_mas: std(|c| c.s_0_mas),
        s_inf_mas: std(|c| c.s_inf_mas),
        s0_arcsec: std(|c| c.s0_arcsec),
        w_arcsec: std(|c| c.w_arcsec),
        fitted: curves.len(),
        drawn: replicates.len(),
        band,
    })
}
