//! Builder acceptance on seeded stamps: docs/method/epsf.md#acceptance (std(E)/std(T) <= 1.05 with the
//! default kernel rule and 15 ovs sampling stars; a 5 x 5 kernel must fail the bound).

use super::build::{BuildParams, SamplingStar, build};
use super::fit::{FitParams, FitStar, fit_all, local_background};
use super::kernel::KernelKind;
use super::testutil::*;
use crate::psf::{Constant, Epsf, PsfField};
use crate::simulate::profile::PixelGaussian;
use rand::RngExt;
use std::sync::Arc;

/// A sampling frame of `count` stars with peaks log-uniform in [2000, 50000] (docs/method/simulation.md#frame-layout),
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
        Scene::new(size, size, &truth, &field, render_radius).exact()
    } else {
        Scene::new(size, size, &truth, &field, render_radius).noisy(sigma_b, seed + 1)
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

/// A science frame of 225 stars of the case (sigma_B = 1); returns residuals x_meas - x_true of
/// E (fitted with `built`) and T (with the true profile).
fn residuals(
    case: &Case,
    built: &dyn PsfField,
    fit: &FitParams,
    true_b: bool,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let mut r = rng(seed);
    let truth = grid_stars(15, 15, case.cell, case.flux, &mut r);
    let size = (15.0 * case.cell) as usize;
    let field = Constant(case.psf.clone());
    let img = Scene::new(size, size, &truth, &field, case.render_radius).noisy(1.0, seed + 7);
    // Both methods start from the same perturbed centres and fit the same stars.
    let starts: Vec<FitStar> = truth
        .iter()
        .map(|t| FitStar {
            x: t.x + 0.3 * r.random_range(-1.0..1.0),
            y: t.y + 0.3 * r.random_range(-1.0..1.0),
            background: None,
            flags: 0,
        })
        .collect();
    let e = fit_all(&img, &starts, built, fit);
    // true_b: T holds the true pedestal instead of the annulus median (diagnostics).
    let t = if true_b {
        let s2: Vec<FitStar> = starts
            .iter()
            .map(|s| FitStar {
                background: Some(1000.0),
                ..*s
            })
            .collect();
        fit_all(&img, &s2, &field, fit)
    } else {
        fit_all(&img, &starts, &field, fit)
    };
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
    /// Sampling stars per node of oversampling (the paper's 15).
    stars_per_ovs: usize,
}

fn ratio_e_over_t(
    case: &Case,
    kernel: Option<(KernelKind, usize)>,
    tweak: &dyn Fn(&mut BuildParams),
    true_b: bool,
    seed: u64,
) -> (f64, f64, f64, BuildReport) {
    let rf = 2.5 * case.sigma;
    let mut bp = BuildParams::new(case.fwhm, rf);
    bp.fit.noise = crate::center::NoiseModel::synthetic(1.0);
    if let Some((k, n)) = kernel {
        bp.kernel = k;
        bp.kernel_size = n;
    }
    tweak(&mut bp);
    let count = case.stars_per_ovs * bp.ovs;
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
    let (de, dt) = residuals(case, &field, &fit, true_b, seed + 100);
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
        stars_per_ovs: 15,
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
        stars_per_ovs: 15,
    }
}

fn keep(_: &mut BuildParams) {}

#[test]
fn item5_set1_default_kernel_reaches_true_profile() {
    let case = set1();
    let (ratio, se, st, rep) = ratio_e_over_t(&case, None, &keep, false, 11);
    eprintln!("set1 default: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.4} {rep:?}");
    assert!(ratio <= 1.05, "std(E)/std(T) = {ratio}");
    assert!(rep.converged && rep.kernel_size == 31 && rep.ovs == 4);
}

#[test]
fn item5_set1_5x5_kernel_fails() {
    let case = set1();
    let (ratio, se, st, _) =
        ratio_e_over_t(&case, Some((KernelKind::Quartic, 5)), &keep, false, 11);
    eprintln!("set1 5x5 quartic: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.3}");
    assert!(ratio > 1.05, "the 5 x 5 kernel should fail: ratio {ratio}");
}

