//! Least-squares fit of the plate model with sigma clipping and order fall-back, weighted by
//! each star's variance (docs/method/plate.md#weights) or with unit weights.

use serde::{Deserialize, Serialize};

use super::terms::{MAX_ORDER, Normalisation, eval_terms, n_terms};
use super::{Error, MAS_PER_RAD, Params, Weights};
use crate::lsq::linalg::{Matrix, lstsq_qr, lstsq_qr_cov};

/// Residuals below this (mas) are never clipped: exact synthetic data leaves rounding noise
/// of ~1e-9 mas whose own "3 sigma" tail would otherwise be rejected.
const CLIP_FLOOR_MAS: f64 = 1e-6;

/// Smallest variance (mas^2) a star is given, so that a star without known errors on exact
/// data (sigma_extra -> 0) does not get an infinite weight.
const VAR_FLOOR_MAS2: f64 = CLIP_FLOOR_MAS * CLIP_FLOOR_MAS;

/// Fit-and-estimate rounds of sigma_extra per clipping pass, at most; they stop when sigma_extra^2
/// changes by less than `EXTRA_TOL` of itself.
const MAX_EXTRA_ROUNDS: usize = 30;
const EXTRA_TOL: f64 = 1e-4;

/// One matched star: measured pixel position and the catalogue's standard coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateInput {
    /// 0-based pixel position.
    pub x: f64,
    pub y: f64,
    /// Catalogue standard coordinates about the frame's tangent point, radians.
    pub xi_rad: f64,
    pub eta_rad: f64,
    /// Magnitude for the magnitude term (ignored without it).
    pub mag: f64,
    /// Centering errors (1 sigma) on x and y, pixels; None where unknown (counted as 0).
    pub center_err_px: Option<[f64; 2]>,
    /// Variance of the catalogue position at the frame's epoch on xi and eta, mas^2; None
    /// where the catalogue gives no errors (counted as 0).
    pub catalog_var_mas2: Option<[f64; 2]>,
}

impl PlateInput {
    /// A star without known errors.
    pub fn new(x: f64, y: f64, xi_rad: f64, eta_rad: f64, mag: f64) -> Self {
        PlateInput {
            x,
            y,
            xi_rad,
            eta_rad,
            mag,
            center_err_px: None,
            catalog_var_mas2: None,
        }
    }
}

/// O-C of one input star (observed = the plate model at its pixel position, minus the catalogue).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StarResidual {
    pub dxi_mas: f64,
    pub deta_mas: f64,
    /// Whether the star was kept in the final fit (not clipped).
    pub used: bool,
}

/// Record of a fall-back to a lower order because there were too few stars.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fallback {
    pub requested_order: u8,
    pub used_order: u8,
    /// Usable stars when the fall-back was decided.
    pub n_stars: usize,
    /// Stars the requested order needs (3 per term and axis).
    pub needed: usize,
}

/// What a fit knows of its errors (docs/method/plate.md#weights): the variance model of the
/// stars and the covariance of the coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlateErrors {
    pub weights: Weights,
    /// The per-frame extra error (image motion, unmodelled terms) that, added in quadrature to
    /// each star's centering and catalogue errors, gives the used stars' normalised O-C unit
    /// variance; 0 when those errors explain the scatter already. mas.
    pub sigma_extra_mas: f64,
    /// Sum over the used stars and both axes of O-C^2 / (centering^2 + catalogue^2 +
    /// sigma_extra^2), divided by 2 n_used - n_constants: 1, or below 1 when sigma_extra is 0.
    pub chi2_reduced: f64,
    /// The linear part d(xi, eta)/d(x, y) at the frame centre, rad/px, that maps centering
    /// errors into the tangent plane: [[dxi/dx, dxi/dy], [deta/dx, deta/dy]].
    pub jacobian_rad_per_px: [[f64; 2]; 2],
    /// Covariance of the coefficients of each axis, row-major (n x n for the n coefficients of
    /// an axis), rad^2; empty when the solution does not come from a fit.
    pub xi_cov_rad2: Vec<f64>,
    pub eta_cov_rad2: Vec<f64>,
}

impl Default for PlateErrors {
    /// No error model: a solution that was not fitted.
    fn default() -> Self {
        PlateErrors {
            weights: Weights::default(),
            sigma_extra_mas: f64::NAN,
            chi2_reduced: f64::NAN,
            jacobian_rad_per_px: [[f64::NAN; 2]; 2],
            xi_cov_rad2: Vec::new(),
            eta_cov_rad2: Vec::new(),
        }
    }
}

/// A fitted plate model: xi = sum A_pq X^p Y^q [+ A_m (m - m_ref)], the same for eta with B.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlateSolution {
    /// The order actually fitted (lower than requested after a fall-back).
    pub order: u8,
    pub fallback: Option<Fallback>,
    pub magnitude_term: bool,
    pub norm: Normalisation,
    /// Magnitude zero point of the magnitude term (median input magnitude).
    pub mag_ref: f64,
    /// A_pq in the term order of [`super::exponents`], radians; then A_m (rad/mag) with the magnitude term.
    pub xi_coeffs_rad: Vec<f64>,
    pub eta_coeffs_rad: Vec<f64>,
    /// rms of the O-C of the used stars per axis, mas (divided by N, not N - terms; unweighted).
    pub rms_xi_mas: f64,
    pub rms_eta_mas: f64,
    pub n_used: usize,
    pub n_rejected: usize,
    /// Clipping passes that rejected something.
    pub passes: u32,
    /// One per input star, in input order.
    pub residuals: Vec<StarResidual>,
    pub errors: PlateErrors,
}

/// The model's terms at one star: the polynomial terms, then m - m_ref with the magnitude term.
/// Returns how many of `t` it filled.
fn design_row(
    order: u8,
    with_mag: bool,
    norm: &Normalisation,
    mag_ref: f64,
    (x, y, mag): (f64, f64, f64),
    t: &mut [f64; 16],
) -> usize {
    debug_assert!(order <= MAX_ORDER);
    let nt = n_terms(order);
    let (xn, yn) = norm.apply(x, y);
    eval_terms(order, xn, yn, &mut t[..nt]);
    if with_mag {
        t[nt] = mag - mag_ref;
        nt + 1
    } else {
        nt
    }
}

impl PlateSolution {
    /// Standard coordinates (radians) of a pixel position; `mag` matters only with the magnitude term.
    pub fn apply(&self, x: f64, y: f64, mag: f64) -> (f64, f64) {
        let mut t = [0.0; 16];
        let n = self.row(x, y, mag, &mut t);
        let mut xi = 0.0;
        let mut eta = 0.0;
        for k in 0..n {
            xi += self.xi_coeffs_rad[k] * t[k];
            eta += self.eta_coeffs_rad[k] * t[k];
        }
        (xi, eta)
    }

    fn row(&self, x: f64, y: f64, mag: f64, t: &mut [f64; 16]) -> usize {
        let with_mag = self.magnitude_term;
        design_row(
            self.order,
            with_mag,
            &self.norm,
            self.mag_ref,
            (x, y, mag),
            t,
        )
    }

