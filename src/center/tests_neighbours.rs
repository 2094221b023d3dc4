//! docs/method/centering.md#neighbours: pairs of Moffat stars 1.6 FWHM apart, whose wings reach
//! each other's window; with the neighbours' models subtracted gauss and wgauss come closer to
//! the truth, and isolated stars keep their first fit; the isolated stars, and only they, get the
//! wide window.

use super::*;
use crate::simulate::profile::{Moffat as MoffatProfile, MoffatShape};
use crate::testkit::{PEDESTAL, rng};
use rand::RngExt;
use rand_distr::{Distribution, Normal};

const FWHM: f64 = 5.0;
const CELL: usize = 48;
const N: usize = 6;

/// N x N cells, each with a star of flux 1e5 and a companion of 1e5 at 8 px in a random
/// direction, except the first row, whose stars are alone. Gaussian noise sigma 5 on the pedestal.
fn frame() -> (Image, Vec<(f64, f64, bool)>) {
    let psf = MoffatProfile::new(MoffatShape::from_fwhm(FWHM, 2.5));
    let mut r = rng(77);
    let size = N * CELL;
    let mut img = Image::filled(size, size, PEDESTAL);
    let mut truth = Vec::new();
    for cy in 0..N {
        for cx in 0..N {
            let x = (cx * CELL) as f64 + 20.0 + r.random_range(-0.5..0.5);
            let y = (cy * CELL) as f64 + 20.0 + r.random_range(-0.5..0.5);
            let a: f64 = r.random_range(0.0..std::f64::consts::TAU);
            let mut stars = vec![(x, y, cy == 0)];
            if cy > 0 {
                stars.push((x + 8.0 * a.cos(), y + 8.0 * a.sin(), false));
            }
            for &(sx, sy, alone) in &stars {
                truth.push((sx, sy, alone));
                for j in 0..size {
                    for i in 0..size {
                        let (dx, dy) = (i as f64 - sx, j as f64 - sy);
                        if dx.abs() < 24.0 && dy.abs() < 24.0 {
                            img.data[j * size + i] += 1e5 * psf.value(dx, dy);
                        }
                    }
                }
            }
        }
    }
    let noise = Normal::new(0.0, 5.0).unwrap();
    for v in img.data.iter_mut() {
        *v += noise.sample(&mut r);
    }
    (img, truth)
}

fn detections(img: &Image, truth: &[(f64, f64, bool)]) -> Vec<Detection> {
    truth
        .iter()
        .enumerate()
        .map(|(id, &(x, y, _))| crate::testkit::detection(img, id, x.round(), y.round()))
        .collect()
}

#[test]
fn subtracted_neighbours_bring_crowded_gaussian_fits_closer_to_the_truth() {
    let (img, truth) = frame();
    let dets = detections(&img, &truth);
    let sigma = FWHM / FWHM_PER_SIGMA;
    let noise = NoiseModel::synthetic(5.0);
    for m in [Method::Gauss, Method::Wgauss] {
        let params = Params {
            methods: vec![m],
            ..Default::default()
        };
        let first = run_analytic(&img, &dets, sigma, &noise, &params).unwrap();
        let mut again = first.clone();
        neighbours::refit_crowded(&img, &dets, &mut again, m, sigma, &noise, &params);
        let rms = |cs: &[Center], alone: bool| {
            let e: Vec<f64> = cs
                .iter()
                .zip(&truth)
                .filter(|(_, t)| t.2 == alone)
                .map(|(c, t)| (c.x - t.0).hypot(c.y - t.1))
                .collect();
            (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
        };
        let (before, after) = (rms(&first, false), rms(&again, false));
        eprintln!("{}: pairs {before:.4} -> {after:.4} px", m.name());
        assert!(after < 0.5 * before, "{}: {before} -> {after}", m.name());
        for (k, t) in truth.iter().enumerate() {
            // The first row's stars have no neighbour in reach: untouched, to the last digit.
            assert_eq!(t.2, again[k] == first[k], "{} star {k}", m.name());
            assert_eq!(
                again[k].flags & flags::NEIGHBOURS_SUBTRACTED != 0,
                !t.2,
                "{} star {k}",
                m.name()
            );
        }
    }
}

#[test]
fn subtracted_neighbours_bring_crowded_epsf_fits_closer_to_the_truth() {
    // The exact profile as the field (true_epsf): what is left is the neighbours' light.
    let (img, truth) = frame();
    let field = crate::psf::Constant(std::sync::Arc::new(MoffatProfile::new(
        MoffatShape::from_fwhm(FWHM, 2.5),
    )));
    let mut fit = epsf::FitParams::new(2.5 * FWHM / FWHM_PER_SIGMA);
    fit.noise = NoiseModel::synthetic(5.0);
    let candidates: Vec<epsf::Candidate> = truth
        .iter()
        .map(|t| epsf::Candidate {
            x: t.0.round(),
            y: t.1.round(),
            flags: 0,
            background: Some(PEDESTAL),
        })
        .collect();
    let stars: Vec<epsf::FitStar> = candidates.iter().map(epsf::FitStar::from).collect();
    let first = epsf::fit_all(&img, &stars, &field, &fit);
    let mut again = first.clone();
    neighbours::refit_crowded_epsf(&img, &candidates, &mut again, &field, &fit, FWHM);
    let rms = |fs: &[epsf::EpsfFit]| {
        let e: Vec<f64> = fs
            .iter()
            .zip(&truth)
            .filter(|(_, t)| !t.2)
            .map(|(f, t)| (f.x - t.0).hypot(f.y - t.1))
            .collect();
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    };
    let (before, after) = (rms(&first), rms(&again));
    eprintln!("true_epsf: pairs {before:.4} -> {after:.4} px");
    assert!(after < 0.5 * before, "{before} -> {after}");
    for (k, t) in truth.iter().enumerate() {
        assert_eq!(t.2, again[k] == first[k], "star {k}");
    }
}

#[test]
fn stars_alone_get_the_wide_window_and_pairs_the_ordinary_one() {
    // docs/method/centering.md#window: the first row's stars are 48 px from any other, the
    // pairs' 8 px, inside 3.5 + 3 sigma.
    let (img, truth) = frame();
    let dets = detections(&img, &truth);
    let sigma = FWHM / FWHM_PER_SIGMA;
    let noise = NoiseModel::synthetic(5.0);
    let fit = |isolated_radius_sigma: f64| {
        let params = Params {
            methods: vec![Method::Wgauss],
            isolated_radius_sigma,
            ..Default::default()
        };
        run_analytic(&img, &dets, sigma, &noise, &params).unwrap()
    };
    let (wide, fixed) = (fit(3.5), fit(0.0));
    for (k, t) in truth.iter().enumerate() {
        assert_eq!(wide[k].flags & flags::WIDE_WINDOW != 0, t.2, "star {k}");
        if t.2 {
            // (3.5 / 2.5)^2 = 1.96 times the pixels.
            let ratio = wide[k].npix as f64 / fixed[k].npix as f64;
            assert!((1.8..2.1).contains(&ratio), "star {k}: {ratio}");
        } else {
            assert_eq!(wide[k], fixed[k], "star {k}");
        }
    }
}
