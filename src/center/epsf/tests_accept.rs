//! Acceptance on seeded frames: docs/method/bounds.md#set-1-reference-figures (set 1 E and T against the table there,
//! G/T ratio and the bound), 6 (set 2 at sigma_P = 3: G, wG and T), 7 (no T drift for the asymmetric set-4 stand-in) and 8 (set 5,
//! spatially variable PSF, before and after a 30-constant mapping).

use super::build::{BuildParams, BuiltEpsf, build};
use super::fit::{FitParams, FitStar, fit_all};
use super::tests_build::sampling_frame;
use super::{Candidate, FiducialGrid, Params, run_frame};
use crate::center::tests_set1::{BRIGHTEST, reference_table, tolerance, top_flux};
use crate::center::{self, Method, NoiseModel};
use crate::detect;
use crate::experiment::mapped_residuals;
use crate::flags;
use crate::lsq::Weighting;
use crate::psf::{Constant, Epsf};
use crate::simulate::profile::{Mixture, Moffat, PixelGaussian, paper_set4};
use crate::testkit::{Scene, Truth, grid_frame, grid_positions, nearest, rng, std_mean};
use rand::RngExt;
use std::sync::Arc;

const FWHM_PER_SIGMA: f64 = 2.354_820_045_030_949;

struct Set1Level {
    g: Vec<f64>,
    t_m: Vec<f64>,
    t_v: Vec<f64>,
    e_m: Vec<f64>,
    e_v: Vec<f64>,
}

/// G (center::gauss), T and E (1/M and model weights) on the same detected stars of `frames`
/// frames; E and T start from the G centre.
fn set1_level(
    flux: f64,
    sigma_b: f64,
    rf_sigma: f64,
    frames: usize,
    seed: u64,
    built: &BuiltEpsf,
) -> Set1Level {
    let sigma = 3.0;
    let psf = PixelGaussian::new(sigma);
    let dparams = detect::Params {
        fwhm_px: FWHM_PER_SIGMA * sigma,
        ..Default::default()
    };
    let cparams = center::Params {
        methods: vec![Method::Gauss],
        fit_radius_sigma: rf_sigma,
        isolated_radius_sigma: 0.0,
        ..Default::default()
    };
    let noise = NoiseModel::synthetic(sigma_b);
    let mut fm = FitParams::new(rf_sigma * sigma);
    fm.noise = noise;
    let mut fv = fm;
    fv.weighting = Weighting::Model;
    let truth_field = Constant(Arc::new(psf));
    let built_field = Constant(built.grid.clone());
    let mut out = Set1Level {
        g: vec![],
        t_m: vec![],
        t_v: vec![],
        e_m: vec![],
        e_v: vec![],
    };
    for f in 0..frames {
        let (img, truth) = grid_frame(&psf, flux, sigma_b, 15, 44.0, seed + f as u64, true);
        let det = detect::run(&img, None, &dparams).expect("detection");
        let g =
            center::run_analytic(&img, &det.detections, sigma, &noise, &cparams).expect("gauss");
        let starts: Vec<FitStar> = g
            .iter()
            .zip(&det.detections)
            .map(|(c, d)| FitStar {
                x: if c.x.is_finite() { c.x } else { d.x },
                y: if c.y.is_finite() { c.y } else { d.y },
                background: None,
                flags: 0,
            })
            .collect();
        let tm = fit_all(&img, &starts, &truth_field, &fm);
        let tv = fit_all(&img, &starts, &truth_field, &fv);
        let em = fit_all(&img, &starts, &built_field, &fm);
        let ev = fit_all(&img, &starts, &built_field, &fv);
        for k in 0..det.detections.len() {
            let Some(t) = nearest(&truth, det.detections[k].x, det.detections[k].y, 2.0) else {
                continue;
            };
            let all_ok = g[k].flags & flags::FIT_FAILED == 0
                && tm[k].ok()
                && tv[k].ok()
                && em[k].ok()
                && ev[k].ok();
            if !all_ok {
                continue;
            }
            let tx = truth[t].0;
            out.g.push(g[k].x - tx);
            out.t_m.push(tm[k].x - tx);
            out.t_v.push(tv[k].x - tx);
            out.e_m.push(em[k].x - tx);
            out.e_v.push(ev[k].x - tx);
        }
    }
    out
}

