//! The astrometry path on synthetic frames with known truth (this file) and on the real
//! 72-frame M67 centroid set against Gaia DR3 (`m67_*`, one file per claim).

mod blends;
mod m67;
mod m67_failures;
mod m67_frame1;
mod m67_orders;
mod m67_products;

use super::*;
use crate::crossmatch::{Found, Similarity};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;

/// A catalogue star at J2016 without proper motion.
pub(super) fn star(source_id: i64, ra_deg: f64, dec_deg: f64, g: f64) -> CatalogStar {
    CatalogStar {
        g_mag: Some(g),
        ..CatalogStar::new(source_id, ra_deg, dec_deg, 2016.0)
    }
}

/// Detections at (x, y, flux) and the same stars as centres.
fn measured(xyf: &[(f64, f64, f64)]) -> (Vec<Detection>, Vec<Center>) {
    xyf.iter()
        .enumerate()
        .map(|(i, &(x, y, flux))| {
            (
                Detection { x, y, flux },
                Center {
                    x,
                    y,
                    flux,
                    ..Center::unmeasured(i, 0)
                },
            )
        })
        .unzip()
}

fn frame_2048(pointing_deg: (f64, f64), scale: f64) -> FrameInfo<'static> {
    FrameInfo {
        width_px: 2048.0,
        height_px: 2048.0,
        epoch_jyear: Some(2016.0),
        pointing_rad: Some((pointing_deg.0.to_radians(), pointing_deg.1.to_radians())),
        scale_arcsec_per_px: Some(scale),
        orientation: None,
        wcs: None,
        fwhm_px: None,
    }
}

/// A sky about (100, +30) deg seen by a 2048^2 frame at 0.5"/px, rotated 10 deg, whose
/// centroids are biased along x by `bias_px_per_mag` x (G - 15), as wG is for an
/// asymmetric PSF, with 0.01 px noise. Flux = 10^(-0.4 (G - 25)).
fn biased_frame(bias_px_per_mag: f64) -> (Vec<(f64, f64, f64)>, Vec<CatalogStar>) {
    let mut rng = Pcg64::seed_from_u64(77);
    let (a0, d0) = (100f64.to_radians(), 30f64.to_radians());
    let sim = Similarity::new(
        1023.5,
        1023.5,
        0.5 * AS,
        10f64.to_radians(),
        Parity::Direct,
        [0.0, 0.0],
    );
    let mut sky = Vec::new();
    let mut dets = Vec::new();
    for k in 0..1500 {
        let (xi, eta) = (
            rng.random_range(-900.0..900.0) * AS,
            rng.random_range(-900.0..900.0) * AS,
        );
        let (ra, dec) = deproject(xi, eta, a0, d0);
        let g = rng.random_range(12.0..18.0);
        sky.push(star(k, ra.to_degrees(), dec.to_degrees(), g));
        // Invert the similarity: u = (w - t) / c.
        let c2 = sim.c[0] * sim.c[0] + sim.c[1] * sim.c[1];
        let u = [
            (xi * sim.c[0] + eta * sim.c[1]) / c2,
            (eta * sim.c[0] - xi * sim.c[1]) / c2,
        ];
        let (x, y) = (1023.5 + u[0], 1023.5 + u[1]);
        if !(0.0..2048.0).contains(&x) || !(0.0..2048.0).contains(&y) {
            continue;
        }
        let nx = rng.random_range(-0.017..0.017);
        let ny = rng.random_range(-0.017..0.017);
        dets.push((
            x + bias_px_per_mag * (g - 15.0) + nx,
            y + ny,
            10f64.powf(-0.4 * (g - 25.0)),
        ));
    }
    (dets, sky)
}

