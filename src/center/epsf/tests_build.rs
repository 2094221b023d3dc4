//! Builder acceptance on seeded stamps: science.md 11 item 5 (std(E)/std(T) <= 1.05 with the
//! default kernel rule and 15 ovs sampling stars; a 5 x 5 kernel must fail the bound).

use super::build::{BuildParams, SamplingStar, build};
use super::fit::{FitParams, FitStar, fit_all, local_background};
use super::kernel::KernelKind;
use super::testutil::*;
use crate::psf::{Constant, Epsf, PsfField};
use crate::simulate::profile::PixelGaussian;
use rand::RngExt;
use std::sync::Arc;

/// A sampling frame of `count` stars with peaks log-uniform in [2000, 50000] (science.md 3.1),
/// and the sampling-star list with centroid starts and annulus backgrounds.
#[allow(clippy::too_many_arguments)]
pub fn sampling_frame(
    psf: Arc<dyn Epsf>,
    count: usize,
    cell: f64,
    render_radius: f64,
    fit_radius: f64,
    fwhm: f64,
    sigma_b: f64,
    seed: u64,
) -> (crate::image::Image, Vec<SamplingStar>) {
    let side = (count as f64).sqrt().ceil() as usize;
    let mut r = rng(seed);
    let pos = grid_positions(side, side, cell, &mut r);
    let peak0 = psf.value(0.0, 0.0);
    let truth: Vec<Truth> = pos
        .iter()
        .take(count)
        .map(|&(x, y)| {
            let peak = (2000f64.ln() + r.random_range(0.0..1.0) * (50000f64 / 2000.0).ln()).exp();
            Truth {
                x,
                y,
                flux: peak / peak0,
            }
        })
        .collect();
    let size = (side as f64 * cell) as usize;
    let field = Constant(psf);
    // sigma_b < 0: noise-free (diagnostics).
    let img = if sigma_b < 0.0 {
        render_exact(size, size, &truth, &field, render_radius, 1000.0)
    } else {
        render(
            size,
            size,
            &truth,
            &field,
            render_radius,
            1000.0,
            sigma_b,
            false,
            seed + 1,
        )
    };
    let h = fwhm.ceil() as i64;
    let stars = truth
        .iter()
        .map(|t| {
            let b = local_background(&img, t.x, t.y, fit_radius + 3.0, fit_radius + 8.0)
                .unwrap()
                .0;
            let (x, y) = centroid(&img, t.x, t.y, h, b);
            SamplingStar {
                x,
                y,
                background: b,
                flux: None,
            }
        })
        .collect();
    (img, stars)
}

/// A science frame of 225 stars of flux `flux`; returns residuals x_meas - x_true of E and T.
#[allow(clippy::too_many_arguments)]
pub fn residuals(
    truth_psf: Arc<dyn Epsf>,
    built: &dyn PsfField,
    flux: f64,
    cell: f64,
    render_radius: f64,
    fit: &FitParams,
    sigma_b: f64,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let mut r = rng(seed);
    let pos = grid_positions(15, 15, cell, &mut r);
    let truth: Vec<Truth> = pos.iter().map(|&(x, y)| Truth { x, y, flux }).collect();
    let size = (15.0 * cell) as usize;
    let field = Constant(truth_psf);
    let img = render(
        size,
        size,
        &truth,
        &field,
        render_radius,
        1000.0,
        sigma_b,
        false,
        seed + 7,
    );
    // Both methods start from the same perturbed centres and fit the same stars.
    let starts: Vec<FitStar> = truth
        .iter()
        .map(|t| FitStar {
            x: t.x + 0.3 * r.random_range(-1.0..1.0),
            y: t.y + 0.3 * r.random_range(-1.0..1.0),
            background: None,
        })
        .collect();
    let e = fit_all(&img, &starts, built, fit);
    let t = fit_all(&img, &starts, &field, fit);
    let mut de = Vec::new();
    let mut dt = Vec::new();
    for ((a, b), tr) in e.iter().zip(&t).zip(&truth) {
        if a.ok() && b.ok() {
            de.push(a.x - tr.x);
            dt.push(b.x - tr.x);
        }
    }
    (de, dt)
}

