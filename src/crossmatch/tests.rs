//! Synthetic skies projected through known transforms, matched with perturbed hints.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

use super::*;

const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;
const W: f64 = 2048.0;

struct Sky {
    cat: Vec<RefStar>,
    dets: Vec<Detection>,
    /// For each detection, the catalogue slice index it came from (None for spurious ones).
    truth: Vec<Option<usize>>,
}

/// A catalogue of `n_cat` stars in a 40' square about the tangent point and the detections
/// a 2048^2 frame at 0.58"/px sees through `truth` (plus a small cubic distortion), 0.03 px
/// noise, 15 % of stars lost and 5 % spurious detections.
fn sky(truth: &Similarity, n_cat: usize, seed: u64) -> Sky {
    let mut rng = Pcg64::seed_from_u64(seed);
    let half = 20.0 * 60.0 * AS;
    let cat: Vec<RefStar> = (0..n_cat)
        .map(|k| RefStar {
            xi_rad: rng.random_range(-half..half),
            eta_rad: rng.random_range(-half..half),
            // Few bright, many faint.
            mag: 12.0 + 8.0 * rng.random_range(0.0f64..1.0).powf(0.3),
            index: 1000 + k,
        })
        .collect();
    // Inverse of the truth similarity by a Newton step on the distorted map.
    let s = truth.scale_rad_per_px();
    let distort = |x: f64, y: f64| {
        let w = truth.apply(x, y);
        let xn = (x - 1023.5) / 1024.0;
        let yn = (y - 1023.5) / 1024.0;
        [
            w[0] + 1.5 * AS * xn * xn * xn,
            w[1] - 1.0 * AS * xn * yn * yn,
        ]
    };
    let mut dets = Vec::new();
    let mut tr = Vec::new();
    for (j, c) in cat.iter().enumerate() {
        // First guess from the similarity, refined twice against the distorted map.
        let (mut x, mut y) = inverse_similarity(truth, [c.xi_rad, c.eta_rad]);
        for _ in 0..3 {
            let w = distort(x, y);
            let (ex, ey) = inverse_similarity(
                truth,
                [
                    c.xi_rad - (w[0] - truth.apply(x, y)[0]),
                    c.eta_rad - (w[1] - truth.apply(x, y)[1]),
                ],
            );
            x = ex;
            y = ey;
        }
        let _ = s;
        if !(0.0..W).contains(&x) || !(0.0..W).contains(&y) || rng.random_range(0.0..1.0) < 0.15 {
            continue;
        }
        dets.push(Detection {
            x: x + 0.03 * rng.random_range(-1.7..1.7),
            y: y + 0.03 * rng.random_range(-1.7..1.7),
            // Colour scatter reorders the brightness ranking a little.
            flux: 10f64.powf(-0.4 * (c.mag + rng.random_range(-0.3..0.3))) * 1e8,
        });
        tr.push(Some(j));
    }
    let n_spurious = dets.len() / 20;
    for _ in 0..n_spurious {
        dets.push(Detection {
            x: rng.random_range(0.0..W),
            y: rng.random_range(0.0..W),
            flux: rng.random_range(10.0..2000.0),
        });
        tr.push(None);
    }
    Sky {
        cat,
        dets,
        truth: tr,
    }
}

fn inverse_similarity(s: &Similarity, w: [f64; 2]) -> (f64, f64) {
    let dw = [w[0] - s.t[0], w[1] - s.t[1]];
    let c2 = s.c[0] * s.c[0] + s.c[1] * s.c[1];
    // u = dw / c
    let u = [
        (dw[0] * s.c[0] + dw[1] * s.c[1]) / c2,
        (dw[1] * s.c[0] - dw[0] * s.c[1]) / c2,
    ];
    (s.xc_px + u[0], s.yc_px + s.parity.sign() * u[1])
}

fn frame() -> FrameGeometry {
    FrameGeometry {
        width_px: W,
        height_px: W,
    }
}

/// Every pair is a true one, and at least 97 % of the real (non-spurious) detections are matched.
/// The similarity about the centre (1023.5, 1023.5) of the 2048 px frame: scale in "/px,
/// rotation in deg, offset in arcsec.
fn centred(scale_arcsec: f64, rot_deg: f64, parity: Parity, offset_arcsec: [f64; 2]) -> Similarity {
    let [xi, eta] = offset_arcsec;
    Similarity::new(
        1023.5,
        1023.5,
        scale_arcsec * AS,
        rot_deg.to_radians(),
        parity,
        [xi * AS, eta * AS],
    )
}