/// The default builder reaches the true profile of a narrow Moffat with the kernel size and
/// oversampling it chooses, and the 5 x 5 quartic kernel does not.
fn item5_moffat(fwhm: f64, beta: f64, seed: u64, kernel_size: usize, ovs: usize) {
    let case = moffat(fwhm, beta);
    let (ratio, se, st, rep) = ratio_e_over_t(&case, None, &keep, false, seed);
    eprintln!("moffat {fwhm:.1}: std(E) {se:.5} std(T) {st:.5} ratio {ratio:.4} {rep:?}");
    assert!(ratio <= 1.05, "std(E)/std(T) = {ratio}");
    assert!(rep.kernel_size == kernel_size && rep.ovs == ovs, "{rep:?}");
    let (bad, ..) = ratio_e_over_t(&case, Some((KernelKind::Quartic, 5)), &keep, false, seed);
    eprintln!("moffat {fwhm:.1} 5x5: ratio {bad:.3}");
    assert!(bad > 1.05);
}

#[test]
fn item5_moffat_fwhm_2_5() {
    item5_moffat(2.5, 1.5114, 21, 13, 4);
}

#[test]
fn item5_moffat_fwhm_2_0() {
    item5_moffat(2.0, 1.1989, 31, 15, 6);
}

/// One row of the diagnostic tables: std(E)/std(T) for seeds 101, 202 and 303, T first holding
/// the annulus background (as E does), then the true pedestal.
fn three_realisations(
    case: &Case,
    kernel: Option<(KernelKind, usize)>,
    tweak: &dyn Fn(&mut BuildParams),
) -> String {
    let ratios = |true_b| {
        [101u64, 202, 303]
            .map(|seed| format!("{:.3}", ratio_e_over_t(case, kernel, tweak, true_b, seed).0))
            .join(" ")
    };
    format!("{} | {}", ratios(false), ratios(true))
}