struct Case {
    psf: Arc<dyn Epsf>,
    fwhm: f64,
    sigma: f64,
    flux: f64,
    cell: f64,
    render_radius: f64,
}

fn ratio_e_over_t(
    case: &Case,
    kernel: Option<(KernelKind, usize)>,
    seed: u64,
) -> (f64, f64, f64, BuildReport) {
    let rf = 2.5 * case.sigma;
    let mut bp = BuildParams::new(case.fwhm, rf);
    if let Some((k, n)) = kernel {
        bp.kernel = k;
        bp.kernel_size = n;
    }
    let count = 15 * bp.ovs;
    let (img, stars) = sampling_frame(
        case.psf.clone(),
        count,
        case.cell,
        case.render_radius,
        rf,
        case.fwhm,
        1.0,
        seed,
    );
    let built = build(&img, &stars, &bp).expect("build");
    let report = BuildReport {
        iterations: built.log.len(),
        converged: built.converged,
        kernel_size: built.kernel_size,
        ovs: built.ovs(),
    };
    let field = Constant(built.grid.clone());
    let fit = FitParams::new(rf);
    let (de, dt) = residuals(
        case.psf.clone(),
        &field,
        case.flux,
        case.cell,
        case.render_radius,
        &fit,
        1.0,
        seed + 100,
    );
    (std(&de) / std(&dt), std(&de), std(&dt), report)
}

#[derive(Debug)]
#[allow(dead_code)]
struct BuildReport {
    iterations: usize,
    converged: bool,
    kernel_size: usize,
    ovs: usize,
}

fn set1() -> Case {
    let g = PixelGaussian::new(3.0);
    Case {
        flux: 60000.0 / g.value(0.0, 0.0),
        psf: Arc::new(g),
        fwhm: 2.35482 * 3.0,
        sigma: 3.0,
        cell: 40.0,
        render_radius: 24.0,
    }
}

fn moffat(fwhm: f64, sigma_p: f64) -> Case {
    Case {
        psf: Arc::new(PixelMoffat::from_fwhm(fwhm, 1.2, 25.0)),
        fwhm,
        sigma: sigma_p,
        flux: 2e6,
        cell: 52.0,
        render_radius: 25.0,
    }
}

#[test]
fn item5_set1_default_kernel_reaches_true_profile() {
    let case = set1();
    let (ratio, se, st, rep) = ratio_e_over_t(&case, None, 11);
    eprintln!("set1 default: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.4} {rep:?}");
    assert!(ratio <= 1.05, "std(E)/std(T) = {ratio}");
    assert!(rep.converged && rep.kernel_size == 31 && rep.ovs == 4);
}

#[test]
fn item5_set1_5x5_kernel_fails() {
    let case = set1();
    let (ratio, se, st, _) = ratio_e_over_t(&case, Some((KernelKind::Quartic, 5)), 11);
    eprintln!("set1 5x5 quartic: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.3}");
    assert!(ratio > 1.05, "the 5 x 5 kernel should fail: ratio {ratio}");
}

#[test]
fn item5_moffat_fwhm_2_5() {
    let case = moffat(2.5, 1.5114);
    let (ratio, se, st, rep) = ratio_e_over_t(&case, None, 21);
    eprintln!("moffat 2.5: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.4} {rep:?}");
    assert!(ratio <= 1.05, "std(E)/std(T) = {ratio}");
    let (bad, ..) = ratio_e_over_t(&case, Some((KernelKind::Quartic, 5)), 21);
    eprintln!("moffat 2.5 5x5: ratio {bad:.3}");
    assert!(bad > 1.05);
}

#[test]
fn item5_moffat_fwhm_2_0() {
    let case = moffat(2.0, 1.1989);
    let (ratio, se, st, rep) = ratio_e_over_t(&case, None, 31);
    eprintln!("moffat 2.0: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.4} {rep:?}");
    assert!(ratio <= 1.05, "std(E)/std(T) = {ratio}");
    let (bad, ..) = ratio_e_over_t(&case, Some((KernelKind::Quartic, 5)), 31);
    eprintln!("moffat 2.0 5x5: ratio {bad:.3}");
    assert!(bad > 1.05);
}