    /// Number of constants of the model (both axes).
    pub fn n_constants(&self) -> usize {
        2 * (n_terms(self.order) + usize::from(self.magnitude_term))
    }

    /// The linear part at the frame centre: d(xi, eta)/d(x, y) in rad/px, [[dxi/dx, dxi/dy], [deta/dx, deta/dy]].
    pub fn jacobian_at(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let h = 0.5;
        let (xa, ea) = self.apply(x + h, y, self.mag_ref);
        let (xb, eb) = self.apply(x - h, y, self.mag_ref);
        let (xc, ec) = self.apply(x, y + h, self.mag_ref);
        let (xd, ed) = self.apply(x, y - h, self.mag_ref);
        [
            [(xa - xb) / (2.0 * h), (xc - xd) / (2.0 * h)],
            [(ea - eb) / (2.0 * h), (ec - ed) / (2.0 * h)],
        ]
    }

    /// The 1-sigma error (mas) on (xi, eta) of the position this plate gives a star measured
    /// at (x, y) with centering errors `center_err_px` (None: unknown, counted as 0): the
    /// centering error through the linear part, the per-frame sigma_extra and the plate's own
    /// error at the star ([`Self::plate_error_mas`]), in quadrature
    /// (docs/method/plate.md#errors-of-the-positions). NaN when the solution has no covariance.
    pub fn position_error_mas(
        &self,
        x: f64,
        y: f64,
        mag: f64,
        center_err_px: Option<[f64; 2]>,
    ) -> (f64, f64) {
        let e = &self.errors;
        let (px, pe) = self.plate_error_mas(x, y, mag);
        let c = center_var_mas2(&e.jacobian_rad_per_px, center_err_px);
        let extra = e.sigma_extra_mas * e.sigma_extra_mas;
        (
            (c[0] + extra + px * px).sqrt(),
            (c[1] + extra + pe * pe).sqrt(),
        )
    }

    /// The error (mas) of the model itself at (x, y) on (xi, eta): sqrt(t^T Cov t) with t the
    /// model's terms there and Cov the coefficients' covariance. NaN without a covariance.
    pub fn plate_error_mas(&self, x: f64, y: f64, mag: f64) -> (f64, f64) {
        let e = &self.errors;
        let mut t = [0.0; 16];
        let n = self.row(x, y, mag, &mut t);
        if e.xi_cov_rad2.len() != n * n || e.eta_cov_rad2.len() != n * n {
            return (f64::NAN, f64::NAN);
        }
        let quad = |cov: &[f64]| -> f64 {
            let mut s = 0.0;
            for i in 0..n {
                for j in 0..n {
                    s += t[i] * cov[i * n + j] * t[j];
                }
            }
            s.max(0.0).sqrt() * MAS_PER_RAD
        };
        (quad(&e.xi_cov_rad2), quad(&e.eta_cov_rad2))
    }
}

/// The centering variance on (xi, eta), mas^2: the diagonal of J diag(sx^2, sy^2) J^T.
fn center_var_mas2(j: &[[f64; 2]; 2], err_px: Option<[f64; 2]>) -> [f64; 2] {
    let Some([sx, sy]) = err_px else {
        return [0.0; 2];
    };
    let m = MAS_PER_RAD * MAS_PER_RAD;
    [
        (j[0][0] * j[0][0] * sx * sx + j[0][1] * j[0][1] * sy * sy) * m,
        (j[1][0] * j[1][0] * sx * sx + j[1][1] * j[1][1] * sy * sy) * m,
    ]
}

/// Each star's variance on (xi, eta) before sigma_extra, mas^2: centering through `j` plus catalogue.
fn known_variances(stars: &[PlateInput], j: &[[f64; 2]; 2]) -> Vec<[f64; 2]> {
    stars
        .iter()
        .map(|s| {
            let c = center_var_mas2(j, s.center_err_px);
            let k = s.catalog_var_mas2.unwrap_or([0.0; 2]);
            [c[0] + k[0], c[1] + k[1]]
        })
        .collect()
}

/// Fits the plate model of `params` to `stars` measured on a `width_px` x `height_px` frame.
///
/// Clipping is cumulative: a star rejected in one pass stays out. A fall-back to a lower order
/// happens whenever the stars still in the fit number fewer than 3 per term and axis, before
/// the first fit or after a clipping pass.
///
/// With `weights = "inverse_variance"` each star and axis has variance centering^2 (its
/// `center_err_px` through the plate's linear part, taken from the previous fit, a unit-weight
/// one at first) + catalogue^2 + sigma_extra^2; sigma_extra^2 is re-estimated after every fit
/// so that the used stars' normalised O-C have unit variance (counted with weights 1/variance,
/// [`extra_variance`]), until it settles, and clipping rejects stars whose normalised O-C
/// exceeds `clip_sigma` on either axis. With `"unit"` every
/// star weighs 1 and clipping is on each axis's rms; the error model is then evaluated on the
/// final fit (sigma_extra, chi2 and the coefficients' covariance for those weights).
pub fn fit(
    stars: &[PlateInput],
    width_px: f64,
    height_px: f64,
    params: &Params,
) -> Result<PlateSolution, Error> {
    fit_with(stars, width_px, height_px, params, true)
}

/// [`fit`] without the error model: the same coefficients, residuals and clipping, and
/// `errors` left at its default (no covariance; sigma_extra only as the weights used it). For
/// the matcher, which refits many candidate matches and needs only the model.
pub fn fit_model(
    stars: &[PlateInput],
    width_px: f64,
    height_px: f64,
    params: &Params,
) -> Result<PlateSolution, Error> {
    fit_with(stars, width_px, height_px, params, false)
}

