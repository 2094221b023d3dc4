//! Detection on seeded frames with known truth.

use super::*;
use crate::center::{NoiseModel, predicted_snr};
use crate::psf::Epsf;
use crate::simulate::profile::PixelGaussian;
use crate::testkit::nearest;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, Poisson};
use rand_pcg::Pcg64;

struct Truth {
    x: f64,
    y: f64,
    flux: f64,
}

/// A frame with a sky gradient, Poisson sky and source noise, read noise 5 e- (gain 1), and stars
/// of log-uniform flux on a jittered grid (isolated, away from the edges).
fn field(
    seed: u64,
    size: usize,
    spacing: f64,
    sigma: f64,
    flux_range: (f64, f64),
) -> (Image, Vec<Truth>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let psf = PixelGaussian::new(sigma);
    let mut img = Image::filled(size, size, 0.0);
    let mut truth = Vec::new();
    let n = (size as f64 / spacing) as usize;
    for b in 0..n {
        for a in 0..n {
            let jx: f64 = rng.random_range(-0.25..0.25);
            let jy: f64 = rng.random_range(-0.25..0.25);
            let u: f64 = rng.random_range(0.0..1.0);
            let flux = flux_range.0 * (flux_range.1 / flux_range.0).powf(u);
            truth.push(Truth {
                x: (a as f64 + 0.5 + jx) * spacing,
                y: (b as f64 + 0.5 + jy) * spacing,
                flux,
            });
        }
    }
    let read = Normal::new(0.0, 5.0).unwrap();
    for j in 0..size {
        for i in 0..size {
            let sky = 200.0 + 0.05 * i as f64 + 0.03 * j as f64;
            let mut lambda = sky;
            for t in &truth {
                if (t.x - i as f64).abs() < 8.0 * sigma && (t.y - j as f64).abs() < 8.0 * sigma {
                    lambda += t.flux * psf.value(i as f64 - t.x, j as f64 - t.y);
                }
            }
            let v = Poisson::new(lambda).unwrap().sample(&mut rng) + read.sample(&mut rng);
            img.set(i, j, v);
        }
    }
    (img, truth)
}

#[test]
fn completeness_and_false_detections() {
    let sigma = 3.0 / FWHM_PER_SIGMA;
    let params = Params::default();
    let rf = params.fit_radius_sigma * sigma;
    let noise = NoiseModel {
        gain_e_per_adu: 1.0,
        read_noise_e: 5.0,
        sky_adu: None,
        quantisation_adu: 0.0,
    };
    let psf = PixelGaussian::new(sigma);
    let (mut bright, mut found, mut dets_total, mut false_dets) = (0, 0, 0, 0);
    for seed in 0..3 {
        let (img, truth) = field(40 + seed, 512, 24.0, sigma, (100.0, 1e5));
        let out = run(&img, None, &params).unwrap();
        let pos: Vec<(f64, f64)> = truth.iter().map(|t| (t.x, t.y)).collect();
        let det_pos: Vec<(f64, f64)> = out.detections.iter().map(|d| (d.x, d.y)).collect();
        for t in &truth {
            let n_pix = std::f64::consts::PI * rf * rf;
            let in_ap = t.flux * crate::simulate::profile::disc_sum(&psf, rf);
            let sky = 200.0 + 0.05 * t.x + 0.03 * t.y;
            if predicted_snr(&noise, in_ap, n_pix.round() as usize, sky) > 10.0 {
                bright += 1;
                if let Some(k) = nearest(&det_pos, t.x, t.y, 1.5) {
                    // Interior, isolated stars must come out unflagged.
                    assert_eq!(
                        out.detections[k].flags,
                        0,
                        "flags {}",
                        flags::describe(out.detections[k].flags)
                    );
                    found += 1;
                }
            }
        }
        dets_total += out.detections.len();
        false_dets += out
            .detections
            .iter()
            .filter(|d| nearest(&pos, d.x, d.y, 2.0).is_none())
            .count();
        // FWHM of the pixel-integrated Gaussian as a sampled fit sees it: sqrt(s^2 + 1/12).
        let want = FWHM_PER_SIGMA * (sigma * sigma + 1.0 / 12.0).sqrt();
        assert!(
            (out.fwhm_px / want - 1.0).abs() < 0.02,
            "FWHM {} vs {want}",
            out.fwhm_px
        );
        assert!(out.fwhm_stars >= 40);
        assert!(
            !out.background.flat,
            "a gradient of 25 ADU over the frame is not flat"
        );
    }
    let completeness = found as f64 / bright as f64;
    let false_rate = false_dets as f64 / dets_total as f64;
    eprintln!("S/N > 10: {found}/{bright} found; {false_dets}/{dets_total} false");
    assert!(bright > 300);
    assert!(completeness >= 0.99, "completeness {completeness}");
    assert!(false_rate < 0.005, "false detections {false_rate}");
}

