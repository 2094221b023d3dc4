//! Catalogue blends (docs/method/plate.md#catalogue-blends): a catalogue star without a
//! detection of its own, near a matched star, predicts the shift of that star's centre, which
//! enters its errors and sets `flags::CATALOGUE_BLEND`.

use super::*;

/// 400 stars through a rotated 0.5"/px TAN frame; stars 0-9 get an undetected catalogue
/// neighbour 1 mag fainter at 2.5 px, each in another direction; star 10 a detected one.
#[test]
fn an_undetected_catalogue_neighbour_predicts_the_shift_and_widens_the_errors() {
    let mut rng = Pcg64::seed_from_u64(31);
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let k = 0.5 / 3600.0;
    let wcs = Wcs::tan(
        [150.0, -20.0],
        [1024.5, 1024.5],
        [[-k * c, k * s], [k * s, k * c]],
    );
    let (mut sky, xyf) = stars_through(&wcs, 400, &mut rng);
    let offsets: Vec<[f64; 2]> = (0..10)
        .map(|i| {
            let a = f64::from(i) * 0.6;
            [2.5 * a.cos(), 2.5 * a.sin()]
        })
        .collect();
    for (i, d) in offsets.iter().enumerate() {
        let (x, y, _) = xyf[i];
        let (ra, dec) = wcs.pixel_to_world(x + d[0], y + d[1]);
        let g = sky[i].g_mag.unwrap() + 1.0;
        sky.push(star(1000 + i as i64, ra, dec, g));
    }
    // Star 10's neighbour, 6 px away, was detected (1.5 px off its catalogue place, too far to
    // be matched): the centering stage modelled it, so it predicts no shift.
    let (x10, y10, f10) = xyf[10];
    let (ra, dec) = wcs.pixel_to_world(x10 + 6.0, y10);
    sky.push(star(2000, ra, dec, sky[10].g_mag.unwrap() + 1.0));
    let mut xyf = xyf;
    xyf.push((x10 + 7.5, y10, f10 * 10f64.powf(-0.4)));
    let (dets, mut centers) = measured(&xyf);
    for c in centers.iter_mut() {
        (c.x_err, c.y_err) = (0.01, 0.01);
    }
    let fwhm_px = 4.0;
    let frame = FrameInfo {
        wcs: Some(&wcs),
        fwhm_px: Some(fwhm_px),
        ..frame_2048((150.0, -20.0), 0.5)
    };
    let stars = Stars {
        detected: &dets,
        reference: &centers,
    };
    let m = match_frame(&frame, &stars, &sky, &crossmatch::Params::default()).expect("match");
    // q e d / (1 + q e): q = 10^-0.4, e = exp(-d^2 / (4 sigma^2)).
    let sigma = fwhm_px / crate::psf::FWHM_PER_SIGMA;
    let qe = 10f64.powf(-0.4) * (-2.5f64 * 2.5 / (4.0 * sigma * sigma)).exp();
    let want = qe * 2.5 / (1.0 + qe);
    let mut seen = 0;
    for p in &m.pairs {
        if p.star < 10 {
            let d = offsets[p.star];
            let got = p.blend_px;
            assert!(
                (got[0] - want * d[0] / 2.5).abs() < 0.01 * want
                    && (got[1] - want * d[1] / 2.5).abs() < 0.01 * want,
                "star {}: {got:?}, want {want:.4} px along {d:?}",
                p.star
            );
            seen += 1;
        } else {
            assert_eq!(p.blend_px, [0.0; 2], "star {}", p.star);
        }
    }
    assert_eq!(seen, 10, "the blended stars are matched");
    assert!(m.pairs.iter().any(|p| p.star == 10), "star 10 is matched");
    assert!(
        m.pairs.iter().all(|p| p.star != 400),
        "the neighbour's own detection is not matched"
    );
    let on = m.plate(&centers, &plate::Params::default()).expect("plate");
    let off = m
        .plate(
            &centers,
            &plate::Params {
                catalogue_blends: false,
                ..plate::Params::default()
            },
        )
        .expect("plate");
    for (a, b) in on.fitted.iter().zip(&off.fitted) {
        assert_eq!(a.star, b.star);
        assert_eq!(b.flags, 0);
        let err = a.ra_err_mas.hypot(a.dec_err_mas);
        if a.star < 10 {
            assert_eq!(a.flags, flags::CATALOGUE_BLEND, "star {}", a.star);
            // The shift, 0.5"/px, shared between the axes; 0.01 px is 5 mas on each.
            let shift_mas = want * 500.0;
            assert!(
                (err / (shift_mas.powi(2) + 50.0).sqrt() - 1.0).abs() < 0.05,
                "star {}: errors {:.2}, {:.2} mas for a {shift_mas:.1} mas shift",
                a.star,
                a.ra_err_mas,
                a.dec_err_mas
            );
        } else {
            assert_eq!(a.flags, 0);
            assert!(err < 10.0, "star {}: {err} mas", a.star);
        }
    }
}