fn fit_with(
    stars: &[PlateInput],
    width_px: f64,
    height_px: f64,
    params: &Params,
    with_errors: bool,
) -> Result<PlateSolution, Error> {
    params.validate()?;
    if !(width_px.is_finite() && height_px.is_finite() && width_px >= 2.0 && height_px >= 2.0) {
        return Err(Error::BadFrame {
            width_px,
            height_px,
        });
    }
    check_inputs(stars, params)?;

    let norm = Normalisation::for_frame(width_px, height_px);
    let mag_ref = if params.magnitude_term {
        // Magnitudes were checked finite above, so the median exists; 0 keeps an empty fit defined.
        let m = crate::stats::median(&stars.iter().map(|s| s.mag).collect::<Vec<_>>());
        if m.is_nan() { 0.0 } else { m }
    } else {
        0.0
    };
    let with_mag = params.magnitude_term;
    let weighted = params.weights == Weights::InverseVariance;
    let n = stars.len();
    let mut used = vec![true; n];
    let mut order = params.order;
    let mut fallback = None;
    let mut passes = 0u32;
    // Inverse variance: each star's known variance (from the last fit's linear part) and sigma_extra^2.
    let mut known: Option<Vec<[f64; 2]>> = None;
    let mut extra2 = 0.0;

    loop {
        let n_used = used.iter().filter(|&&u| u).count();
        let nt = n_terms(order) + usize::from(with_mag);
        if n_used < 3 * nt {
            if order > 1 {
                let requested_needed = 3 * (n_terms(params.order) + usize::from(with_mag));
                order -= 1;
                fallback = Some(Fallback {
                    requested_order: params.order,
                    used_order: order,
                    n_stars: n_used,
                    needed: requested_needed,
                });
                continue;
            }
            return Err(Error::TooFewStars {
                n_stars: n_used,
                needed: 3 * nt,
            });
        }
        let design = Design::new(stars, &used, order, with_mag, &norm, mag_ref);
        let dof = (2 * n_used - 2 * nt) as f64;
        if weighted && known.is_none() {
            // The linear part of a first, unit-weight fit maps the centering errors, and its
            // residuals give the first sigma_extra.
            let (xi_c, eta_c) = design.solve_unit()?;
            let first = design.solution(xi_c, eta_c, fallback, passes);
            let k = known_variances(stars, &first.jacobian_at(norm.x0_px, norm.y0_px));
            extra2 = design.unit_extra_variance(&first, &k)?;
            known = Some(k);
        }
        let (xi_c, eta_c) = match (weighted, &known) {
            (true, Some(k)) => {
                let (xi_c, eta_c, s2) = design.solve_weighted(k, extra2)?;
                extra2 = s2;
                (xi_c, eta_c)
            }
            _ => design.solve_unit()?,
        };
        let sol = design.solution(xi_c, eta_c, fallback, passes);
        let reject: Vec<bool> = if passes >= params.max_passes {
            Vec::new()
        } else {
            match (weighted, &known) {
                // Normalised O-C: each star's own error, sigma_extra included.
                (true, Some(k)) => sol
                    .residuals
                    .iter()
                    .zip(k)
                    .map(|(r, k)| {
                        let lim = |ka: f64| {
                            (params.clip_sigma * (ka + extra2).sqrt()).max(CLIP_FLOOR_MAS)
                        };
                        r.used && (r.dxi_mas.abs() > lim(k[0]) || r.deta_mas.abs() > lim(k[1]))
                    })
                    .collect(),
                _ => {
                    let lim_xi = (params.clip_sigma * sol.rms_xi_mas).max(CLIP_FLOOR_MAS);
                    let lim_eta = (params.clip_sigma * sol.rms_eta_mas).max(CLIP_FLOOR_MAS);
                    sol.residuals
                        .iter()
                        .map(|r| r.used && (r.dxi_mas.abs() > lim_xi || r.deta_mas.abs() > lim_eta))
                        .collect()
                }
            }
        };
        if !reject.contains(&true) {
            if !with_errors {
                let mut sol = sol;
                sol.errors.weights = params.weights;
                if weighted {
                    sol.errors.sigma_extra_mas = extra2.sqrt();
                }
                return Ok(sol);
            }
            return finish(sol, &design, params.weights, known.as_deref(), extra2, dof);
        }
        for (u, r) in used.iter_mut().zip(&reject) {
            if *r {
                *u = false;
            }
        }
        passes += 1;
        if weighted {
            // The next pass maps centering errors through this fit's linear part.
            known = Some(known_variances(
                stars,
                &sol.jacobian_at(norm.x0_px, norm.y0_px),
            ));
        }
    }
}

fn check_inputs(stars: &[PlateInput], params: &Params) -> Result<(), Error> {
    for (index, s) in stars.iter().enumerate() {
        let bad = |v: f64| !v.is_finite();
        if bad(s.x) || bad(s.y) {
            return Err(Error::NonFinite {
                index,
                what: "pixel position",
            });
        }
        if bad(s.xi_rad) || bad(s.eta_rad) {
            return Err(Error::NonFinite {
                index,
                what: "catalogue position",
            });
        }
        if params.magnitude_term && bad(s.mag) {
            return Err(Error::NonFinite {
                index,
                what: "magnitude",
            });
        }
        let bad_pair = |v: Option<[f64; 2]>| {
            v.is_some_and(|v| v.iter().any(|&e| !(e.is_finite() && e >= 0.0)))
        };
        if bad_pair(s.center_err_px) {
            return Err(Error::NonFinite {
                index,
                what: "centering error (must be finite and >= 0)",
            });
        }
        if bad_pair(s.catalog_var_mas2) {
            return Err(Error::NonFinite {
                index,
                what: "catalogue variance (must be finite and >= 0)",
            });
        }
    }
    Ok(())
}

/// The solution as fitted, with its error model (docs/method/plate.md#weights).
///
/// `known` is None for unit weights: the centering errors are then mapped through the final
/// fit's linear part, sigma_extra estimated from its residuals, and the coefficients'
/// covariance is that of the unit-weight estimator, (A^T A)^-1 A^T V A (A^T A)^-1 with V the
/// stars' variances. With inverse-variance weights W = V^-1 it is (A^T W A)^-1.
fn finish(
    mut sol: PlateSolution,
    design: &Design,
    weights: Weights,
    known: Option<&[[f64; 2]]>,
    extra2: f64,
    dof: f64,
) -> Result<PlateSolution, Error> {
    let jacobian = sol.jacobian_at(design.norm.x0_px, design.norm.y0_px);
    let (known, extra2) = match known {
        Some(k) => (k.to_vec(), extra2),
        None => {
            let k = known_variances(design.stars, &jacobian);
            let s2 = design.unit_extra_variance(&sol, &k)?;
            (k, s2)
        }
    };
    let mut chi2 = 0.0;
    for ((r, &u), k) in sol.residuals.iter().zip(design.used).zip(&known) {
        if u {
            chi2 += r.dxi_mas * r.dxi_mas / var_of(k[0], extra2)
                + r.deta_mas * r.deta_mas / var_of(k[1], extra2);
        }
    }
    let to_rad2 = 1.0 / (MAS_PER_RAD * MAS_PER_RAD);
    let mut cov = [Vec::new(), Vec::new()];
    for (axis, c) in cov.iter_mut().enumerate() {
        let v = design.variances(&known, extra2, axis);
        let mas2 = match weights {
            Weights::InverseVariance => design.solve_axis(axis, &v)?.1,
            Weights::Unit => design.covariance_unit(&v)?,
        };
        *c = mas2.into_iter().map(|x| x * to_rad2).collect();
    }
    let [xi_cov, eta_cov] = cov;
    sol.errors = PlateErrors {
        weights,
        sigma_extra_mas: extra2.sqrt(),
        chi2_reduced: chi2 / dof,
        jacobian_rad_per_px: jacobian,
        xi_cov_rad2: xi_cov,
        eta_cov_rad2: eta_cov,
    };
    Ok(sol)
}

/// A star's variance on one axis, mas^2: known + sigma_extra^2, floored.
fn var_of(known: f64, extra2: f64) -> f64 {
    (known + extra2).max(VAR_FLOOR_MAS2)
}