fn set1_epsf(sigma_b: f64, rf_sigma: f64, seed: u64) -> BuiltEpsf {
    let sigma = 3.0;
    let fwhm = FWHM_PER_SIGMA * sigma;
    let mut bp = BuildParams::new(fwhm, rf_sigma * sigma);
    bp.fit.noise = NoiseModel::synthetic(sigma_b);
    let (img, stars) = sampling_frame(
        Arc::new(PixelGaussian::new(sigma)),
        15 * bp.ovs,
        40.0,
        24.0,
        rf_sigma * sigma,
        fwhm,
        sigma_b,
        seed,
    );
    build(&img, &stars, &bp).expect("set-1 ePSF builds")
}

/// Item 3: T (1/M), T (1/V) and the built E against the "wG = E" and "E (w = 1/V)" columns.
#[test]
fn item3_set1_table_e_and_t() {
    let mut cache: Vec<((u64, u64), BuiltEpsf)> = Vec::new();
    let mut report = String::new();
    let mut bad = Vec::new();
    for (row, (sb, f, rf, _, want_m, want_v)) in reference_table().into_iter().enumerate() {
        let key = (sb as u64, (rf * 10.0) as u64);
        if !cache.iter().any(|(k, _)| *k == key) {
            cache.push((key, set1_epsf(sb, rf, 70 + key.0 + key.1)));
        }
        let built = &cache.iter().find(|(k, _)| *k == key).unwrap().1;
        let lv = set1_level(f, sb, rf, 4, 3000 + 100 * row as u64, built);
        let n = lv.t_m.len();
        assert!(n >= 4 * 220, "row {row}: {n} stars");
        let tol = tolerance(n);
        let s = |v: &[f64]| std_mean(v).0;
        let (tm, tv, em, ev, g) = (s(&lv.t_m), s(&lv.t_v), s(&lv.e_m), s(&lv.e_v), s(&lv.g));
        report += &format!(
            "sigma_B {sb} F {f:.3e} R_f {rf}: G {g:.5} T(1/M) {tm:.5} ({:+.1}%) E(1/M) {em:.5} ({:+.1}%) T(1/V) {tv:.5} ({:+.1}%) E(1/V) {ev:.5} ({:+.1}%) tol {:.1}%\n",
            100.0 * (tm / want_m - 1.0),
            100.0 * (em / want_m - 1.0),
            100.0 * (tv / want_v - 1.0),
            100.0 * (ev / want_v - 1.0),
            100.0 * tol
        );
        for (name, got, want) in [
            ("T 1/M", tm, want_m),
            ("T 1/V", tv, want_v),
            ("E 1/M", em, want_m),
            ("E 1/V", ev, want_v),
        ] {
            if (got / want - 1.0).abs() > tol {
                bad.push(format!("row {row} {name}"));
            }
        }
    }
    eprintln!("{report}");
    assert!(bad.is_empty(), "{bad:?} outside tolerance:\n{report}");
}

/// Item 3, brightest level: std(G)/std(T) and E, T against the full bound
/// (docs/method/bounds.md#cramer-rao-bound).
#[test]
fn item3_set1_brightest_ratio_and_bound() {
    for (rf, want, tol, bound) in BRIGHTEST {
        let built = set1_epsf(1.0, rf, 90 + (rf * 10.0) as u64);
        let lv = set1_level(top_flux(), 1.0, rf, 8, 7000 + (rf * 10.0) as u64, &built);
        let s = |v: &[f64]| std_mean(v).0;
        let ratio = s(&lv.g) / s(&lv.t_m);
        let (t, e) = (s(&lv.t_m), s(&lv.e_m));
        eprintln!(
            "R_f {rf}: std(G)/std(T) {ratio:.4}, T {t:.5} E {e:.5} E/T {:.4} bound {bound}",
            e / t
        );
        assert!(
            (ratio - want).abs() <= tol,
            "R_f {rf}: std(G)/std(T) = {ratio}"
        );
        assert!(
            (t / bound - 1.0).abs() < 0.10,
            "R_f {rf}: T {t} vs bound {bound}"
        );
        assert!(
            (e / bound - 1.0).abs() < 0.10,
            "R_f {rf}: E {e} vs bound {bound}"
        );
    }
}

