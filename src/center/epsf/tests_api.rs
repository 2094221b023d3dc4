//! The public API: parameters from TOML, run_frame on a frame like the peer baseline, the
//! recentring alternative, free background and error paths.

use super::build::{BuildError, BuildParams, Recentre, SamplingStar, build};
use super::fit::{FitParams, fit_star};
use super::kernel::KernelKind;
use super::testutil::*;
use super::{Candidate, Error, Params, run_frame};
use crate::center::NoiseModel;
use crate::psf::{Constant, Epsf};
use crate::simulate::profile::PixelGaussian;
use rand::RngExt;
use std::sync::Arc;

#[test]
fn params_from_toml_with_defaults_and_clear_errors() {
    let p: Params = toml::from_str("grid = \"3x3\"\nkernel = \"separable_quadratic\"\nkernel_size = 21\nrecentre = \"symmetry\"\nweights = \"model\"\n").unwrap();
    assert_eq!((p.grid.fiducials_x, p.grid.fiducials_y), (3, 3));
    assert_eq!(p.kernel, KernelKind::SeparableQuadratic);
    assert_eq!(p.kernel_size, Some(21));
    assert_eq!(p.recentre, Recentre::Symmetry);
    assert_eq!(p.max_iter, 10);
    assert_eq!(p.tol_px, 1e-3);
    assert_eq!(p.ovs, None);
    // The window: 2.5 sigma, 3.5 on undersampled frames, unless set.
    assert_eq!((p.radius_sigma(3.0), p.radius_sigma(2.2)), (2.5, 3.5));
    let set = Params {
        fit_radius_sigma: Some(2.5),
        ..Default::default()
    };
    assert_eq!(set.radius_sigma(2.2), 2.5);
    let e = toml::from_str::<Params>("kernal = \"quartic\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("kernal"), "{e}");
    let e = toml::from_str::<Params>("grid = \"3by3\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("3by3"), "{e}");
    let back: Params = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
    let bad = Params {
        kernel_size: Some(4),
        ..Default::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(Error::InvalidParam {
            key: "kernel_size",
            ..
        })
    ));
}

/// The peer baseline on stamps: 225 Gaussian stars (sigma 3 px, F = 1e5) on a Poisson sky of
/// 1000 with read noise 10; the ePSF is built from those same stars by `run_frame`.
/// std(x - x_true) must be within 5 % of the Cramer-Rao bound (docs/method/bounds.md#cramer-rao-bound, V = F psi + sky
/// + read^2, B fixed).
#[test]
fn peer_baseline_run_frame_reaches_the_bound() {
    let psf = Arc::new(PixelGaussian::new(3.0));
    let mut r = rng(2024);
    let truth = grid_stars(15, 15, 44.0, 1e5, &mut r);
    let mut img = Scene::new(660, 660, &truth, &Constant(psf.clone()), 22.0).poisson_sky(0.0, 2025);
    let nd = rand_distr::Normal::new(0.0, 10.0).unwrap();
    for v in img.data.iter_mut() {
        *v += rand_distr::Distribution::sample(&nd, &mut r);
    }
    // Starts as a detector + G fit would give them: within ~0.1 px.
    let cands: Vec<Candidate> = truth
        .iter()
        .map(|t| Candidate {
            x: t.x + 0.1 * r.random_range(-1.0..1.0),
            y: t.y + 0.1 * r.random_range(-1.0..1.0),
            flags: 0,
            background: None,
        })
        .collect();
    let noise = NoiseModel {
        gain_e_per_adu: 1.0,
        read_noise_e: 10.0,
        sky_adu: None,
        quantisation_adu: 0.0,
    };
    let sigma_bg = (1000.0f64 + 100.0).sqrt();
    let (fits, field) = run_frame(
        &img,
        &cands,
        2.35482 * 3.0,
        3.0,
        sigma_bg,
        &noise,
        &Params::default(),
    )
    .unwrap();
    let b = &field.tables()[0];
    assert!(b.converged, "{}", b.log_text());
    let d: Vec<f64> = fits
        .iter()
        .zip(&truth)
        .filter(|(f, _)| f.ok())
        .map(|(f, t)| f.x - t.x)
        .collect();
    assert!(d.len() >= 220);
    let bound = cramer_rao_x(psf.as_ref(), 1e5, sigma_bg, 7.5, 64);
    let s = std(&d);
    eprintln!(
        "peer baseline: std {s:.5} px, CR bound {bound:.5} px, ratio {:.3}, {} iterations",
        s / bound,
        b.log.len()
    );
    // 225 stars: the std itself has a 4.7 % Monte-Carlo error, so allow 1.05 + 2 sigma.
    assert!(
        s <= (1.05 + 2.0 * 0.047) * bound,
        "std {s} vs bound {bound}"
    );
}

fn small_set1(
    recentre: Recentre,
    count: usize,
    seed: u64,
) -> (super::BuiltEpsf, Arc<PixelGaussian>) {
    let psf = Arc::new(PixelGaussian::new(1.5));
    let mut r = rng(seed);
    let side = (count as f64).sqrt().ceil() as usize;
    let mut truth = grid_stars(side, side, 30.0, 3e5, &mut r);
    truth.truncate(count);
    let size = side * 30;
    let img = Scene::new(size, size, &truth, &Constant(psf.clone()), 15.0).noisy(1.0, seed + 1);
    let stars = offset_starts(&truth, (0.15, -0.1));
    let mut bp = BuildParams::new(1.5 * 2.35482, 3.75);
    bp.recentre = recentre;
    (build(&img, &stars, &bp).unwrap(), psf)
}

#[test]
fn both_recentring_rules_centre_a_symmetric_profile() {
    for rule in [Recentre::Moment, Recentre::Symmetry] {
        let (b, psf) = small_set1(rule, 64, 7);
        let g = &b.grid;
        // The centred table: psi(+1/2, 0) = psi(-1/2, 0) and psi(0, +1/2) = psi(0, -1/2).
        let peak = g.value(0.0, 0.0);
        let ax = (g.value(0.5, 0.0) - g.value(-0.5, 0.0)) / peak;
        let ay = (g.value(0.0, 0.5) - g.value(0.0, -0.5)) / peak;
        assert!(
            ax.abs() < 2e-3 && ay.abs() < 2e-3,
            "{rule:?}: asymmetry {ax:e} {ay:e}"
        );
        // Sampling stars end at their true positions (the starts were off by (0.15, -0.1)).
        let mean_dx: f64 = b.stars.iter().map(|s| s.x - s.x0).sum::<f64>() / b.stars.len() as f64;
        assert!(
            (mean_dx + 0.15).abs() < 0.01,
            "{rule:?}: mean shift {mean_dx}"
        );
        assert!((g.normalisation() - 1.0).abs() < 1e-12);
        // Close to the generating profile.
        assert!((g.value(0.3, -0.2) - psf.value(0.3, -0.2)).abs() < 0.02 * psf.value(0.0, 0.0));
    }
}

#[test]
fn too_few_stars_warn_or_fail() {
    // 20 stars at ovs 6 (FWHM 3.53 -> ovs 4 actually: 20 < 60): a warning and a wider kernel.
    let (b, _) = small_set1(Recentre::Moment, 20, 9);
    assert!(
        b.warnings.iter().any(|w| w.contains("kernel widened")),
        "{:?}",
        b.warnings
    );
    let img = crate::image::Image::filled(50, 50, 1000.0);
    let stars = vec![
        SamplingStar {
            x: 25.0,
            y: 25.0,
            background: 1000.0,
            flux: None
        };
        3
    ];
    let e = build(&img, &stars, &BuildParams::new(3.0, 3.0)).unwrap_err();
    assert!(matches!(e, BuildError::TooFewStars { .. }), "{e}");
}

#[test]
fn free_background_is_recovered() {
    let psf = PixelGaussian::new(2.0);
    let t = [Truth {
        x: 30.3,
        y: 29.6,
        flux: 5e5,
    }];
    let img = Scene::new(60, 60, &t, &Constant(Arc::new(psf)), 20.0)
        .pedestal(1234.5)
        .exact();
    let mut fp = FitParams::new(10.0);
    fp.background_free = true;
    let f = fit_star(&img, &psf, 30.0, 30.0, 1200.0, &fp).unwrap();
    assert!(f.ok());
    assert!(
        (f.x - 30.3).abs() < 1e-6 && (f.y - 29.6).abs() < 1e-6,
        "{f:?}"
    );
    assert!(
        (f.background - 1234.5).abs() < 1e-4 && (f.flux / 5e5 - 1.0).abs() < 1e-6,
        "{f:?}"
    );
}

#[test]
fn sampling_star_selection_rules() {
    let psf = Arc::new(PixelGaussian::new(1.5));
    // (x, y, flux): good, flagged, faint, near the edge, and a close pair.
    let stars = [
        (40.0, 40.0, 1e5),
        (80.0, 40.0, 1e5),
        (120.0, 40.0, 300.0),
        (6.0, 80.0, 1e5),
        (80.0, 100.0, 1e5),
        (84.0, 100.0, 5e4),
    ];
    let truth: Vec<Truth> = stars
        .iter()
        .map(|&(x, y, flux)| Truth { x, y, flux })
        .collect();
    let img = Scene::new(160, 140, &truth, &Constant(psf), 12.0).noisy(2.0, 3);
    let cands: Vec<Candidate> = stars
        .iter()
        .enumerate()
        .map(|(k, &(x, y, _))| Candidate {
            x,
            y,
            flags: if k == 1 { crate::flags::SATURATED } else { 0 },
            background: None,
        })
        .collect();
    let p = Params::default();
    let (sel, bgs) = super::select_sampling_stars(&img, &cands, 9, 3.75, 2.0, &p);
    let xs: Vec<(f64, f64)> = sel.iter().map(|s| (s.x, s.y)).collect();
    assert_eq!(xs, vec![(40.0, 40.0)], "{xs:?}");
    assert!(
        bgs.iter()
            .all(|b| b.is_some_and(|b| (b - 1000.0).abs() < 2.0)),
        "{bgs:?}"
    );
}
