//! docs/method/bounds.md#set-1-reference-figures: set 1 (pixel-integrated Gaussian, sigma = 3)
//! against the reference table there, G and wG fitted to the same detected stars of seeded frames.

use super::*;
use crate::detect;
use crate::simulate::profile::PixelGaussian;
use crate::testkit::{grid_frame, nearest, std_mean};

const SIGMA_P: f64 = 3.0;

/// Residuals x_meas - x_true of gauss and wgauss over `frames` frames of 15 x 15 stars, and the
/// mean per-star Cramer-Rao bound of the wgauss fits.
pub(super) struct Level {
    pub g: Vec<f64>,
    pub wg: Vec<f64>,
    pub crlb_mean: f64,
}

pub(super) fn run_level(flux: f64, sigma_b: f64, rf_sigma: f64, frames: usize, seed: u64) -> Level {
    let psf = PixelGaussian::new(SIGMA_P);
    let dparams = detect::Params {
        fwhm_px: FWHM_PER_SIGMA * SIGMA_P,
        ..Default::default()
    };
    let cparams = Params {
        methods: vec![Method::Gauss, Method::Wgauss],
        fit_radius_sigma: rf_sigma,
        isolated_radius_sigma: 0.0,
        ..Default::default()
    };
    let noise = NoiseModel::synthetic(sigma_b);
    let (mut g, mut wg, mut crlb) = (Vec::new(), Vec::new(), Vec::new());
    for f in 0..frames {
        // Spacing 44 px: R_f <= 10.5 px and the Gaussian's light beyond 22 px is < 1e-11.
        let (img, truth) = grid_frame(&psf, flux, sigma_b, 15, 44.0, seed + f as u64, true);
        let det = detect::run(&img, None, &dparams).expect("detection runs");
        let found: Vec<usize> = det
            .detections
            .iter()
            .filter_map(|d| nearest(&truth, d.x, d.y, 2.0))
            .collect();
        assert_eq!(
            found.len(),
            truth.len(),
            "F {flux} sigma_B {sigma_b}: every star detected once"
        );
        let centers =
            run_analytic(&img, &det.detections, SIGMA_P, &noise, &cparams).expect("center runs");
        let n = det.detections.len();
        for (k, d) in det.detections.iter().enumerate() {
            let (cg, cw) = (&centers[k], &centers[n + k]);
            assert_eq!((cg.star, cw.star), (d.id, d.id));
            // The same stars for both methods: a star counts only if both fits succeeded.
            if (cg.flags | cw.flags) & flags::FIT_FAILED != 0 {
                continue;
            }
            let t = truth[found[k]];
            g.push(cg.x - t.0);
            wg.push(cw.x - t.0);
            crlb.push(cw.crlb_px * cw.crlb_px);
        }
    }
    let crlb_mean = (crlb.iter().sum::<f64>() / crlb.len() as f64).sqrt();
    Level { g, wg, crlb_mean }
}

/// 3 x the Monte-Carlo error of a std from n residuals (docs/method/bounds.md#set-1-reference-figures).
pub(super) fn tolerance(n: usize) -> f64 {
    3.0 / (2.0 * (n as f64 - 1.0)).sqrt()
}

pub(super) fn top_flux() -> f64 {
    // F_top = 60000 / psi_max (docs/method/simulation.md#stopping-rule).
    60000.0 / PixelGaussian::new(SIGMA_P).value(0.0, 0.0)
}

/// The brightest level, sigma_B = 1: (R_f / sigma, std(G)/std(wG) = std(G)/std(E), its tolerance,
/// full bound of docs/method/bounds.md#cramer-rao-bound).
pub(super) const BRIGHTEST: [(f64, f64, f64, f64); 2] =
    [(2.5, 1.22, 0.04, 0.00180), (3.5, 1.30, 0.05, 0.00164)];

/// docs/method/bounds.md#set-1-reference-figures, one row a level: (sigma_B, F, R_f / sigma,
/// G, wG = E (w = 1/M), E (w = 1/V)).
pub(super) fn reference_table() -> [(f64, f64, f64, f64, f64, f64); 9] {
    let f_top = top_flux();
    [
        (1.0, 1e4, 2.5, 0.0410, 0.0403, 0.0339),
        (1.0, 1e5, 2.5, 0.01289, 0.01170, 0.01057),
        (1.0, 1e6, 2.5, 0.00407, 0.00338, 0.00334),
        (1.0, f_top, 2.5, 0.00220, 0.00181, 0.00180),
        (1.0, 1e6, 3.5, 0.00402, 0.00321, 0.00304),
        (1.0, f_top, 3.5, 0.00217, 0.00168, 0.00164),
        (10.0, 1e6, 2.5, 0.00410, 0.00343, 0.00339),
        (100.0, 1e5, 2.5, 0.04764, 0.04847, 0.04761),
        (100.0, 1e6, 2.5, 0.00613, 0.00637, 0.00598),
    ]
}