#[test]
fn the_magnitude_term_absorbs_a_brightness_dependent_bias() {
    let (xyf, sky) = biased_frame(0.02);
    let (dets, centers) = measured(&xyf);
    let frame = frame_2048((100.0, 30.0), 0.5);
    let run = |p: &plate::Params| {
        let s = solve_frame(
            &frame,
            &dets,
            &[&centers],
            &sky,
            &crossmatch::Params::default(),
            p,
        )
        .expect("solve");
        // Every star's position comes from the magnitude the plate was fitted on.
        let pl = &s.plates[0];
        for f in &pl.fitted {
            let (ra, dec) = pl.sky_deg[f.star];
            assert!(
                ((ra - f.ra_deg) * 3.6e6).abs() < 1e-6 && ((dec - f.dec_deg) * 3.6e6).abs() < 1e-6,
                "{:?}: star {} at ({ra}, {dec}), fitted at ({}, {})",
                p.magnitude_source,
                f.star,
                f.ra_deg,
                f.dec_deg
            );
        }
        pl.solution.clone()
    };
    let plain = run(&plate::Params::default());
    for source in [MagnitudeSource::Instrumental, MagnitudeSource::GaiaG] {
        let s = run(&plate::Params {
            magnitude_term: true,
            magnitude_source: source,
            ..plate::Params::default()
        });
        assert_eq!(s.n_constants(), 32);
        let nt = s.xi_coeffs_rad.len() - 1;
        // 0.02 px/mag at 0.5"/px = 10 mas/mag along the pixel x axis, rotated by 10 deg; the
        // term corrects the bias, so it points the other way.
        let am = s.xi_coeffs_rad[nt] * plate::MAS_PER_RAD;
        let bm = s.eta_coeffs_rad[nt] * plate::MAS_PER_RAD;
        assert!((am.hypot(bm) - 10.0).abs() < 0.3, "{source:?}: {am} {bm}");
        assert!(
            ((-bm).atan2(-am).to_degrees() - 10.0).abs() < 2.0,
            "{source:?}: {am} {bm}"
        );
        // The noise alone: 0.017/sqrt(3) px = 4.9 mas per axis.
        assert!(
            s.rms_xi_mas < 5.5 && s.rms_eta_mas < 5.5,
            "{source:?}: {} {}",
            s.rms_xi_mas,
            s.rms_eta_mas
        );
    }
    // Without the term the bias stays in the residuals: 10 cos 10 deg x std(G) (1.73) ~ 17 mas.
    assert!(plain.rms_xi_mas > 14.0, "{}", plain.rms_xi_mas);
}

/// `n` stars uniform over a 2048^2 frame, G uniform in [12, 18), placed on the sky by `wcs`:
/// their catalogue entries (ids 0..n) and their (x, y, flux) on the frame.
fn stars_through(wcs: &Wcs, n: i64, rng: &mut Pcg64) -> (Vec<CatalogStar>, Vec<(f64, f64, f64)>) {
    let mut xyf = Vec::new();
    let mut sky = Vec::new();
    for id in 0..n {
        let (x, y) = (rng.random_range(0.0..2048.0), rng.random_range(0.0..2048.0));
        let g = rng.random_range(12.0..18.0);
        let (ra, dec) = wcs.pixel_to_world(x, y);
        sky.push(star(id, ra, dec, g));
        xyf.push((x, y, 10f64.powf(-0.4 * (g - 25.0))));
    }
    (sky, xyf)
}

/// A header WCS with strong SIP distortion (20 px at the corners), rotated 37 deg: the hint's
/// linear part, taken over +-100 px about the centre, starts the match without the pattern
/// match, and the plate recovers every star.
#[test]
fn a_distorted_header_wcs_starts_the_match() {
    let mut rng = Pcg64::seed_from_u64(5);
    let (c, s) = (37f64.to_radians().cos(), 37f64.to_radians().sin());
    let k = 0.5 / 3600.0;
    let mut sip_a = vec![vec![0.0; 3]; 3];
    let mut sip_b = vec![vec![0.0; 3]; 3];
    sip_a[2][0] = 1.0e-5;
    sip_a[1][1] = -0.6e-5;
    sip_b[0][2] = 0.8e-5;
    sip_b[2][0] = 0.5e-5;
    let mut wcs = Wcs::tan(
        [150.0, -20.0],
        [1024.5, 1024.5],
        [[-k * c, k * s], [k * s, k * c]],
    );
    wcs.sip = Some(crate::image::Sip {
        a_order: 2,
        a: sip_a,
        b: sip_b,
        ap_order: 0,
        ap: Vec::new(),
        bp: Vec::new(),
    });
    let (sky, xyf) = stars_through(&wcs, 600, &mut rng);
    let (dets, centers) = measured(&xyf);
    let frame = FrameInfo {
        wcs: Some(&wcs),
        ..frame_2048((150.0, -20.0), 0.5)
    };
    let stars = Stars {
        detected: &dets,
        reference: &centers,
    };
    let params = crossmatch::Params {
        pattern: crossmatch::PatternMode::Never,
        ..crossmatch::Params::default()
    };
    let m = match_frame(&frame, &stars, &sky, &params).expect("match");
    assert!(
        matches!(m.matching.found, Found::Hint | Found::OffsetVote),
        "{:?}",
        m.matching.found
    );
    assert!(m.pairs.len() >= 590, "{} pairs", m.pairs.len());
    assert!(m.star_pairs().all(|(s, k)| s == k));
    let p = m.plate(&centers, &plate::Params::default()).expect("plate");
    assert!(p.solution.rms_xi_mas < 1.0 && p.solution.rms_eta_mas < 1.0);
}

