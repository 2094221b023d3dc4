//! Least-squares fit of the plate model with sigma clipping and order fall-back.

use serde::{Deserialize, Serialize};

use super::terms::{MAX_ORDER, Normalisation, eval_terms, n_terms};
use super::{Error, MAS_PER_RAD, Params};
use crate::lsq::linalg::{Matrix, lstsq_qr};

/// Residuals below this (mas) are never clipped: exact synthetic data leaves rounding noise
/// of ~1e-9 mas whose own "3 sigma" tail would otherwise be rejected.
const CLIP_FLOOR_MAS: f64 = 1e-6;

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
    /// Relative weight (inverse variance); `None` means 1.
    pub weight: Option<f64>,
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
    /// rms of the O-C of the used stars per axis, mas (divided by N, not N - terms).
    pub rms_xi_mas: f64,
    pub rms_eta_mas: f64,
    pub n_used: usize,
    pub n_rejected: usize,
    /// Clipping passes that rejected something.
    pub passes: u32,
    /// One per input star, in input order.
    pub residuals: Vec<StarResidual>,
}

impl PlateSolution {
    /// Standard coordinates (radians) of a pixel position; `mag` matters only with the magnitude term.
    pub fn apply(&self, x: f64, y: f64, mag: f64) -> (f64, f64) {
        let nt = n_terms(self.order);
        let mut t = [0.0; 15];
        let (xn, yn) = self.norm.apply(x, y);
        eval_terms(self.order, xn, yn, &mut t);
        let mut xi = 0.0;
        let mut eta = 0.0;
        for k in 0..nt {
            xi += self.xi_coeffs_rad[k] * t[k];
            eta += self.eta_coeffs_rad[k] * t[k];
        }
        if self.magnitude_term {
            xi += self.xi_coeffs_rad[nt] * (mag - self.mag_ref);
            eta += self.eta_coeffs_rad[nt] * (mag - self.mag_ref);
        }
        (xi, eta)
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
}

/// Fits the plate model of `params` to `stars` measured on a `width_px` x `height_px` frame.
///
/// Clipping is cumulative: a star rejected in one pass stays out. A fall-back to a lower order
/// happens whenever the stars still in the fit number fewer than 3 per term and axis, before
/// the first fit or after a clipping pass.
pub fn fit(
    stars: &[PlateInput],
    width_px: f64,
    height_px: f64,
    params: &Params,
) -> Result<PlateSolution, Error> {
    params.validate()?;
    if !(width_px.is_finite() && height_px.is_finite() && width_px >= 2.0 && height_px >= 2.0) {
        return Err(Error::BadFrame {
            width_px,
            height_px,
        });
    }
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
        if let Some(w) = s.weight
            && !(w.is_finite() && w > 0.0)
        {
            return Err(Error::NonFinite {
                index,
                what: "weight (must be finite and > 0)",
            });
        }
    }

    let norm = Normalisation::for_frame(width_px, height_px);
    let mag_ref = if params.magnitude_term {
        // Magnitudes were checked finite above, so the median exists; 0 keeps an empty fit defined.
        let m = crate::stats::median(&stars.iter().map(|s| s.mag).collect::<Vec<_>>());
        if m.is_nan() { 0.0 } else { m }
    } else {
        0.0
    };
    let with_mag = params.magnitude_term;
    let n = stars.len();
    let mut used = vec![true; n];
    let mut order = params.order;
    let mut fallback = None;
    let mut passes = 0u32;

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
        let (xi_c, eta_c) = solve(stars, &used, order, with_mag, &norm, mag_ref)?;
        let mut sol = PlateSolution {
            order,
            fallback,
            magnitude_term: with_mag,
            norm,
            mag_ref,
            xi_coeffs_rad: xi_c,
            eta_coeffs_rad: eta_c,
            rms_xi_mas: 0.0,
            rms_eta_mas: 0.0,
            n_used,
            n_rejected: n - n_used,
            passes,
            residuals: Vec::with_capacity(n),
        };
        let mut ss_xi = 0.0;
        let mut ss_eta = 0.0;
        for (s, &u) in stars.iter().zip(&used) {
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
        if passes >= params.max_passes {
            return Ok(sol);
        }
        let lim_xi = (params.clip_sigma * sol.rms_xi_mas).max(CLIP_FLOOR_MAS);
        let lim_eta = (params.clip_sigma * sol.rms_eta_mas).max(CLIP_FLOOR_MAS);
        let mut rejected_any = false;
        for (u, r) in used.iter_mut().zip(&sol.residuals) {
            if *u && (r.dxi_mas.abs() > lim_xi || r.deta_mas.abs() > lim_eta) {
                *u = false;
                rejected_any = true;
            }
        }
        if !rejected_any {
            return Ok(sol);
        }
        passes += 1;
    }
}

/// Rank test of the design matrix: a diagonal element of R below this fraction of the largest
/// means the stars do not determine every term (e.g. all on one line).
const RANK_TOL: f64 = 1e-10;

/// Weighted least squares for both axes at once by Householder QR of the design matrix.
fn solve(
    stars: &[PlateInput],
    used: &[bool],
    order: u8,
    with_mag: bool,
    norm: &Normalisation,
    mag_ref: f64,
) -> Result<(Vec<f64>, Vec<f64>), Error> {
    debug_assert!(order <= MAX_ORDER);
    let nt_poly = n_terms(order);
    let nt = nt_poly + usize::from(with_mag);
    let n_used = used.iter().filter(|&&u| u).count();
    let mut a = Matrix::zeros(n_used, nt);
    let mut b = Matrix::zeros(n_used, 2);
    let mut t = [0.0; 16];
    for (row, (s, _)) in stars.iter().zip(used).filter(|(_, u)| **u).enumerate() {
        let w = s.weight.unwrap_or(1.0).sqrt();
        let (xn, yn) = norm.apply(s.x, s.y);
        eval_terms(order, xn, yn, &mut t[..nt_poly]);
        if with_mag {
            t[nt_poly] = s.mag - mag_ref;
        }
        for k in 0..nt {
            a[(row, k)] = w * t[k];
        }
        b[(row, 0)] = w * s.xi_rad;
        b[(row, 1)] = w * s.eta_rad;
    }
    let x = lstsq_qr(a, b, RANK_TOL).map_err(|_| Error::Singular)?;
    Ok((x.column(0).to_vec(), x.column(1).to_vec()))
}

#[cfg(test)]
mod tests {
    use super::super::exponents;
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
                weight: None,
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
    fn weights_pull_the_fit_towards_heavy_stars() {
        let (mut stars, _, _) = synthetic(1, false, 60, 2);
        // One star 0.1" off: with weight 1e-6 it barely moves the fit, with weight 1e6 it holds it.
        stars[0].xi_rad += 0.1 * ARCSEC;
        let p = Params {
            order: 1,
            max_passes: 0,
            ..Params::default()
        };
        stars[0].weight = Some(1e-6);
        let light = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        assert!(
            (light.residuals[0].dxi_mas + 100.0).abs() < 0.01,
            "{}",
            light.residuals[0].dxi_mas
        );
        stars[0].weight = Some(1e6);
        let heavy = fit(&stars, 2048.0, 2048.0, &p).expect("fit");
        assert!(
            heavy.residuals[0].dxi_mas.abs() < 0.01,
            "{}",
            heavy.residuals[0].dxi_mas
        );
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
                weight: None,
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