/// `sky` matched under `hint` with the default parameters.
fn matched(sky: &Sky, hint: &Hint) -> MatchResult {
    run(&sky.dets, &sky.cat, &frame(), hint, &Params::default()).expect("match")
}

/// A hint of 0.58"/px at rotation 0 with the given parity.
fn unrotated_hint(parity: Parity) -> Hint {
    Hint {
        scale_arcsec_per_px: 0.58,
        rotation_deg: Some(0.0),
        parity: Some(parity),
        wcs: None,
    }
}

fn check_pairs(sky: &Sky, res: &MatchResult) {
    for p in &res.pairs {
        assert_eq!(sky.truth[p.det], Some(p.cat), "wrong pair {p:?}");
        assert_eq!(sky.cat[p.cat].index, p.ref_index);
    }
    let real = sky.truth.iter().filter(|t| t.is_some()).count();
    assert!(
        res.pairs.len() as f64 >= 0.97 * real as f64,
        "{} of {real}",
        res.pairs.len()
    );
}

#[test]
fn known_orientation_solves_through_the_hint() {
    let truth = centred(0.58, 0.6, Parity::Mirrored, [12.0, -7.0]);
    let sky = sky(&truth, 3000, 1);
    let hint = unrotated_hint(Parity::Mirrored);
    let res = matched(&sky, &hint);
    assert_eq!(res.found, Found::OffsetVote);
    check_pairs(&sky, &res);
    assert_eq!(res.parity, Parity::Mirrored);
    assert!(
        (res.scale_arcsec_per_px - 0.58).abs() < 1e-4,
        "{}",
        res.scale_arcsec_per_px
    );
    assert!(
        (res.rotation_deg - 0.6).abs() < 0.01,
        "{}",
        res.rotation_deg
    );
    assert!(
        (res.offset_xi_arcsec - 12.0).abs() < 0.05 && (res.offset_eta_arcsec + 7.0).abs() < 0.05
    );
    // 0.03 * 1.7 / sqrt(3) px noise = 17 mas per axis; the full model fits the distortion.
    assert!(
        res.model.rms_xi_mas < 25.0 && res.model.rms_eta_mas < 25.0,
        "{:?}",
        (res.model.rms_xi_mas, res.model.rms_eta_mas)
    );
    assert!(res.false_match_probability < 1e-30);
}

#[test]
fn unknown_orientation_and_parity_are_found_by_the_pattern_match() {
    for (k, (rot_deg, parity)) in [
        (37.0, Parity::Mirrored),
        (-150.0, Parity::Direct),
        (180.0, Parity::Mirrored),
    ]
    .into_iter()
    .enumerate()
    {
        let truth = centred(0.5797, rot_deg, parity, [20.0, 30.0]);
        let sky = sky(&truth, 3000, 10 + k as u64);
        let hint = Hint::scale_only(0.58 * 1.08);
        let res = matched(&sky, &hint);
        assert_eq!(res.found, Found::Pattern);
        assert!(res.pattern.expect("report").votes >= 10);
        check_pairs(&sky, &res);
        assert_eq!(res.parity, parity);
        assert!((res.scale_arcsec_per_px - 0.5797).abs() < 1e-4);
        let drot = (res.rotation_deg - rot_deg + 540.0).rem_euclid(360.0) - 180.0;
        assert!(drot.abs() < 0.01, "{} vs {rot_deg}", res.rotation_deg);
    }
}

#[test]
fn wrong_pointing_rotation_and_parity_still_solve() {
    // The frame centre is a quarter of the field (512 px = 297") from the assumed pointing,
    // the field is mirrored and rotated by 90 deg, and the hint claims direct, rotation 0.
    let truth = centred(0.58, 90.0, Parity::Mirrored, [512.0 * 0.58, -512.0 * 0.58]);
    let sky = sky(&truth, 3000, 21);
    let hint = unrotated_hint(Parity::Direct);
    let res = matched(&sky, &hint);
    assert_eq!(res.found, Found::Pattern);
    check_pairs(&sky, &res);
    assert_eq!(res.parity, Parity::Mirrored);
    assert!(
        (res.offset_xi_arcsec - 297.0).abs() < 0.5 && (res.offset_eta_arcsec + 297.0).abs() < 0.5
    );
    // With pattern = "never" the wrong hint is trusted and the frame fails with one line.
    let never = Params {
        pattern: PatternMode::Never,
        ..Params::default()
    };
    let err = run(&sky.dets, &sky.cat, &frame(), &hint, &never).unwrap_err();
    assert!(matches!(err, Error::NoMatch { .. }), "{err}");
    assert!(!err.to_string().contains('\n'));
}