/// The reference-star window: with `ref_mag_min`/`ref_mag_max` only catalogue stars of G inside
/// it enter the plate (and `astrometry.csv`); a flagged centre never does; with the centres'
/// errors and the catalogue's, each fitted star has finite position errors.
#[test]
fn reference_stars_are_the_usable_matches_inside_the_magnitude_window() {
    let mut rng = Pcg64::seed_from_u64(12);
    let k = 0.5 / 3600.0;
    let wcs = Wcs::tan([150.0, -20.0], [1024.5, 1024.5], [[-k, 0.0], [0.0, k]]);
    let (mut sky, xyf) = stars_through(&wcs, 400, &mut rng);
    for s in sky.iter_mut() {
        (s.ra_error_mas, s.dec_error_mas) = (Some(0.1), Some(0.1));
    }
    let (dets, mut centers) = measured(&xyf);
    for c in centers.iter_mut() {
        (c.x_err, c.y_err) = (0.01, 0.01);
    }
    centers[3].flags |= flags::SATURATED;
    let frame = FrameInfo {
        wcs: Some(&wcs),
        ..frame_2048((150.0, -20.0), 0.5)
    };
    let stars = Stars {
        detected: &dets,
        reference: &centers,
    };
    let m = match_frame(&frame, &stars, &sky, &crossmatch::Params::default()).expect("match");
    let window = plate::Params {
        ref_mag_min: Some(13.0),
        ref_mag_max: Some(16.5),
        ..plate::Params::default()
    };
    let p = m.plate(&centers, &window).expect("plate");
    let in_window = m
        .pairs
        .iter()
        .filter(|q| q.star != 3)
        .filter(|q| (13.0..=16.5).contains(&sky[q.catalog_index].g_mag.unwrap()))
        .count();
    assert_eq!(p.fitted.len(), in_window);
    assert!(
        p.fitted.len() > 150 && p.fitted.len() < 300,
        "{}",
        p.fitted.len()
    );
    for f in &p.fitted {
        let g = sky[f.catalog_index].g_mag.unwrap();
        assert!((13.0..=16.5).contains(&g) && f.star != 3, "{g} {}", f.star);
        // 0.01 px at 0.5"/px is 5 mas: the errors are at least that, and finite.
        assert!(
            f.ra_err_mas >= 5.0 && f.ra_err_mas < 10.0,
            "{}",
            f.ra_err_mas
        );
        assert!(
            f.dec_err_mas >= 5.0 && f.dec_err_mas < 10.0,
            "{}",
            f.dec_err_mas
        );
    }
    // Every star still gets a position through the plate.
    assert!(p.sky_deg.iter().filter(|s| s.0.is_finite()).count() >= 390);
    // A window no star is in leaves too few for any plate.
    let empty = plate::Params {
        ref_mag_min: Some(19.0),
        ..plate::Params::default()
    };
    assert!(matches!(
        m.plate(&centers, &empty),
        Err(Error::Plate(plate::Error::TooFewStars { n_stars: 0, .. }))
    ));
}