#[test]
fn flags_saturated_edge_neighbour_blended_masked_cosmic() {
    let sigma = 1.5;
    let psf = PixelGaussian::new(sigma);
    let size = 200;
    let mut img = Image::filled(size, size, 100.0);
    let mut rng = Pcg64::seed_from_u64(3);
    let nd = Normal::new(0.0, 3.0).unwrap();
    let add = |img: &mut Image, x: f64, y: f64, f: f64| {
        for j in 0..size {
            for i in 0..size {
                let v = f * psf.value(i as f64 - x, j as f64 - y);
                if v > 1e-6 {
                    img.data[j * size + i] += v;
                }
            }
        }
    };
    add(&mut img, 50.2, 50.7, 2e6); // saturated once clipped
    add(&mut img, 2.3, 120.4, 5e4); // R_f disc leaves the frame
    add(&mut img, 100.0, 100.0, 5e4); // pair 6 px apart (resolved after smoothing): one segment, two peaks
    add(&mut img, 106.0, 100.3, 3e4);
    add(&mut img, 150.0, 150.0, 5e4); // a masked pixel 2 px from the centre
    add(&mut img, 150.0, 40.0, 5e4); // isolated reference
    // A neighbour of 2 % of the flux 14 px away: beyond the bright star's segment, inside
    // 4 R_f = 15 px (isolation_radius_rf = 4 below).
    add(&mut img, 60.0, 160.0, 5e4);
    add(&mut img, 74.0, 160.0, 1e3);
    for v in img.data.iter_mut() {
        *v = (*v + nd.sample(&mut rng)).min(65535.0);
    }
    img.mask = vec![false; size * size];
    img.mask[150 * size + 152] = true;
    img.set(152, 150, 0.0);
    img.set(30, 170, 5000.0); // hot pixel
    let params = Params {
        fwhm_px: FWHM_PER_SIGMA * sigma,
        measure_fwhm: false,
        isolation_radius_rf: 4.0,
        ..Default::default()
    };
    let out = run(&img, Some(65535.0), &params).unwrap();
    let at = |x: f64, y: f64| -> u32 {
        let d = out
            .detections
            .iter()
            .find(|d| (d.x - x).hypot(d.y - y) < 1.5)
            .unwrap_or_else(|| panic!("no detection near ({x}, {y})"));
        d.flags
    };
    assert_ne!(at(50.2, 50.7) & flags::SATURATED, 0);
    assert_ne!(at(2.3, 120.4) & flags::EDGE, 0);
    assert_ne!(at(100.0, 100.0) & flags::BLENDED, 0);
    assert_ne!(at(106.0, 100.3) & flags::BLENDED, 0);
    assert_ne!(at(150.0, 150.0) & flags::MASKED, 0);
    assert_eq!(at(150.0, 40.0), 0);
    assert_ne!(at(60.0, 160.0) & flags::NEIGHBOUR, 0);
    assert_ne!(at(74.0, 160.0) & flags::NEIGHBOUR, 0);
    assert_eq!(at(60.0, 160.0) & flags::BLENDED, 0);
    assert_ne!(at(30.0, 170.0) & flags::COSMIC, 0);
    // No star's PSF is sharp: only the hot pixel carries the cosmic flag.
    assert_eq!(
        out.detections
            .iter()
            .filter(|d| d.flags & flags::COSMIC != 0)
            .count(),
        1
    );
}