/// The cases of the diagnostic tables.
fn diag_cases() -> [(&'static str, Case); 3] {
    [
        ("set 1", set1()),
        ("Moffat FWHM 2.5", moffat(2.5, 1.5114)),
        ("Moffat FWHM 2.0", moffat(2.0, 1.1989)),
    ]
}

/// Figures for docs/epsf.md: std(E)/std(T) per case and builder variant over three
/// realisations, T holding the annulus background (as E does) or the true pedestal.
#[test]
#[ignore]
fn diag_item5_table() {
    use super::build::{NodeWeights, Smoothing};
    let cases = diag_cases();
    type Variant = (&'static str, Option<KernelKind>, fn(&mut BuildParams));
    let variants: [Variant; 6] = [
        ("default (separable quartic)", None, |_| {}),
        (
            "separable quadratic",
            Some(KernelKind::SeparableQuadratic),
            |_| {},
        ),
        ("5x5 quartic (photutils)", Some(KernelKind::Quartic), |_| {}),
        ("inverse-variance node median", None, |b| {
            b.node_weights = NodeWeights::InverseVariance
        }),
        ("ivw + free B in refits", None, |b| {
            b.node_weights = NodeWeights::InverseVariance;
            b.fit.background_free = true;
        }),
        ("twicing", None, |b| b.smoothing = Smoothing::Twicing),
    ];
    for (name, case) in cases.iter() {
        for (label, kernel, tweak) in variants.iter() {
            let k = kernel.map(|k| {
                let n = if k == KernelKind::Quartic {
                    5
                } else {
                    super::kernel::auto_kernel_size(case.fwhm, super::grid::auto_ovs(case.fwhm))
                };
                (k, n)
            });
            eprintln!("{name} | {label} | {}", three_realisations(case, k, tweak));
        }
    }
}

/// The smoothing bias alone: the exact set-1 table smoothed once by each kernel, then fitted.
#[test]
#[ignore]
fn diag_smoothed_truth() {
    use super::grid::{EpsfGrid, Interpolation};
    use super::kernel::Kernel;
    let case = set1();
    let fit = FitParams::new(7.5);
    for (kind, n) in [
        (KernelKind::SeparableQuadratic, 31),
        (KernelKind::SeparableQuadratic, 15),
        (KernelKind::SeparableQuartic, 31),
    ] {
        let g = EpsfGrid::tabulate(case.psf.as_ref(), 4, 11, Interpolation::Spline).unwrap();
        let k = Kernel::new(kind, n).unwrap();
        let mut v = k.smooth(g.values(), g.size());
        let s: f64 = v.iter().sum::<f64>() / 16.0;
        v.iter_mut().for_each(|x| *x /= s);
        let c = g.size() * g.size() / 2;
        let peak_err = (v[c] - g.values()[c]) / g.values()[c];
        let sm = EpsfGrid::new(v, 4, 11, Interpolation::Spline).unwrap();
        let field = Constant(Arc::new(sm));
        let (de, dt) = residuals(&case, &field, &fit, false, 111);
        let d: Vec<f64> = de.iter().zip(&dt).map(|(a, b)| a - b).collect();
        eprintln!(
            "{kind:?} {n}: peak err {peak_err:.3e} ratio {:.4} std(E-T) {:.5}",
            std(&de) / std(&dt),
            std(&d)
        );
    }
}

/// Separable-quadratic variants (docs/epsf.md): twicing and inverse-variance node weights.
#[test]
#[ignore]
fn diag_quadratic_variants() {
    use super::build::{NodeWeights, Smoothing};
    let cases = diag_cases();
    type Variant = (&'static str, fn(&mut BuildParams));
    let variants: [Variant; 2] = [
        ("quadratic + twicing", |b| b.smoothing = Smoothing::Twicing),
        ("quadratic + ivw", |b| {
            b.node_weights = NodeWeights::InverseVariance
        }),
    ];
    for (name, case) in cases.iter() {
        let n = super::kernel::auto_kernel_size(case.fwhm, super::grid::auto_ovs(case.fwhm));
        for (label, tweak) in variants.iter() {
            let k = Some((KernelKind::SeparableQuadratic, n));
            eprintln!("{name} | {label} | {}", three_realisations(case, k, tweak));
        }
    }
}

#[test]
#[ignore]
fn diag_quadratic_peak_bias() {
    use super::grid::{EpsfGrid, Interpolation, auto_ovs, half_size_px};
    use super::kernel::{Kernel, auto_kernel_size};
    for (name, case) in diag_cases() {
        let ovs = auto_ovs(case.fwhm);
        let re = half_size_px(case.fwhm, 2.5 * case.sigma);
        let n = auto_kernel_size(case.fwhm, ovs);
        let g = EpsfGrid::tabulate(case.psf.as_ref(), ovs, re, Interpolation::Spline).unwrap();
        for kind in [KernelKind::SeparableQuadratic, KernelKind::SeparableQuartic] {
            let k = Kernel::new(kind, n).unwrap();
            let v = k.smooth(g.values(), g.size());
            let c = g.size() * g.size() / 2;
            eprintln!(
                "{name} {kind:?} {n}: peak change {:.3e}",
                (v[c] - g.values()[c]) / g.values()[c]
            );
        }
    }
}

/// Figure 10 of the paper (docs/method/centering.md#pixel-phase-bias): on the critically sampled
/// Moffat beta 1.2 of FWHM 2 px, G's centre is pulled towards the pixel centre by up to 0.0071 px
/// (center::tests_profiles::item4), while an ePSF built at the oversampling the builder chooses
/// there (6) from a noisy sampling frame leaves a pattern a fifth of G's: noise-free stars over 40
/// phases, E's error rms 0.00095 px (max 0.0020) against G's 0.0048 (max 0.0071). What is left is
/// no smooth function of phase but jumps where the fit disc gains or loses a pixel, with the built
/// table's small misfit; ovs 4 and 8 give the same (measured max 0.0018 both).
#[test]
fn fig10_epsf_removes_most_of_the_pixel_phase_bias() {
    let case = moffat(2.0, 1.1989);
    let rf = 2.5 * case.sigma;
    let mut bp = BuildParams::new(case.fwhm, rf);
    bp.fit.noise = crate::center::NoiseModel::synthetic(1.0);
    assert_eq!(bp.ovs, 6, "the builder's oversampling below FWHM 2.5");
    let (img, stars) = sampling_frame(
        case.psf.clone(),
        15 * bp.ovs,
        case.cell,
        case.render_radius,
        rf,
        case.fwhm,
        1.0,
        1010,
    );
    let built = build(&img, &stars, &bp).expect("build");
    let field = Constant(built.grid.clone());
    let truth_field = Constant(case.psf.clone());
    let fit = FitParams::new(rf);
    let n = 40;
    let truth: Vec<Truth> = (0..n)
        .map(|k| Truth {
            x: 26.0 + 52.0 * k as f64 + (-0.5 + (k as f64 + 0.5) / n as f64),
            y: 26.0,
            flux: case.flux,
        })
        .collect();
    let stamp = Scene::new(52 * n, 52, &truth, &truth_field, case.render_radius).exact();
    let starts: Vec<FitStar> = truth
        .iter()
        .map(|t| FitStar {
            x: t.x + 0.1,
            y: t.y - 0.1,
            background: Some(crate::testkit::PEDESTAL),
            flags: 0,
        })
        .collect();
    let e = fit_all(&stamp, &starts, &field, &fit);
    let t = fit_all(&stamp, &starts, &truth_field, &fit);
    assert!(e.iter().chain(&t).all(|f| f.ok()));
    let errors = |fits: &[super::fit::EpsfFit]| -> Vec<f64> {
        fits.iter().zip(&truth).map(|(f, s)| f.x - s.x).collect()
    };
    let (de, dt) = (errors(&e), errors(&t));
    // A constant offset is the ePSF's origin convention, not a phase pattern.
    let mean = de.iter().sum::<f64>() / n as f64;
    let max_e = de.iter().fold(0.0f64, |m, d| m.max((d - mean).abs()));
    let rms_e = (de.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    let max_t = dt.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    eprintln!(
        "FWHM 2, ovs 6: E over phase max {max_e:.5} rms {rms_e:.5} px (offset {mean:+.5}), T {max_t:.1e}"
    );
    assert!(max_t < 1e-6, "the true profile: {max_t}");
    assert!(
        rms_e < 0.0048 / 4.0,
        "E's rms over phase {rms_e} px against G's 0.0048"
    );
}

/// How many sampling stars an accurate ePSF needs (the paper's "15 x grid points per pixel"):
/// std(E)/std(T) on set 1's brightest level with 2, 5, 15 and 30 stars per ovs (ovs 4), each
/// the mean of three sampling frames, with the builder's kernel widening below 15 ovs and
/// without it. Measured: 1.032, 1.037, 1.000, 1.001 with it; 1.005 and 1.004 at 2 and 5 without.
/// For this smooth profile even 8 stars are within 5 %, and the widening costs 3 % where it acts.
#[test]
fn sampling_stars_an_accurate_epsf_needs() {
    let no_widening = |bp: &mut BuildParams| bp.min_stars_per_ovs = 0.0;
    let mut means = Vec::new();
    for (per_ovs, widen) in [
        (2, true),
        (5, true),
        (15, true),
        (30, true),
        (2, false),
        (5, false),
    ] {
        let case = Case {
            stars_per_ovs: per_ovs,
            ..set1()
        };
        let tweak: &dyn Fn(&mut BuildParams) = if widen { &keep } else { &no_widening };
        let ratios: Vec<f64> = [41, 42, 43]
            .iter()
            .map(|&seed| ratio_e_over_t(&case, None, tweak, false, seed).0)
            .collect();
        let mean = ratios.iter().sum::<f64>() / 3.0;
        eprintln!(
            "set 1, {per_ovs} stars per ovs, widening {widen}: std(E)/std(T) {ratios:.4?}, mean {mean:.4}"
        );
        means.push(mean);
    }
    assert!(
        means[2] <= 1.01 && means[3] <= 1.01,
        "15 and 30 per ovs: {means:?}"
    );
    assert!(means.iter().all(|&m| m <= 1.05), "{means:?}");
}