#[test]
fn a_frame_without_overlap_fails_with_one_clear_line() {
    let truth = Similarity::new(1023.5, 1023.5, 0.58 * AS, 0.3, Parity::Direct, [0.0, 0.0]);
    let a = sky(&truth, 3000, 31);
    let b = sky(&truth, 3000, 32);
    // Detections of one sky against the catalogue of another: no real overlap.
    let err = run(
        &a.dets,
        &b.cat,
        &frame(),
        &Hint::scale_only(0.58),
        &Params::default(),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::NoMatch { .. }), "{msg}");
    assert!(msg.contains("no overlap") && !msg.contains('\n'), "{msg}");
    // A catalogue far from the pointing.
    let far: Vec<RefStar> = b
        .cat
        .iter()
        .map(|c| RefStar {
            xi_rad: c.xi_rad + 3.0f64.to_radians(),
            ..*c
        })
        .collect();
    let err = run(
        &a.dets,
        &far,
        &frame(),
        &Hint::scale_only(0.58),
        &Params::default(),
    )
    .unwrap_err();
    assert!(matches!(err, Error::NoCatalogue { .. }), "{err}");
}

#[test]
fn params_parse_with_defaults_and_reject_unknown_keys() {
    let p: Params = toml::from_str("radius_px = 4.0\npattern = \"always\"").expect("parse");
    assert_eq!(p.radius_px, 4.0);
    assert_eq!(p.pattern, PatternMode::Always);
    assert_eq!(p.n_brightest, 40);
    assert!(toml::from_str::<Params>("radius = 4.0").is_err());
    let bad = Params {
        plate_order: 7,
        ..Params::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("plate_order")
    );
    // Issue 15: fewer than the linear fit can place is refused, not silently raised to 9.
    let few = Params {
        min_matches: 5,
        ..Params::default()
    };
    let e = few.validate().unwrap_err().to_string();
    assert!(e.contains("min_matches = 5") && e.contains(">= 9"), "{e}");
    let nine = Params {
        min_matches: MIN_MATCHES,
        ..Params::default()
    };
    assert!(nine.validate().is_ok());
}

#[test]
fn a_header_wcs_hint_is_used_directly() {
    // Truth: mirrored (RA increasing with x, as the M67 frames), 0.58"/px, rotated 0.6 deg, the
    // frame centre 40" from the tangent point of the catalogue's projection.
    let truth = centred(0.58, 0.6, Parity::Mirrored, [40.0, 10.0]);
    let sky = sky(&truth, 3000, 41);
    let (a0, d0) = (132.8f64, 11.8f64);
    // The header WCS: CRVAL at the true frame centre, CD from the truth similarity.
    let o = truth.apply(1023.5, 1023.5);
    let ex = truth.apply(1024.5, 1023.5);
    let ey = truth.apply(1023.5, 1024.5);
    let d = 180.0 / std::f64::consts::PI;
    let (ra_c, dec_c) =
        crate::catalog::projection::deproject(o[0], o[1], a0.to_radians(), d0.to_radians());
    // Near the tangent point the CD in the frame-centre plane equals the one in the pointing plane to < 1e-6.
    let cd = [
        [(ex[0] - o[0]) * d, (ey[0] - o[0]) * d],
        [(ex[1] - o[1]) * d, (ey[1] - o[1]) * d],
    ];
    let wcs = crate::image::Wcs::tan(
        [ra_c.to_degrees(), dec_c.to_degrees()],
        [1024.5, 1024.5],
        cd,
    );
    let hint = Hint::from_wcs(&wcs, a0, d0, &frame()).expect("hint");
    assert!((hint.scale_arcsec_per_px - 0.58).abs() < 1e-4);
    let res = matched(&sky, &hint);
    assert!(
        matches!(res.found, Found::Hint | Found::OffsetVote),
        "{:?}",
        res.found
    );
    check_pairs(&sky, &res);
    assert_eq!(res.parity, Parity::Mirrored);
}