#[test]
#[ignore]
fn diag_set1() {
    let case = set1();
    let rf = 7.5;
    let mut bp = BuildParams::new(case.fwhm, rf);
    if let Ok(k) = std::env::var("DIAG_KERNEL") {
        bp.kernel_size = k.parse().unwrap();
        if bp.kernel_size == 1 {
            bp.kernel = KernelKind::None;
            bp.kernel_size = 5;
        }
    }
    if std::env::var("DIAG_UPDATE").is_ok() {
        bp.smoothing = super::build::Smoothing::Update;
    }
    if std::env::var("DIAG_TWICE").is_ok() {
        bp.smoothing = super::build::Smoothing::Twicing;
    }
    if std::env::var("DIAG_QUADRATIC").is_ok() {
        bp.kernel = KernelKind::SeparableQuadratic;
    }
    if let Ok(k) = std::env::var("DIAG_ITER") {
        bp.max_iter = k.parse().unwrap();
        bp.tol_px = 0.0;
    }
    let fit = FitParams::new(rf);
    for sigma_b in [-1.0f64, 1.0] {
        for seed in [11u64, 12, 13] {
            let (img, stars) = sampling_frame(
                case.psf.clone(),
                60,
                case.cell,
                case.render_radius,
                rf,
                case.fwhm,
                sigma_b,
                seed,
            );
            let built = build(&img, &stars, &bp).expect("build");
            // Table error vs truth.
            let g = &built.grid;
            let mut worst: f64 = 0.0;
            let mut asym: f64 = 0.0;
            for j in 0..g.size() {
                for i in 0..g.size() {
                    let (dx, dy) = (g.node_offset(i), g.node_offset(j));
                    worst =
                        worst.max((g.values()[j * g.size() + i] - case.psf.value(dx, dy)).abs());
                    asym = asym.max((g.value(dx, dy) - g.value(-dx, dy)).abs());
                }
            }
            let field = Constant(built.grid.clone());
            let (de, dt) = residuals(
                case.psf.clone(),
                &field,
                case.flux,
                case.cell,
                case.render_radius,
                &fit,
                1.0,
                seed + 100,
            );
            let d: Vec<f64> = de.iter().zip(&dt).map(|(a, b)| a - b).collect();
            eprintln!(
                "sigma_b {sigma_b} seed {seed}: ratio {:.4} std(E-T) {:.5} max|table-truth|/peak {:.2e} max asym/peak {:.2e} iters {}",
                std(&de) / std(&dt),
                std(&d),
                worst / 0.0175,
                asym / 0.0175,
                built.log.len()
            );
        }
    }
}

#[test]
#[ignore]
fn diag_smoothed_truth() {
    use super::grid::{EpsfGrid, Interpolation};
    use super::kernel::Kernel;
    let case = set1();
    let fit = FitParams::new(7.5);
    for (kind, n) in [
        (KernelKind::None, 5),
        (KernelKind::SeparableQuadratic, 31),
        (KernelKind::SeparableQuadratic, 15),
        (KernelKind::SeparableQuartic, 31),
    ] {
        let g = EpsfGrid::tabulate(case.psf.as_ref(), 4, 11, Interpolation::Spline).unwrap();
        let k = Kernel::new(kind, n).unwrap();
        let mut v = k.smooth(g.values(), g.size());
        let s: f64 = v.iter().sum::<f64>() / 16.0;
        v.iter_mut().for_each(|x| *x /= s);
        let peak_err = (v[g.size() * g.size() / 2] - g.values()[g.size() * g.size() / 2])
            / g.values()[g.size() * g.size() / 2];
        let sm = EpsfGrid::new(v, 4, 11, Interpolation::Spline).unwrap();
        let field = Constant(Arc::new(sm));
        let (de, dt) = residuals(
            case.psf.clone(),
            &field,
            case.flux,
            case.cell,
            case.render_radius,
            &fit,
            1.0,
            111,
        );
        let d: Vec<f64> = de.iter().zip(&dt).map(|(a, b)| a - b).collect();
        eprintln!(
            "{kind:?} {n}: peak err {peak_err:.3e} ratio {:.4} std(E-T) {:.5}",
            std(&de) / std(&dt),
            std(&d)
        );
    }
}