/// One star and axis in the estimate of sigma_extra^2: its O-C^2 (mas^2), known variance
/// (mas^2) and leverage in the fit.
#[derive(Debug, Clone, Copy)]
struct Term {
    r2: f64,
    known: f64,
    leverage: f64,
}

/// sigma_extra^2 (mas^2) from the O-C of a fit: the root s^2 >= 0 of
///
/// ```text
/// sum_i (r_i^2 - (1 - h_i) v_i) / v_i^2 = 0,   v_i = k_i + s^2,
/// ```
///
/// over the used stars and both axes (k the known variance, h the leverage): each normalised
/// O-C^2 r^2 / v has the expectation 1 - h of a residual, averaged with weights 1/v. This is
/// the restricted maximum-likelihood equation of one variance component (Patterson & Thompson
/// 1971); unlike the plain chi2 = dof condition it lets the precise stars, whose weights the
/// extra variance changes most, decide it, instead of the chi2 fluctuations of the many faint
/// ones (docs/method/plate.md#sigma-extra). 0 when the known variances explain the O-C already.
fn extra_variance(terms: &[Term]) -> f64 {
    // g and its derivative in s^2.
    let g = |s2: f64| -> (f64, f64) {
        terms.iter().fold((0.0, 0.0), |(g, dg), t| {
            let v = var_of(t.known, s2);
            let h1 = 1.0 - t.leverage;
            (
                g + (t.r2 - h1 * v) / (v * v),
                dg + (h1 * v - 2.0 * t.r2) / (v * v * v),
            )
        })
    };
    if terms.is_empty() || g(0.0).0 <= 0.0 {
        return 0.0;
    }
    // g < 0 once s^2 exceeds sum r^2 / sum (1 - h) enough: double until it is.
    let dof: f64 = terms.iter().map(|t| 1.0 - t.leverage).sum::<f64>().max(1.0);
    let mut hi = (terms.iter().map(|t| t.r2).sum::<f64>() / dof).max(VAR_FLOOR_MAS2);
    let mut tries = 0;
    while g(hi).0 > 0.0 && tries < 200 {
        hi *= 2.0;
        tries += 1;
    }
    // Newton inside the bracket [lo, hi] (g(lo) > 0 >= g(hi)), bisecting when a step leaves it.
    let mut lo = 0.0;
    let mut s2 = 0.5 * hi;
    for _ in 0..100 {
        let (gv, dg) = g(s2);
        if gv > 0.0 {
            lo = s2;
        } else {
            hi = s2;
        }
        let newton = s2 - gv / dg;
        let next = if dg < 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        let done = (next - s2).abs() <= 1e-10 * next.max(VAR_FLOOR_MAS2) || hi - lo <= 1e-12 * hi;
        s2 = next;
        if done {
            break;
        }
    }
    s2
}

/// The stars in a fit and the model's shape: builds and solves the least-squares systems.
struct Design<'a> {
    stars: &'a [PlateInput],
    used: &'a [bool],
    order: u8,
    with_mag: bool,
    norm: &'a Normalisation,
    mag_ref: f64,
    /// The model's terms at each used star, in order (computed once per clipping pass).
    rows: Vec<[f64; 16]>,
    /// (A^T A)^-1 of the unweighted design, row-major, once asked for.
    unit_normal_inverse: std::cell::OnceCell<Vec<f64>>,
}

/// Rank test of the design matrix: a diagonal element of R below this fraction of the largest
/// means the stars do not determine every term (e.g. all on one line).
const RANK_TOL: f64 = 1e-10;

impl<'a> Design<'a> {
    fn new(
        stars: &'a [PlateInput],
        used: &'a [bool],
        order: u8,
        with_mag: bool,
        norm: &'a Normalisation,
        mag_ref: f64,
    ) -> Self {
        let rows = stars
            .iter()
            .zip(used)
            .filter(|(_, u)| **u)
            .map(|(s, _)| {
                let mut t = [0.0; 16];
                design_row(order, with_mag, norm, mag_ref, (s.x, s.y, s.mag), &mut t);
                t
            })
            .collect();
        Design {
            stars,
            used,
            order,
            with_mag,
            norm,
            mag_ref,
            rows,
            unit_normal_inverse: std::cell::OnceCell::new(),
        }
    }

    fn n_coeffs(&self) -> usize {
        n_terms(self.order) + usize::from(self.with_mag)
    }

    fn n_used(&self) -> usize {
        self.rows.len()
    }