#[test]
fn set1_reference_table_g_and_wg() {
    let mut report = String::new();
    let mut bad = Vec::new();
    for (row, (sb, f, rf, want_g, want_wg, _)) in reference_table().into_iter().enumerate() {
        let lv = run_level(f, sb, rf, 4, 1000 + 100 * row as u64);
        assert!(
            lv.g.len() >= 4 * 220,
            "row {row}: only {} stars fitted",
            lv.g.len()
        );
        let (sg, mg) = std_mean(&lv.g);
        let (sw, mw) = std_mean(&lv.wg);
        let tol = tolerance(lv.g.len());
        report += &format!(
            "sigma_B {sb} F {f:.3e} R_f {rf}: G {sg:.5} ({:+.1} %) wG {sw:.5} ({:+.1} %) mean G {mg:+.5} wG {mw:+.5} n {} tol {:.1} %\n",
            100.0 * (sg / want_g - 1.0),
            100.0 * (sw / want_wg - 1.0),
            lv.g.len(),
            100.0 * tol
        );
        if (sg / want_g - 1.0).abs() > tol || (sw / want_wg - 1.0).abs() > tol {
            bad.push(row);
        }
        // No systematic offset for a symmetric profile: the mean is within 4 standard errors.
        let se = 4.0 / (lv.g.len() as f64).sqrt();
        if mg.abs() > se * sg || mw.abs() > se * sw {
            bad.push(row);
        }
    }
    eprintln!("{report}");
    assert!(bad.is_empty(), "rows {bad:?} outside tolerance:\n{report}");
}

#[test]
fn set1_brightest_level_ratio_and_bound() {
    for (rf, want, tol, bound) in BRIGHTEST {
        let lv = run_level(top_flux(), 1.0, rf, 8, 5000 + (rf * 10.0) as u64);
        let ratio = std_mean(&lv.g).0 / std_mean(&lv.wg).0;
        eprintln!(
            "R_f {rf}: std(G)/std(wG) = {ratio:.4}, mean CR bound {:.5}",
            lv.crlb_mean
        );
        assert!((ratio - want).abs() <= tol, "R_f {rf}: ratio {ratio}");
        // The per-star bound for the fitted (sampled) profile reproduces the full bound of
        // the generating profile within 3 %.
        assert!(
            (lv.crlb_mean / bound - 1.0).abs() < 0.03,
            "R_f {rf}: bound {}",
            lv.crlb_mean
        );
        // wG (= E for a Gaussian profile) lies within 10 % of the bound at the top level.
        let sw = std_mean(&lv.wg).0;
        assert!(
            sw / bound < 1.10 && sw / bound > 0.9,
            "R_f {rf}: wG {sw} vs bound {bound}"
        );
    }
}

#[test]
fn set1_model_weights_reach_the_variance_weighted_column() {
    // docs/method/bounds.md#set-1-reference-figures, column "E (w = 1/V)": for a Gaussian profile the sampled-Gaussian fit with
    // model-variance weights is the same estimator as E with 1/V weights and a free baseline.
    for (row, (f, want)) in [(1e4, 0.0339), (1e6, 0.00334)].into_iter().enumerate() {
        let psf = PixelGaussian::new(SIGMA_P);
        let dparams = detect::Params {
            fwhm_px: FWHM_PER_SIGMA * SIGMA_P,
            ..Default::default()
        };
        let cparams = Params {
            methods: vec![Method::Wgauss],
            weights: Some(Weighting::Model),
            isolated_radius_sigma: 0.0,
            ..Default::default()
        };
        let noise = NoiseModel::synthetic(1.0);
        let mut dx = Vec::new();
        for fr in 0..4 {
            let (img, truth) =
                grid_frame(&psf, f, 1.0, 15, 44.0, 7000 + 10 * row as u64 + fr, true);
            let det = detect::run(&img, None, &dparams).expect("detect");
            for c in run_analytic(&img, &det.detections, SIGMA_P, &noise, &cparams).expect("center")
            {
                if c.flags & flags::FIT_FAILED == 0 {
                    let t = truth[nearest(&truth, c.x, c.y, 2.0).expect("matched")];
                    dx.push(c.x - t.0);
                }
            }
        }
        let s = std_mean(&dx).0;
        eprintln!("F {f:e}: model weights std {s:.5} vs E(1/V) {want}");
        assert!((s / want - 1.0).abs() < tolerance(dx.len()), "F {f}: {s}");
    }
}