/// Item 7: on the noise-free set-4 stand-in, T has no flux drift (its mean offset is zero at
/// every flux), and E's offset is constant (the recentring convention shifts all stars alike)
/// while wG drifts by ~0.024 px between peaks 30 and 60000.
#[test]
fn item7_set4_t_and_e_do_not_drift() {
    let parts: Vec<(f64, f64, f64, Arc<dyn Epsf>)> = paper_set4()
        .into_iter()
        .map(|(w, ox, oy, s)| (w, ox, oy, Arc::new(Moffat::new(s)) as Arc<dyn Epsf>))
        .collect();
    let psf: Arc<dyn Epsf> = Arc::new(Mixture::new(parts));
    let sigma_p = 1.944;
    let fwhm = FWHM_PER_SIGMA * sigma_p;
    let rf = 2.5 * sigma_p;
    let mut bp = BuildParams::new(fwhm, rf);
    bp.fit.noise = NoiseModel::synthetic(1.0);
    let (simg, stars) = sampling_frame(psf.clone(), 15 * bp.ovs, 48.0, 24.0, rf, fwhm, 1.0, 404);
    let built = build(&simg, &stars, &bp).expect("set-4 ePSF");
    let peak0 = crate::simulate::profile::psi_max(psf.as_ref());
    let mut fp = FitParams::new(rf);
    fp.noise = NoiseModel::synthetic(1.0);
    let (mut t_means, mut e_means) = (Vec::new(), Vec::new());
    let field = Constant(psf.clone());
    for peak in [30.0, 300.0, 3000.0, 60000.0] {
        let mut r = rng(405);
        let truth: Vec<Truth> = grid_positions(6, 6, 48.0, &mut r)
            .into_iter()
            .map(|(x, y)| Truth {
                x,
                y,
                flux: peak / peak0,
            })
            .collect();
        let img = Scene::new(288, 288, &truth, &field, 24.0).exact();
        let starts: Vec<FitStar> = truth
            .iter()
            .map(|t| FitStar {
                x: t.x + 0.2,
                y: t.y - 0.2,
                background: Some(1000.0),
                flags: 0,
            })
            .collect();
        let t = fit_all(&img, &starts, &field, &fp);
        let e = fit_all(&img, &starts, &Constant(built.grid.clone()), &fp);
        let mean = |v: &[super::fit::EpsfFit]| {
            v.iter().zip(&truth).map(|(f, t)| f.x - t.x).sum::<f64>() / truth.len() as f64
        };
        assert!(t.iter().chain(&e).all(|f| f.ok()));
        t_means.push(mean(&t));
        e_means.push(mean(&e));
    }
    eprintln!("set 4 mean x offsets, peaks 30/300/3000/60000: T {t_means:?} E {e_means:?}");
    for m in &t_means {
        assert!(m.abs() < 1e-4, "T offset {m}");
    }
    let drift = e_means.iter().copied().fold(f64::MIN, f64::max)
        - e_means.iter().copied().fold(f64::MAX, f64::min);
    assert!(drift < 0.005, "E drift {drift} px (wG drifts ~0.024)");
}