    fn used_stars(&self) -> impl Iterator<Item = &PlateInput> + '_ {
        self.stars
            .iter()
            .zip(self.used)
            .filter(|(_, u)| **u)
            .map(|(s, _)| s)
    }

    /// Each used star's variance on `axis` (mas^2) for sigma_extra^2 = `extra2`.
    fn variances(&self, known: &[[f64; 2]], extra2: f64, axis: usize) -> Vec<f64> {
        known
            .iter()
            .zip(self.used)
            .filter(|(_, u)| **u)
            .map(|(k, _)| var_of(k[axis], extra2))
            .collect()
    }

    /// The design matrix of the used stars, row r scaled by `scale[r]`, and the (xi, eta)
    /// right-hand sides scaled the same way.
    fn system(&self, scale: Option<&[f64]>) -> (Matrix, Matrix) {
        let nt = self.n_coeffs();
        let mut a = Matrix::zeros(self.n_used(), nt);
        let mut b = Matrix::zeros(self.n_used(), 2);
        for (row, (s, t)) in self.used_stars().zip(&self.rows).enumerate() {
            let w = scale.map_or(1.0, |sc| sc[row]);
            for k in 0..nt {
                a[(row, k)] = w * t[k];
            }
            b[(row, 0)] = w * s.xi_rad;
            b[(row, 1)] = w * s.eta_rad;
        }
        (a, b)
    }

    /// Unit weights, both axes at once by Householder QR of the design matrix.
    fn solve_unit(&self) -> Result<(Vec<f64>, Vec<f64>), Error> {
        let (a, b) = self.system(None);
        let x = lstsq_qr(a, b, RANK_TOL).map_err(|_| Error::Singular)?;
        Ok((x.column(0).to_vec(), x.column(1).to_vec()))
    }

    /// (A^T A)^-1 of the unweighted design, row-major (computed once).
    fn unit_normal_inverse(&self) -> Result<&[f64], Error> {
        if let Some(n_inv) = self.unit_normal_inverse.get() {
            return Ok(n_inv);
        }
        let (a, b) = self.system(None);
        let (_, n_inv) = lstsq_qr_cov(a, column(&b, 0), RANK_TOL).map_err(|_| Error::Singular)?;
        Ok(self.unit_normal_inverse.get_or_init(|| row_major(&n_inv)))
    }

    /// One axis with weights 1/var (var per used star, mas^2): the coefficients (rad) and their
    /// covariance (A^T W A)^-1, mas^2, row-major.
    fn solve_axis(&self, axis: usize, var: &[f64]) -> Result<(Vec<f64>, Vec<f64>), Error> {
        // Rows scaled by 1/sigma (sigma in mas): the coefficients stay in rad, and
        // (A_w^T A_w)^-1 = (A^T W A)^-1 comes out in mas^2 (A is dimensionless).
        let scale: Vec<f64> = var.iter().map(|v| 1.0 / v.sqrt()).collect();
        let (a, b) = self.system(Some(&scale));
        let (x, cov) = lstsq_qr_cov(a, column(&b, axis), RANK_TOL).map_err(|_| Error::Singular)?;
        Ok((x.column(0).to_vec(), row_major(&cov)))
    }

    /// t^T C t for every used star, C row-major (the leverage once multiplied by the star's weight).
    fn quad_forms(&self, c: &[f64]) -> Vec<f64> {
        let n = self.n_coeffs();
        self.rows
            .iter()
            .map(|t| {
                // C is symmetric: the diagonal once, each off-diagonal pair twice.
                let mut q = 0.0;
                for i in 0..n {
                    let mut off = 0.0;
                    for j in 0..i {
                        off += c[i * n + j] * t[j];
                    }
                    q += t[i] * (c[i * n + i] * t[i] + 2.0 * off);
                }
                q
            })
            .collect()
    }

    /// The terms of the sigma_extra^2 estimate for a fit's residuals and leverages per axis.
    fn terms(&self, sol: &PlateSolution, known: &[[f64; 2]], leverage: [&[f64]; 2]) -> Vec<Term> {
        let used = sol
            .residuals
            .iter()
            .zip(known)
            .zip(self.used)
            .filter(|(_, u)| **u);
        used.enumerate()
            .flat_map(|(row, ((r, k), _))| {
                [(r.dxi_mas, 0), (r.deta_mas, 1)].map(|(d, axis)| Term {
                    r2: d * d,
                    known: k[axis],
                    leverage: leverage[axis][row],
                })
            })
            .collect()
    }

    /// sigma_extra^2 from a unit-weight fit's residuals. Unweighted, a star's residual also
    /// carries the other stars' noise through the fit: with H the hat matrix and h_i = H_ii,
    /// E r_i^2 = v_i (1 - 2 h_i) + sum_j H_ij^2 v_j = k_i (1 - 2 h_i) + q_i + s^2 (1 - h_i), with
    /// q_i = t_i^T Cov_unit(k) t_i; the known variance k is replaced by the k' for which
    /// [`extra_variance`]'s expectation (1 - h)(k' + s^2) is that (docs/method/plate.md#sigma-extra).
    /// Without it a bright star's residual, which the faint stars' noise dominates, passes for
    /// extra variance.
    fn unit_extra_variance(&self, sol: &PlateSolution, known: &[[f64; 2]]) -> Result<f64, Error> {
        let h = self.quad_forms(self.unit_normal_inverse()?);
        let mut effective = known.to_vec();
        for axis in 0..2 {
            let k = self.variances(known, 0.0, axis);
            let q = self.quad_forms(&self.covariance_unit(&k)?);
            let rows = effective
                .iter_mut()
                .zip(self.used)
                .filter(|(_, u)| **u)
                .map(|(e, _)| e);
            for (row, e) in rows.enumerate() {
                let h1 = (1.0 - h[row]).max(f64::EPSILON);
                e[axis] = ((k[row] * (1.0 - 2.0 * h[row]) + q[row]) / h1).max(0.0);
            }
        }
        Ok(extra_variance(&self.terms(sol, &effective, [&h, &h])))
    }

    /// Inverse-variance weights: solves, re-estimates sigma_extra^2 from the residuals and
    /// leverages and solves again until it settles. Returns the coefficients and the
    /// sigma_extra^2 their weights used.
    fn solve_weighted(
        &self,
        known: &[[f64; 2]],
        extra2_start: f64,
    ) -> Result<(Vec<f64>, Vec<f64>, f64), Error> {
        let mut s2 = extra2_start;
        let mut out = None;
        for _ in 0..MAX_EXTRA_ROUNDS {
            let (v_xi, v_eta) = (self.variances(known, s2, 0), self.variances(known, s2, 1));
            let (xi_c, c_xi) = self.solve_axis(0, &v_xi)?;
            let (eta_c, c_eta) = self.solve_axis(1, &v_eta)?;
            let sol = self.solution(xi_c, eta_c, None, 0);
            let lev = |c: &[f64], v: &[f64]| -> Vec<f64> {
                self.quad_forms(c)
                    .iter()
                    .zip(v)
                    .map(|(q, v)| q / v)
                    .collect()
            };
            let (h_xi, h_eta) = (lev(&c_xi, &v_xi), lev(&c_eta, &v_eta));
            let next = extra_variance(&self.terms(&sol, known, [&h_xi, &h_eta]));
            let settled = (next - s2).abs() <= EXTRA_TOL * next.max(s2) || next.max(s2) == 0.0;
            out = Some((sol.xi_coeffs_rad, sol.eta_coeffs_rad, s2));
            if settled {
                break;
            }
            s2 = next;
        }
        Ok(out.expect("at least one round"))
    }

    /// Covariance (mas^2, row-major) of the unit-weight estimator of one axis when the stars
    /// have variances `var` (mas^2): (A^T A)^-1 A^T V A (A^T A)^-1.
    fn covariance_unit(&self, var: &[f64]) -> Result<Vec<f64>, Error> {
        let n_inv = self.unit_normal_inverse()?;
        let nt = self.n_coeffs();
        // M = A^T V A, symmetric: the lower triangle, then mirrored.
        let mut m = vec![0.0; nt * nt];
        for (t, v) in self.rows.iter().zip(var) {
            for i in 0..nt {
                let vi = t[i] * v;
                for j in 0..=i {
                    m[i * nt + j] += vi * t[j];
                }
            }
        }
        for i in 0..nt {
            for j in 0..i {
                m[j * nt + i] = m[i * nt + j];
            }
        }
        let mut nm = vec![0.0; nt * nt];
        for i in 0..nt {
            for j in 0..nt {
                nm[i * nt + j] = (0..nt).map(|p| n_inv[i * nt + p] * m[p * nt + j]).sum();
            }
        }
        let mut out = vec![0.0; nt * nt];
        for i in 0..nt {
            for j in 0..nt {
                out[i * nt + j] = (0..nt).map(|q| nm[i * nt + q] * n_inv[q * nt + j]).sum();
            }
        }
        Ok(out)
    }

    /// The solution for these coefficients: O-C of every star (all marked as `used` says), rms
    /// of the used ones; the error model is filled in by [`finish`].
    fn solution(
        &self,
        xi_c: Vec<f64>,
        eta_c: Vec<f64>,
        fallback: Option<Fallback>,
        passes: u32,
    ) -> PlateSolution {
        let n_used = self.n_used();
        let mut sol = PlateSolution {
            order: self.order,
            fallback,
            magnitude_term: self.with_mag,
            norm: *self.norm,
            mag_ref: self.mag_ref,
            xi_coeffs_rad: xi_c,
            eta_coeffs_rad: eta_c,
            rms_xi_mas: 0.0,
            rms_eta_mas: 0.0,
            n_used,
            n_rejected: self.stars.len() - n_used,
            passes,
            residuals: Vec::with_capacity(self.stars.len()),
            errors: PlateErrors::default(),
        };
        let mut ss_xi = 0.0;
        let mut ss_eta = 0.0;
        for (s, &u) in self.stars.iter().zip(self.used) {
            let (xi, eta) = sol.apply(s.x, s.y, s.mag);
            let r = StarResidual {
                dxi_mas: (xi - s.xi_rad) * MAS_PER_RAD,
                deta_mas: (eta - s.eta_rad) * MAS_PER_RAD,
                used: u,
            };
            if u {
                ss_xi += r.dxi_mas * r.dxi_mas;
                ss_eta += r.deta_mas * r.deta_mas;
            }
            sol.residuals.push(r);
        }
        sol.rms_xi_mas = (ss_xi / n_used as f64).sqrt();
        sol.rms_eta_mas = (ss_eta / n_used as f64).sqrt();
        sol
    }
}