#[test]
fn deterministic_and_params_from_toml() {
    let (img, _) = field(9, 192, 24.0, 1.3, (500.0, 5e4));
    let a = run(&img, None, &Params::default()).unwrap();
    let b = run(&img, None, &Params::default()).unwrap();
    assert_eq!(a.detections, b.detections);
    assert_eq!(a.fwhm_px, b.fwhm_px);
    let p: Params = toml::from_str("fwhm_px = 4.5\nthreshold_sigma = 3.0").unwrap();
    assert_eq!((p.fwhm_px, p.threshold_sigma, p.mesh_px), (4.5, 3.0, 64));
    assert!(toml::from_str::<Params>("fwhm = 4.5").is_err());
    let bad = Params {
        fwhm_px: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        run(&img, None, &bad),
        Err(Error::InvalidParam { key: "fwhm_px", .. })
    ));
    let mut masked = img.clone();
    masked.mask = vec![true; img.data.len()];
    assert!(matches!(
        run(&masked, None, &Params::default()),
        Err(Error::NoBackground)
    ));
}

#[test]
fn tiny_and_degenerate_frames_do_not_panic() {
    for (w, h) in [(1, 1), (3, 2), (5, 40), (40, 5)] {
        let mut img = Image::filled(w, h, 100.0);
        img.set(w / 2, h / 2, 5000.0);
        let out = run(&img, Some(60000.0), &Params::default()).expect("runs");
        assert!(
            out.detections
                .iter()
                .all(|d| d.x.is_finite() && d.y.is_finite())
        );
    }
    let empty = Image {
        width: 0,
        height: 0,
        data: Vec::new(),
        mask: Vec::new(),
    };
    assert!(matches!(
        run(&empty, None, &Params::default()),
        Err(Error::EmptyImage { .. })
    ));
}

/// Photographic-plate-like frames: 10 and 14 px FWHM stars (the presets and the default
/// `fwhm_px` say 3), a third of them saturated with clipped flat tops, fluxes over three decades.
/// The estimator before issue 10 gave 7.604 px from 15 stars (-24 %) and 4.876 px from 6 stars
/// (-65 %) on these two frames: its 3.2 px window cannot hold the stars and no fit may reach
/// 3 x the expected sigma. Now the first pass rests on second moments, detection is redone with
/// their FWHM, and the G fits of the second pass give the frame's.
#[test]
fn plate_like_frames_measure_their_wide_fwhm() {
    for (fwhm, size, spacing) in [(10.0, 448, 56.0), (14.0, 512, 72.0)] {
        let sigma = fwhm / FWHM_PER_SIGMA;
        let sat = 30_000.0;
        let (mut img, truth) = field(7, size, spacing, sigma, (3e4, 3e7));
        let mut clipped = 0;
        for v in img.data.iter_mut() {
            if *v >= sat {
                *v = sat;
                clipped += 1;
            }
        }
        let n_sat = truth
            .iter()
            .filter(|t| t.flux / (2.0 * std::f64::consts::PI * sigma * sigma) > sat)
            .count();
        let out = run(&img, Some(sat), &Params::default()).unwrap();
        let want = FWHM_PER_SIGMA * (sigma * sigma + 1.0 / 12.0).sqrt();
        eprintln!(
            "plate {fwhm}: {} stars ({n_sat} saturated, {clipped} clipped px), FWHM {:.3} px from {} of {} (truth {want:.3}); {:?}",
            truth.len(),
            out.fwhm_px,
            out.fwhm_source.describe(),
            out.fwhm_stars,
            out.warnings
        );
        assert!(n_sat >= 12, "{n_sat} saturated stars");
        assert!(
            (out.fwhm_px / want - 1.0).abs() < 0.10,
            "FWHM {} vs truth {want}",
            out.fwhm_px
        );
        assert!(out.fwhm_stars >= 10, "{} stars", out.fwhm_stars);
        assert!(matches!(
            out.fwhm_source,
            FwhmSource::GaussFits | FwhmSource::Moments
        ));
        assert!(
            out.notes
                .iter()
                .any(|w| w.contains("second moments") && w.contains("detection redone")),
            "{:?}",
            out.notes
        );
    }
}

/// A frame of pure noise gives no FWHM: the configured value, said loudly, never silently.
#[test]
fn nothing_measurable_is_said() {
    let (img, _) = field(3, 128, 200.0, 1.0, (1.0, 1.0));
    let out = run(&img, None, &Params::default()).unwrap();
    assert_eq!(out.fwhm_source, FwhmSource::Unmeasured);
    assert_eq!(out.fwhm_stars, 0);
    assert_eq!(out.fwhm_px, Params::default().fwhm_px);
    assert!(
        out.warnings
            .iter()
            .any(|w| w.contains("NOTHING") || w.contains("no star")),
        "{:?}",
        out.warnings
    );
}