/// Item 6 of docs/method/centering.md: set 2 at sigma_P = 3 (Moffat beta 1.2 truncated at
/// R_s = 25 px, F = 2e6, default window, no clipping), T fitted with the true profile and the
/// true background as in docs/method/bounds.md, weights 1/M as wG's. At sigma_B = 1: std(x) G
/// 0.0041, wG 0.0038, T 0.0036 px (two-digit values: +-0.00005 beside 3 Monte-Carlo errors);
/// measured 0.00408, 0.00384, 0.00371. At sigma_B = 100 the three agree with T within 2 % (plus
/// 2 bootstrap errors of the paired ratio); measured G/T 0.981 +- 0.013, wG/T 1.022 +- 0.008.
#[test]
fn item6_set2_sigma_p3_g_wg_and_t() {
    let psf = Moffat::new(crate::simulate::profile::paper_set2(5.0));
    let sp = crate::simulate::profile::sigma_p(&psf, 5.0);
    let field = Constant(Arc::new(psf.clone()) as Arc<dyn Epsf>);
    let dparams = detect::Params {
        fwhm_px: 5.0,
        ..Default::default()
    };
    // The paper's window for every star.
    let cparams = center::Params {
        isolated_radius_sigma: 0.0,
        ..Default::default()
    };
    let mut runs = Vec::new();
    for (sigma_b, seed) in [(1.0, 600), (100.0, 700)] {
        let noise = NoiseModel::synthetic(sigma_b);
        let mut fp = FitParams::new(cparams.fit_radius_sigma * sp);
        fp.noise = noise;
        let mut dx: [Vec<f64>; 3] = Default::default();
        for f in 0..4 {
            // 52 px apart: the R_s = 25 px truncation discs do not overlap.
            let (img, truth) = grid_frame(&psf, 2e6, sigma_b, 15, 52.0, seed + f, true);
            let det = detect::run(&img, None, &dparams).expect("detection");
            let n = det.detections.len();
            assert_eq!(
                n,
                truth.len(),
                "sigma_B {sigma_b}: every star detected once"
            );
            let c = center::run_analytic(&img, &det.detections, sp, &noise, &cparams)
                .expect("gauss and wgauss");
            let starts: Vec<FitStar> = c[..n]
                .iter()
                .zip(&det.detections)
                .map(|(c, d)| FitStar {
                    x: if c.x.is_finite() { c.x } else { d.x },
                    y: if c.y.is_finite() { c.y } else { d.y },
                    background: Some(crate::testkit::PEDESTAL),
                    flags: 0,
                })
                .collect();
            let t = fit_all(&img, &starts, &field, &fp);
            for (k, d) in det.detections.iter().enumerate() {
                let (cg, cw) = (&c[k], &c[n + k]);
                if (cg.flags | cw.flags) & flags::FIT_FAILED != 0 || !t[k].ok() {
                    continue;
                }
                let tx = truth[nearest(&truth, d.x, d.y, 2.0).expect("matched")].0;
                for (v, x) in dx.iter_mut().zip([cg.x, cw.x, t[k].x]) {
                    v.push(x - tx);
                }
            }
        }
        assert!(
            dx[0].len() >= 880,
            "sigma_B {sigma_b}: {} stars",
            dx[0].len()
        );
        runs.push(dx);
    }
    let std = |v: &[f64]| std_mean(v).0;
    let [g, wg, t] = &runs[0];
    let n = g.len();
    let tol = 3.0 / (2.0 * (n as f64 - 1.0)).sqrt();
    eprintln!(
        "set 2, sigma_B 1: G {:.5} wG {:.5} T {:.5} (n {n})",
        std(g),
        std(wg),
        std(t)
    );
    for (name, v, want) in [("G", g, 0.0041), ("wG", wg, 0.0038), ("T", t, 0.0036)] {
        let got = std(v);
        assert!(
            (got / want - 1.0).abs() < tol + 0.00005 / want,
            "sigma_B 1: {name} {got} against {want}"
        );
    }
    // The ratios at sigma_B = 100, with bootstrap errors over the stars (the methods share
    // each star's noise, so a ratio is far better known than either std).
    let [g, wg, t] = &runs[1];
    let mut r = rng(701);
    for (name, a) in [("G", g), ("wG", wg)] {
        let ratio = std(a) / std(t);
        let draws: Vec<f64> = (0..200)
            .map(|_| {
                let idx: Vec<usize> = (0..a.len()).map(|_| r.random_range(0..a.len())).collect();
                let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
                std(&pick(a)) / std(&pick(t))
            })
            .collect();
        let se = std(&draws);
        eprintln!("set 2, sigma_B 100: {name}/T {ratio:.4} +- {se:.4}");
        assert!(
            (ratio - 1.0).abs() < 0.02 + 2.0 * se,
            "sigma_B 100: {name}/T {ratio} +- {se}"
        );
    }
}