/// Column k of `m` as a one-column matrix.
fn column(m: &Matrix, k: usize) -> Matrix {
    let mut c = Matrix::zeros(m.nrows(), 1);
    for (i, v) in m.column(k).iter().enumerate() {
        c[(i, 0)] = *v;
    }
    c
}

/// A square column-major matrix as a row-major Vec (symmetric here, so the same numbers).
fn row_major(m: &Matrix) -> Vec<f64> {
    let n = m.ncols();
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = m[(i, j)];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::{Weights, exponents};
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

    /// A 2048^2 frame at 0.58"/px with random coefficients of the given order, xi, eta exact.
    fn synthetic(
        order: u8,
        with_mag: bool,
        n: usize,
        seed: u64,
    ) -> (Vec<PlateInput>, Vec<f64>, Vec<f64>) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let nt = n_terms(order);
        let norm = Normalisation::for_frame(2048.0, 2048.0);
        let mut a = vec![0.0; nt + usize::from(with_mag)];
        let mut b = a.clone();
        for (k, &(p, q)) in exponents(order).iter().enumerate() {
            let size = match p + q {
                0 => 30.0 * ARCSEC,
                1 => 1024.0 * 0.58 * ARCSEC,
                _ => 0.5 * ARCSEC,
            };
            a[k] = size * rng.random_range(-1.0..1.0);
            b[k] = size * rng.random_range(-1.0..1.0);
        }
        if with_mag {
            a[nt] = 0.01 * ARCSEC;
            b[nt] = -0.02 * ARCSEC;
        }
        let mut stars = Vec::new();
        for _ in 0..n {
            let x = rng.random_range(0.0..2047.0);
            let y = rng.random_range(0.0..2047.0);
            let mag = rng.random_range(10.0..18.0);
            let (xn, yn) = norm.apply(x, y);
            let mut t = [0.0; 15];
            eval_terms(order, xn, yn, &mut t);
            let mut xi = (0..nt).map(|k| a[k] * t[k]).sum::<f64>();
            let mut eta = (0..nt).map(|k| b[k] * t[k]).sum::<f64>();
            if with_mag {
                // The fit references magnitudes to their median; model with an absolute zero so
                // the constant term absorbs the difference.
                xi += a[nt] * mag;
                eta += b[nt] * mag;
            }
            stars.push(PlateInput {
                x,
                y,
                xi_rad: xi,
                eta_rad: eta,
                mag,
                center_err_px: None,
                catalog_var_mas2: None,
            });
        }
        (stars, a, b)
    }

    #[test]
    fn exact_polynomial_data_is_given_back_for_every_order() {
        for (order, with_mag, seed) in (1..=4u8)
            .flat_map(|o| [false, true].map(|m| (o, m)))
            .flat_map(|(o, m)| (0..4u64).map(move |s| (o, m, s)))
        {
            {
                let (stars, a, b) = synthetic(order, with_mag, 200, 7 + 10 * seed + order as u64);
                let p = Params {
                    order,
                    magnitude_term: with_mag,
                    ..Params::default()
                };
                let sol = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
                assert_eq!(sol.order, order);
                assert!(sol.fallback.is_none());
                assert_eq!(sol.n_used, 200);
                assert!(
                    sol.rms_xi_mas < 1e-6 && sol.rms_eta_mas < 1e-6,
                    "{order} {with_mag}"
                );
                let nt = n_terms(order);
                // Non-constant polynomial terms come back to 1e-9 of their size; the constant
                // differs by A_m * m_ref with the magnitude term.
                for k in 1..nt {
                    assert!(
                        (sol.xi_coeffs_rad[k] - a[k]).abs() < 1e-9 * ARCSEC,
                        "A[{k}]"
                    );
                    assert!(
                        (sol.eta_coeffs_rad[k] - b[k]).abs() < 1e-9 * ARCSEC,
                        "B[{k}]"
                    );
                }
                let c0 = if with_mag { a[nt] * sol.mag_ref } else { 0.0 };
                assert!((sol.xi_coeffs_rad[0] - a[0] - c0).abs() < 1e-9 * ARCSEC);
                if with_mag {
                    assert!((sol.xi_coeffs_rad[nt] - a[nt]).abs() < 1e-9 * ARCSEC);
                    assert!((sol.eta_coeffs_rad[nt] - b[nt]).abs() < 1e-9 * ARCSEC);
                }
                // apply() reproduces the inputs.
                for s in stars.iter().take(20) {
                    let (xi, eta) = sol.apply(s.x, s.y, s.mag);
                    assert!((xi - s.xi_rad).abs() * MAS_PER_RAD < 1e-6);
                    assert!((eta - s.eta_rad).abs() * MAS_PER_RAD < 1e-6);
                }
            }
        }
    }

    #[test]
    fn clipping_removes_injected_outliers() {
        let (mut stars, _, _) = synthetic(4, false, 300, 3);
        let mut rng = Pcg64::seed_from_u64(99);
        // 20 mas Gaussian noise on every star, then 15 outliers of 0.3-1" on one axis or both.
        let normal = rand_distr::Normal::new(0.0, 20.0e-3 * ARCSEC).expect("normal");
        for s in stars.iter_mut() {
            s.xi_rad += rng.sample(normal);
            s.eta_rad += rng.sample(normal);
        }
        let outliers: Vec<usize> = (0..15).map(|k| 7 + 19 * k).collect();
        for (j, &i) in outliers.iter().enumerate() {
            let d = rng.random_range(0.3..1.0) * ARCSEC * if j % 2 == 0 { 1.0 } else { -1.0 };
            match j % 3 {
                0 => stars[i].xi_rad += d,
                1 => stars[i].eta_rad += d,
                _ => {
                    stars[i].xi_rad += d;
                    stars[i].eta_rad -= d;
                }
            }
        }
        let sol = fit(&stars, 2048.0, 2048.0, &Params::default()).expect("fit");
        for &i in &outliers {
            assert!(!sol.residuals[i].used, "outlier {i} kept");
        }
        // Gaussian 3-sigma clipping on two axes drops ~0.5 % of good stars per pass.
        assert!(
            sol.n_rejected >= 15 && sol.n_rejected <= 15 + 10,
            "{}",
            sol.n_rejected
        );
        assert!((sol.rms_xi_mas - 20.0).abs() < 3.0, "{}", sol.rms_xi_mas);
        assert!((sol.rms_eta_mas - 20.0).abs() < 3.0, "{}", sol.rms_eta_mas);
    }

    #[test]
    fn too_few_stars_fall_back_and_are_recorded() {
        // 40 stars: order 4 needs 45, order 3 needs 30.
        let (stars, _, _) = synthetic(3, false, 40, 5);
        let sol = fit(&stars, 2048.0, 2048.0, &Params::default()).expect("fit");
        assert_eq!(sol.order, 3);
        let fb = sol.fallback.expect("fallback recorded");
        assert_eq!(
            (fb.requested_order, fb.used_order, fb.n_stars, fb.needed),
            (4, 3, 40, 45)
        );
        assert!(sol.rms_xi_mas < 1e-6);
        // 10 stars: only the 6-constant model (needs 9).
        let sol = fit(&stars[..10], 2048.0, 2048.0, &Params::default()).expect("fit");
        assert_eq!(sol.order, 1);
        // 8 stars: nothing fits.
        let err = fit(&stars[..8], 2048.0, 2048.0, &Params::default()).unwrap_err();
        assert!(
            matches!(
                err,
                Error::TooFewStars {
                    n_stars: 8,
                    needed: 9
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn clipping_below_the_star_limit_falls_back_to_a_lower_order() {
        // 48 stars at order 4 (needs 45). Outliers of 10", 3", 1" and 0.3" go one per pass
        // (each hides the next in the rms), and a contaminated fit may drop a good star too;
        // either way the stars left fall below 45 after clipping has started.
        let (mut stars, _, _) = synthetic(3, false, 48, 8);
        for (i, d) in [(3, 10.0), (17, 3.0), (29, 1.0), (41, 0.3)] {
            stars[i].xi_rad += d * ARCSEC;
        }
        let sol = fit(&stars, 2048.0, 2048.0, &Params::default()).expect("fit");
        assert_eq!(sol.order, 3);
        let fb = sol.fallback.expect("fallback");
        assert_eq!((fb.requested_order, fb.used_order), (4, 3));
        assert!((40..45).contains(&fb.n_stars), "{}", fb.n_stars);
        assert!(sol.passes >= 1 && sol.n_used <= fb.n_stars);
        for i in [3, 17, 29, 41] {
            assert!(!sol.residuals[i].used);
        }
        assert!(sol.rms_xi_mas < 1e-6);
    }

    #[test]
    fn weights_pull_the_fit_towards_precise_stars() {
        let (mut stars, _, _) = synthetic(1, false, 60, 2);
        // One star 0.1" off; the others exact, with errors of 1/580 px.
        stars[0].xi_rad += 0.1 * ARCSEC;
        let p = Params {
            order: 1,
            max_passes: 0,
            ..Params::default()
        };
        let px = |mas: f64| mas / 580.0;
        for s in stars.iter_mut() {
            s.center_err_px = Some([px(1.0); 2]);
        }
        // With a large error the star barely moves the fit.
        stars[0].center_err_px = Some([px(1e3); 2]);
        let light = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        assert!(
            (light.residuals[0].dxi_mas + 100.0).abs() < 0.01,
            "{}",
            light.residuals[0].dxi_mas
        );
        assert_eq!(light.errors.sigma_extra_mas, 0.0);
        // With unit weights it pulls the 60-star fit by a few percent of its offset.
        let unit = fit(
            &stars,
            2048.0,
            2048.0,
            &Params {
                weights: Weights::Unit,
                ..p
            },
        )
        .expect("fit");
        let d = unit.residuals[0].dxi_mas;
        assert!(d < -80.0 && d > -99.0, "{d}");
        // A tiny error that the others contradict is not believed: holding the star would
        // leave the rest far outside their errors, so sigma_extra grows until the weights are
        // nearly equal again, and the star keeps most of its offset (clipping would drop it).
        stars[0].center_err_px = Some([px(1e-3); 2]);
        let heavy = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        assert!(heavy.errors.sigma_extra_mas > 5.0, "{:?}", heavy.errors);
        assert!(
            heavy.residuals[0].dxi_mas < -80.0,
            "{}",
            heavy.residuals[0].dxi_mas
        );
    }

    /// Exact order-2 data with Gaussian centering noise: `n_bright` stars of `sigma_bright` px
    /// and the rest of `sigma_faint` px, each star's error given; plus `extra_mas` of noise on
    /// the catalogue side that no error accounts for. Also returns the exact model.
    fn noisy(
        n: usize,
        n_bright: usize,
        (sigma_bright, sigma_faint, extra_mas): (f64, f64, f64),
        seed: u64,
        rng: &mut Pcg64,
    ) -> (Vec<PlateInput>, Vec<f64>, Vec<f64>) {
        let (mut stars, a, b) = synthetic(2, false, n, seed);
        let normal = rand_distr::StandardNormal;
        for (i, s) in stars.iter_mut().enumerate() {
            let sigma = if i < n_bright {
                sigma_bright
            } else {
                sigma_faint
            };
            s.x += sigma * rng.sample::<f64, _>(normal);
            s.y += sigma * rng.sample::<f64, _>(normal);
            s.xi_rad += extra_mas * rng.sample::<f64, _>(normal) / MAS_PER_RAD;
            s.eta_rad += extra_mas * rng.sample::<f64, _>(normal) / MAS_PER_RAD;
            s.center_err_px = Some([sigma; 2]);
        }
        (stars, a, b)
    }

    /// The exact model of `synthetic` at a pixel (no magnitude term), mas.
    fn exact_mas(a: &[f64], b: &[f64], order: u8, x: f64, y: f64) -> (f64, f64) {
        let norm = Normalisation::for_frame(2048.0, 2048.0);
        let (xn, yn) = norm.apply(x, y);
        let mut t = [0.0; 15];
        eval_terms(order, xn, yn, &mut t);
        let nt = n_terms(order);
        (
            (0..nt).map(|k| a[k] * t[k]).sum::<f64>() * MAS_PER_RAD,
            (0..nt).map(|k| b[k] * t[k]).sum::<f64>() * MAS_PER_RAD,
        )
    }

    #[test]
    fn inverse_variance_weights_find_sigma_extra_and_unit_chi2() {
        let mut rng = Pcg64::seed_from_u64(41);
        let p = Params {
            order: 2,
            ..Params::default()
        };
        // Errors that explain the scatter (0.002 and 0.04 px, i.e. up to ~1 and ~20 mas): sigma_extra ~ 0, chi2 ~ 1.
        let (stars, _, _) = noisy(400, 40, (0.002, 0.04, 0.0), 5, &mut rng);
        let sol = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        assert!(sol.errors.sigma_extra_mas < 1.5, "{:?}", sol.errors);
        assert!(
            (sol.errors.chi2_reduced - 1.0).abs() < 0.15,
            "{}",
            sol.errors.chi2_reduced
        );
        assert_eq!(sol.errors.weights, Weights::InverseVariance);
        // 6 mas that no error accounts for: found as sigma_extra, 6 +- 0.8 (about 3 sigma of
        // the estimate with 100 precise stars), chi2 1.
        let (stars, _, _) = noisy(800, 100, (0.002, 0.04, 6.0), 6, &mut rng);
        let sol = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        eprintln!(
            "6 mas injected: sigma_extra {:.2} mas, chi2/dof {:.3}",
            sol.errors.sigma_extra_mas, sol.errors.chi2_reduced
        );
        assert!(
            (sol.errors.sigma_extra_mas - 6.0).abs() < 0.8,
            "{}",
            sol.errors.sigma_extra_mas
        );
        assert!(
            (sol.errors.chi2_reduced - 1.0).abs() < 0.15,
            "{}",
            sol.errors.chi2_reduced
        );
        // A 0.58"/px plate: the linear part is 0.58" per pixel.
        let j = sol.errors.jacobian_rad_per_px;
        let scale = (j[0][0] * j[1][1] - j[0][1] * j[1][0]).abs().sqrt() * MAS_PER_RAD;
        assert!(scale > 100.0 && scale < 1000.0, "{scale}");
    }

    #[test]
    fn predicted_position_errors_match_the_monte_carlo_scatter() {
        // 200 noisy realisations of one field: the scatter of the fitted model minus the exact
        // one at three pixels matches sqrt(t^T Cov t), for both weightings, and the weighted
        // plate is the more precise where bright stars are few and faint ones many.
        let mut rng = Pcg64::seed_from_u64(7);
        let pixels = [(1024.0, 1024.0), (100.0, 1900.0), (2000.0, 50.0)];
        let mut at_centre = Vec::new();
        for weights in [Weights::InverseVariance, Weights::Unit] {
            let p = Params {
                order: 2,
                max_passes: 0,
                weights,
                ..Params::default()
            };
            let mut dev = vec![Vec::new(); pixels.len()];
            let mut predicted = vec![Vec::new(); pixels.len()];
            for _ in 0..200 {
                let (stars, a, b) = noisy(300, 30, (0.002, 0.03, 0.0), 100, &mut rng);
                let sol = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
                for (k, &(x, y)) in pixels.iter().enumerate() {
                    let (xi, eta) = sol.apply(x, y, 0.0);
                    let (xt, et) = exact_mas(&a, &b, 2, x, y);
                    dev[k].push(xi * MAS_PER_RAD - xt);
                    dev[k].push(eta * MAS_PER_RAD - et);
                    let (ex, ee) = sol.plate_error_mas(x, y, 0.0);
                    predicted[k].push(ex * ex);
                    predicted[k].push(ee * ee);
                }
            }
            for k in 0..pixels.len() {
                let n = dev[k].len() as f64;
                let measured = (dev[k].iter().map(|d| d * d).sum::<f64>() / n).sqrt();
                let expected = (predicted[k].iter().sum::<f64>() / n).sqrt();
                // 400 values: the rms is known to ~3.5 % (1 sigma).
                eprintln!(
                    "{weights:?} pixel {:?}: measured {measured:.3} mas, predicted {expected:.3} mas",
                    pixels[k]
                );
                assert!(
                    (measured / expected - 1.0).abs() < 0.12,
                    "{weights:?} pixel {:?}: measured {measured:.3} mas, predicted {expected:.3} mas",
                    pixels[k]
                );
                if k == 0 {
                    at_centre.push(expected);
                }
            }
        }
        // 30 stars of 0.002 px against 270 of 0.03 px: the unit-weight plate is several times worse.
        assert!(
            at_centre[1] > 3.0 * at_centre[0],
            "plate error at the centre: weighted {:.3} mas, unit {:.3} mas",
            at_centre[0],
            at_centre[1]
        );
    }

    #[test]
    fn the_model_alone_is_the_fit_without_its_error_model() {
        let mut rng = Pcg64::seed_from_u64(3);
        let (stars, _, _) = noisy(300, 30, (0.002, 0.03, 2.0), 9, &mut rng);
        for weights in [Weights::InverseVariance, Weights::Unit] {
            let p = Params {
                order: 3,
                weights,
                ..Params::default()
            };
            let full = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
            let model = fit_model(&stars, 2048.0, 2048.0, &p).expect("fit");
            assert_eq!(full.xi_coeffs_rad, model.xi_coeffs_rad, "{weights:?}");
            assert_eq!(full.eta_coeffs_rad, model.eta_coeffs_rad, "{weights:?}");
            assert_eq!(full.residuals, model.residuals, "{weights:?}");
            assert!(model.errors.xi_cov_rad2.is_empty());
            assert!(model.plate_error_mas(1000.0, 1000.0, 0.0).0.is_nan());
            assert!(full.plate_error_mas(1000.0, 1000.0, 0.0).0 > 0.0);
        }
    }

    #[test]
    fn bad_inputs_give_errors_not_panics() {
        let (mut stars, _, _) = synthetic(1, false, 20, 1);
        stars[4].x = f64::NAN;
        let err = fit(&stars, 2048.0, 2048.0, &Params::default()).unwrap_err();
        assert!(err.to_string().contains("star 4"), "{err}");
        let p = Params {
            order: 5,
            ..Params::default()
        };
        assert!(
            fit(&stars, 2048.0, 2048.0, &p)
                .unwrap_err()
                .to_string()
                .contains("order")
        );
        // Collinear stars: singular.
        let line: Vec<PlateInput> = (0..30)
            .map(|k| PlateInput {
                x: k as f64 * 10.0,
                y: k as f64 * 10.0,
                xi_rad: k as f64 * 1e-5,
                eta_rad: 0.0,
                mag: 12.0,
                center_err_px: None,
                catalog_var_mas2: None,
            })
            .collect();
        let p = Params {
            order: 1,
            ..Params::default()
        };
        assert!(matches!(
            fit(&line, 2048.0, 2048.0, &p),
            Err(Error::Singular)
        ));
    }

    #[test]
    fn params_reject_unknown_keys() {
        let p: Params = toml::from_str("order = 2\nmagnitude_term = true").expect("parse");
        assert_eq!(p.order, 2);
        assert!(p.magnitude_term);
        assert_eq!(p.clip_sigma, 3.0);
        assert!(toml::from_str::<Params>("ordr = 2").is_err());
        let p: Params = toml::from_str("magnitude_source = \"gaia_g\"").expect("parse");
        assert_eq!(p.magnitude_source, super::super::MagnitudeSource::GaiaG);
    }
}