/// Item 8: set 5 (3 x 3 fiducial Moffat beta 2.2 tables, FWHM 4.05, with a coma that grows
/// outwards): G's centres move with position, so its raw std is several times T's; E, built as
/// a 3 x 3 field from the frame's stars, follows the variation; after the 30-constant mapping
/// G's systematic is gone, E is at T's level and G above E, the constant-PSF ordering.
#[test]
fn item8_set5_variable_psf() {
    let (nx, ny, cell) = (20usize, 18usize, 44.0);
    let (w, h) = (nx * cell as usize, ny * cell as usize);
    let truth_field = crate::simulate::paper_run::set5_spec(w, h)
        .build()
        .expect("set-5 field");
    let truth_field = truth_field.as_ref();
    let sigma_p = 2.0;
    let fwhm = 4.05;
    let noise = NoiseModel::synthetic(1.0);
    let center_psf = truth_field.at(w as f64 / 2.0, h as f64 / 2.0);
    let flux = 40000.0 / crate::simulate::profile::psi_max(center_psf.as_ref());
    let mut r = rng(808);
    let mut truth = Vec::new();
    for b in 0..ny {
        for a in 0..nx {
            let x = ((a as f64 + 0.5) * cell).round() + r.random_range(-0.5..0.5);
            let y = ((b as f64 + 0.5) * cell).round() + r.random_range(-0.5..0.5);
            truth.push(Truth { x, y, flux });
        }
    }
    let img = Scene::new(w, h, &truth, truth_field, 21.0).noisy(1.0, 809);
    let dparams = detect::Params {
        fwhm_px: fwhm,
        ..Default::default()
    };
    let det = detect::run(&img, None, &dparams).expect("detection");
    let cparams = center::Params {
        methods: vec![Method::Gauss],
        isolated_radius_sigma: 0.0,
        ..Default::default()
    };
    let g = center::run_analytic(&img, &det.detections, sigma_p, &noise, &cparams).expect("gauss");
    let cands: Vec<Candidate> = g
        .iter()
        .zip(&det.detections)
        .map(|(c, d)| Candidate {
            x: c.x,
            y: c.y,
            flags: c.flags | d.flags,
            background: None,
        })
        .collect();
    let cands: Vec<Candidate> = cands.into_iter().filter(|c| c.x.is_finite()).collect();
    let params = Params {
        grid: FiducialGrid {
            fiducials_x: 3,
            fiducials_y: 3,
        },
        ..Default::default()
    };
    let (e, field) =
        run_frame(&img, &cands, fwhm, sigma_p, 1.0, &noise, &params).expect("epsf run_frame");
    assert!(
        matches!(field, super::FrameEpsf::Field(_)),
        "a 3 x 3 field: {:?}",
        field.warnings()
    );
    let fp = params.fit_params(fwhm, sigma_p, &noise);
    let starts: Vec<FitStar> = cands
        .iter()
        .map(|c| FitStar {
            x: c.x,
            y: c.y,
            background: None,
            flags: 0,
        })
        .collect();
    let t = fit_all(&img, &starts, truth_field, &fp);
    let (mut pos_g, mut pos_e, mut pos_t, mut tx) = (vec![], vec![], vec![], vec![]);
    for k in 0..cands.len() {
        let Some(i) = truth
            .iter()
            .position(|s| (s.x - cands[k].x).hypot(s.y - cands[k].y) < 2.0)
        else {
            continue;
        };
        if !(e[k].ok() && t[k].ok()) {
            continue;
        }
        pos_g.push((cands[k].x, cands[k].y));
        pos_e.push((e[k].x, e[k].y));
        pos_t.push((t[k].x, t[k].y));
        tx.push(truth[i].x);
    }
    assert!(tx.len() > 300, "{} stars", tx.len());
    let raw =
        |p: &[(f64, f64)]| std_mean(&p.iter().zip(&tx).map(|(a, b)| a.0 - b).collect::<Vec<_>>()).0;
    let centre = (w as f64 / 2.0, h as f64 / 2.0);
    let mapped = |p: &[(f64, f64)]| std_mean(&mapped_residuals(p, &tx, w as f64 / 2.0, centre)).0;
    let (rg, re, rt) = (raw(&pos_g), raw(&pos_e), raw(&pos_t));
    let (mg, me, mt) = (mapped(&pos_g), mapped(&pos_e), mapped(&pos_t));
    eprintln!(
        "set 5 raw std G {rg:.5} E {re:.5} T {rt:.5}; after mapping G {mg:.5} E {me:.5} T {mt:.5}; {}",
        field.warnings().join("; ")
    );
    assert!(
        rg > 3.0 * rt,
        "raw G {rg} against T {rt}: no position-dependent systematic"
    );
    assert!(re > rt, "raw: E {re} T {rt}");
    assert!(mg < 0.5 * rg, "mapping left G at {mg} of {rg}");
    assert!(me <= 1.10 * mt, "mapped E {me} vs T {mt}");
    assert!(mg > me, "mapped G {mg} vs E {me}");
}
