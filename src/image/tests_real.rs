//! Real third-party frames: metadata against their headers, WCS against astropy.

use chrono::NaiveDateTime;

use super::tests::real;
use super::*;

fn dt(s: &str) -> NaiveDateTime {
    NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f").unwrap()
}

/// Sky positions of 0-based pixels, (x0, y0, ra_deg, dec_deg), made with astropy 8.0.3
/// (numpy 2.4.6) by tests/reference/wcs_reference.py: for each file,
/// `WCS(fits.open(path)[hdu].header).all_pix2world(x, y, 0)` with hdu 0 for the 2MASS tiles and
/// 'N6' for the DECam cutout, at the four corner pixels, the centre and (0.3 nx, 0.7 ny).
/// (x0, y0, ra_deg, dec_deg)
type SkyPoint = (f64, f64, f64, f64);

const ASTROPY: &[(&str, &[SkyPoint])] = &[
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1350080.fits.gz",
        &[
            (0.0, 0.0, 275.07275434461735, -16.389037344582967),
            (511.0, 0.0, 274.9247980900824, -16.389055779787498),
            (0.0, 1023.0, 275.0726090855775, -16.104870414010904),
            (511.0, 1023.0, 274.92486652139013, -16.104888822589842),
            (255.5, 511.5, 274.998757, -16.246975899999995),
            (153.6, 716.8, 275.02822372860595, -16.18994240247657),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1350092.fits.gz",
        &[
            (0.0, 0.0, 275.0726165305852, -16.119593141502495),
            (511.0, 0.0, 274.9248629994692, -16.119611551447896),
            (0.0, 1023.0, 275.0724733863617, -15.835426210031676),
            (511.0, 1023.0, 274.9249295244117, -15.835444593852513),
            (255.5, 511.5, 274.9987206, -15.977531459999994),
            (153.6, 716.8, 275.0281474862186, -15.920498003045939),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1420186.fits.gz",
        &[
            (0.0, 0.0, 275.196848242272, -16.177104384775543),
            (511.0, 0.0, 275.0490517622838, -16.17712167281574),
            (0.0, 1023.0, 275.19670699431504, -15.89293745240906),
            (511.0, 1023.0, 275.04912103962533, -15.892954715823716),
            (255.5, 511.5, 275.122932, -16.03504219),
            (153.6, 716.8, 275.1523677974031, -15.978008948910391),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1420198.fits.gz",
        &[
            (0.0, 0.0, 275.1969841618863, -16.446548588450153),
            (511.0, 0.0, 275.0489841413355, -16.446565900298868),
            (0.0, 1023.0, 275.19684080231275, -16.162381656969448),
            (511.0, 1023.0, 275.0490553337514, -16.16239894372162),
            (255.5, 511.5, 275.1229661, -16.30448663),
            (153.6, 716.8, 275.15244190316, -16.247453348605344),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1430080.fits.gz",
        &[
            (0.0, 0.0, 275.3206398930046, -16.390544685879103),
            (511.0, 0.0, 275.1726824928351, -16.390566455031347),
            (0.0, 1023.0, 275.3204876752999, -16.106377758663644),
            (511.0, 1023.0, 275.1727439880684, -16.10639949637206),
            (255.5, 511.5, 275.2466385, -16.248484910000002),
            (153.6, 716.8, 275.27610405998087, -16.191450748309265),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1430092.fits.gz",
        &[
            (0.0, 0.0, 275.3204955587913, -16.121100485088824),
            (511.0, 0.0, 275.1727409034651, -16.12112222441099),
            (0.0, 1023.0, 275.3203454748369, -15.836933556926663),
            (511.0, 1023.0, 275.172800511123, -15.836955265396659),
            (255.5, 511.5, 275.2465956, -15.979040470000001),
            (153.6, 716.8, 275.2760213171205, -15.922006349777481),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1440186.fits.gz",
        &[
            (0.0, 0.0, 275.44452049098174, -16.176778580069787),
            (511.0, 0.0, 275.29672425593793, -16.176791518993348),
            (0.0, 1023.0, 275.44438829825987, -15.892611643679105),
            (511.0, 1023.0, 275.2968025836315, -15.892624564172518),
            (255.5, 511.5, 275.3706089, -16.034714210000004),
            (153.6, 716.8, 275.40004646559873, -15.977681835169795),
        ],
    ),
    (
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1440198.fits.gz",
        &[
            (0.0, 0.0, 275.44464789585396, -16.446222786741302),
            (511.0, 0.0, 275.2966481249088, -16.446235743483545),
            (0.0, 1023.0, 275.44451361625477, -16.162055851174618),
            (511.0, 1023.0, 275.29672839238464, -16.1620687891342),
            (255.5, 511.5, 275.3706345, -16.304158650000005),
            (153.6, 716.8, 275.40011207538413, -16.24712623604221),
        ],
    ),
    (
        "legacysurvey_decam_cutout_gaia_dr2/c4d_171113_060340_ooi_r_ls9.N6.fits",
        &[
            (0.0, 0.0, 121.01255517940322, 5.123758727347513),
            (279.0, 0.0, 121.0125242000604, 5.103347001447903),
            (0.0, 374.0, 121.03994311174601, 5.123740923262061),
            (279.0, 374.0, 121.03991129782497, 5.103331794538054),
            (139.5, 187.0, 121.02623464985228, 5.113544763815988),
            (84.0, 262.5, 121.03176949813142, 5.117601445846357),
        ],
    ),
];

/// Angular separation in mas (haversine form, well-conditioned at small angles).
fn sep_mas(ra1: f64, de1: f64, ra2: f64, de2: f64) -> f64 {
    let (r1, d1, r2, d2) = (
        ra1.to_radians(),
        de1.to_radians(),
        ra2.to_radians(),
        de2.to_radians(),
    );
    let h = ((d2 - d1) / 2.0).sin().powi(2) + d1.cos() * d2.cos() * ((r2 - r1) / 2.0).sin().powi(2);
    2.0 * h.sqrt().asin().to_degrees() * 3.6e6
}

#[test]
fn wcs_agrees_with_astropy_to_1_mas() {
    let mut worst: f64 = 0.0;
    for (name, points) in ASTROPY {
        let frame = read_frame(&real(name), None, &MetaOverrides::default()).unwrap();
        let wcs = frame
            .meta
            .wcs
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no WCS"));
        for &(x, y, ra, dec) in points.iter() {
            let (r, d) = wcs.pixel_to_world(x, y);
            let s = sep_mas(r, d, ra, dec);
            worst = worst.max(s);
            assert!(
                s < 1.0,
                "{name} ({x}, {y}): ({r}, {d}) vs astropy ({ra}, {dec}): {s} mas"
            );
            // And back: the inverse recovers the pixel.
            let (xb, yb) = wcs.world_to_pixel(ra, dec);
            assert!(
                (xb - x).hypot(yb - y) < 1e-5,
                "{name} inverse ({x}, {y}) -> ({xb}, {yb})"
            );
        }
    }
    eprintln!("largest WCS difference to astropy: {worst:.2e} mas");
}

#[test]
fn twomass_tiles_metadata() {
    // (file stem, UT of frame, CRVAL1, CRVAL2, CROTA2) from the headers.
    let tiles: [(&str, &str, f64, f64, f64); 8] = [
        (
            "1350080",
            "09:22:50.09",
            274.998757,
            -16.2469759,
            0.007435957782,
        ),
        (
            "1350092",
            "09:23:07.91",
            274.9987206,
            -15.97753146,
            0.007425863228,
        ),
        (
            "1420186",
            "09:42:49.54",
            275.122932,
            -16.03504219,
            0.006973311062,
        ),
        (
            "1420198",
            "09:43:07.37",
            275.1229661,
            -16.30448663,
            0.006982826149,
        ),
        (
            "1430080",
            "09:47:11.09",
            275.2466385,
            -16.24848491,
            0.008780726327,
        ),
        (
            "1430092",
            "09:47:28.91",
            275.2465956,
            -15.97904047,
            0.008768805029,
        ),
        (
            "1440186",
            "09:56:47.54",
            275.3706089,
            -16.03471421,
            0.005219049647,
        ),
        (
            "1440198",
            "09:57:05.37",
            275.3706345,
            -16.30415865,
            0.005226170891,
        ),
    ];
    for (stem, ut, ra0, dec0, rot) in tiles {
        let name = format!("2mass_m17_ks_tiles_astropy_data/aK_asky_990502s{stem}.fits.gz");
        let m = read_frame(&real(&name), None, &MetaOverrides::default())
            .unwrap()
            .meta;
        assert_eq!((m.width, m.height), (512, 1024));
        // No DATE-OBS: UT_DATE = '990502' with UT; no EXPTIME, so mid = start.
        let t = dt(&format!("1999-05-02T{ut}"));
        assert_eq!(m.date_obs_utc, Some(t));
        assert_eq!(m.exptime_s, None);
        assert_eq!(m.mid_tt, Some(t + chrono::Duration::milliseconds(64_184)));
        assert_eq!(m.filter.as_deref(), Some("k"));
        assert_eq!(m.telescope, None);
        let w = m.wcs.unwrap();
        assert_eq!(w.projection, Projection::Sin);
        assert_eq!((w.crval_deg, w.crpix), ([ra0, dec0], [256.5, 512.5]));
        let c = -0.0002777777845 * rot.to_radians().cos();
        assert!((w.cd[0][0] - c).abs() < 1e-18, "{:?}", w.cd);
        assert!((m.scale_arcsec_per_px.unwrap() - 1.0).abs() < 1e-6);
        // The centre of a 512 x 1024 tile is CRPIX - 1 = (255.5, 511.5): RA/Dec = CRVAL.
        assert!((m.ra_deg.unwrap() - ra0).abs() < 1e-9 && (m.dec_deg.unwrap() - dec0).abs() < 1e-9);
    }
}

#[test]
fn decam_tpv_cutout_metadata() {
    let m = read_frame(
        &real("legacysurvey_decam_cutout_gaia_dr2/c4d_171113_060340_ooi_r_ls9.N6.fits"),
        Some(HduSelector::Name("N6".into())),
        &MetaOverrides::default(),
    )
    .unwrap()
    .meta;
    assert_eq!((m.width, m.height), (280, 375));
    assert_eq!(m.date_obs_utc, Some(dt("2017-11-13T06:03:40.037227")));
    assert_eq!(m.exptime_s, Some(45.0));
    assert_eq!(m.mid_utc, Some(dt("2017-11-13T06:04:02.537227")));
    // 2017-11: TAI - UTC = 37 s.
    assert_eq!(m.mid_tt, Some(dt("2017-11-13T06:05:11.721227")));
    let j = m.epoch_tt_jyear.unwrap();
    assert!((j - 2017.866539652).abs() < 1e-9, "{j}");
    assert_eq!(m.saturation_adu, Some(49912.809886117));
    assert_eq!(m.gain_e_per_adu, None); // only GAINA/GAINB
    assert_eq!(m.object.as_deref(), Some("DECaLS_26467_r"));
    assert_eq!(
        m.filter.as_deref(),
        Some("r DECam SDSS c0002 6415.0 1480.0")
    );
    assert_eq!(m.telescope.as_deref(), Some("CTIO 4.0-m telescope"));
    let w = m.wcs.unwrap();
    let t = w.tpv.as_ref().unwrap();
    assert_eq!((t.pv1.len(), t.pv2.len()), (11, 11));
    assert_eq!((t.pv1[1], t.pv2[10]), (1.009180333764, -0.0004451106481842));
    assert_eq!(w.crpix, [-381.2001, -9369.66700000001]);
    assert!((m.scale_arcsec_per_px.unwrap() - 0.2624).abs() < 0.001);
    // The pointing is the cutout's centre, not the telescope's RA/DEC ('08:01:17.760').
    assert!((m.ra_deg.unwrap() - 121.02623464985228).abs() < 1e-8);
}

#[test]
fn m13_frames_metadata() {
    let starts = ["04:09:39", "04:09:51", "04:10:02", "04:10:14", "04:10:26"];
    for (k, start) in starts.iter().enumerate() {
        let name = format!(
            "m13_amateur_5frames_astropy_data/M13_blue_000{}.fits",
            k + 1
        );
        let f = read_frame(&real(&name), None, &MetaOverrides::default()).unwrap();
        let m = f.meta;
        assert_eq!((m.width, m.height), (1392, 1040));
        let t = dt(&format!("2013-05-05T{start}"));
        assert_eq!(m.date_obs_utc, Some(t));
        assert_eq!(m.exptime_s, Some(5.0));
        assert_eq!(m.mid_utc, Some(t + chrono::Duration::milliseconds(2500)));
        assert_eq!(
            m.mid_tt,
            Some(t + chrono::Duration::milliseconds(2500 + 67_184))
        );
        assert_eq!(
            (m.ra_deg, m.dec_deg, &m.wcs, &m.object, &m.telescope),
            (None, None, &None, &None, &None)
        );
        assert_eq!(f.header.get_str("INSTRUME"), Some("Orion SSDSI"));
        assert_eq!(f.header.get_i64("PEDESTAL"), Some(-500));
    }
}

/// astropy 8.0.3 `WCS(header).all_pix2world(x, y, 0)` for the synthetic TAN-SIP header at the
/// end of tests/reference/wcs_reference.py (its last printed block).
const ASTROPY_SIP: &[SkyPoint] = &[
    (0.0, 0.0, 92.29010734766506, 24.275073818590634),
    (2047.0, 0.0, 92.15968085674594, 24.27551604163993),
    (0.0, 2047.0, 92.28989036347163, 24.39335664186485),
    (2047.0, 2047.0, 92.15960890982392, 24.393799037813803),
    (1023.5, 999.25, 92.225, 24.333),
    (300.7, 1800.2, 92.27091950824608, 24.379200389663),
];

#[test]
fn sip_wcs_agrees_with_astropy_and_survives_a_file() {
    let cards = vec![
        Card::str("CTYPE1", "RA---TAN-SIP", ""),
        Card::str("CTYPE2", "DEC--TAN-SIP", ""),
        Card::float("CRVAL1", 92.225, ""),
        Card::float("CRVAL2", 24.333, ""),
        Card::float("CRPIX1", 1024.5, ""),
        Card::float("CRPIX2", 1000.25, ""),
        Card::float("CD1_1", -5.8e-05, ""),
        Card::float("CD1_2", 1.2e-07, ""),
        Card::float("CD2_1", 2.1e-07, ""),
        Card::float("CD2_2", 5.79e-05, ""),
        Card::int("A_ORDER", 3, ""),
        Card::float("A_2_0", 2.0e-06, ""),
        Card::float("A_1_1", -1.0e-06, ""),
        Card::float("A_0_2", 5.0e-07, ""),
        Card::float("A_3_0", 4.0e-10, ""),
        Card::float("A_0_3", 3.0e-09, ""),
        Card::int("B_ORDER", 3, ""),
        Card::float("B_2_0", -7.0e-07, ""),
        Card::float("B_0_2", 1.5e-06, ""),
        Card::float("B_2_1", -2.0e-09, ""),
        Card::float("B_1_2", 1.0e-10, ""),
        Card::int("AP_ORDER", 3, ""),
        Card::float("AP_2_0", -2.0e-06, ""),
        Card::float("AP_1_1", 1.0e-06, ""),
        Card::float("AP_0_2", -5.0e-07, ""),
        Card::int("BP_ORDER", 3, ""),
        Card::float("BP_2_0", 7.0e-07, ""),
        Card::float("BP_0_2", -1.5e-06, ""),
    ];
    let wcs = Wcs::from_header(&Header::from_cards(cards))
        .unwrap()
        .unwrap();
    // Written with to_cards into a FITS file and read back: the same WCS, bit for bit.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plate.fits");
    write_image(&path, &Image::filled(8, 8, 0.0), &wcs.to_cards()).unwrap();
    let back = read_frame(&path, None, &MetaOverrides::default())
        .unwrap()
        .meta
        .wcs
        .unwrap();
    assert_eq!(back, wcs);
    for &(x, y, ra, dec) in ASTROPY_SIP {
        let (r, d) = back.pixel_to_world(x, y);
        let s = sep_mas(r, d, ra, dec);
        assert!(
            s < 1.0,
            "({x}, {y}): ({r}, {d}) vs astropy ({ra}, {dec}): {s} mas"
        );
        let (xb, yb) = back.world_to_pixel(ra, dec);
        assert!(
            (xb - x).hypot(yb - y) < 1e-5,
            "inverse ({x}, {y}) -> ({xb}, {yb})"
        );
    }
}

#[test]
fn frames_read_in_parallel_match_serial_reads() {
    let names: Vec<String> = (1..=5)
        .map(|k| format!("m13_amateur_5frames_astropy_data/M13_blue_000{k}.fits"))
        .collect();
    let serial: Vec<Image> = names
        .iter()
        .map(|n| read_image(&real(n), None).unwrap().0)
        .collect();
    let parallel: Vec<Image> = std::thread::scope(|s| {
        let handles: Vec<_> = names
            .iter()
            .map(|n| s.spawn(move || read_image(&real(n), None).unwrap().0))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(serial == parallel);
}

#[test]
fn a_real_header_survives_a_write() {
    let src = real("legacysurvey_decam_cutout_gaia_dr2/c4d_171113_060340_ooi_r_ls9.N6.fits");
    let (img, h) = read_image(&src, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("copy.fits");
    // Dequantized Rice pixels are doubles that float32 cannot hold: write BITPIX -64.
    let opts = WriteOptions {
        bitpix: Bitpix::F64,
        ..Default::default()
    };
    write_image_with(&path, &img, h.cards(), &opts).unwrap();
    let (img2, h2) = read_image(&path, None).unwrap();
    assert!(img == img2, "pixels differ");
    assert_eq!(h.cards().len(), h2.cards().len());
    for (a, b) in h.cards().iter().zip(h2.cards()) {
        assert_eq!((&a.key, &a.value), (&b.key, &b.value));
    }
    assert_eq!(
        h2.get_str("TIME_RECORDED"),
        Some("2017-11-13T06:04:46.304193")
    );
    let m1 =
        FrameMeta::from_header(&src, img.width, img.height, &h, &MetaOverrides::default()).unwrap();
    let m2 = read_frame(&path, None, &MetaOverrides::default())
        .unwrap()
        .meta;
    assert_eq!(FrameMeta { path: src, ..m2 }, m1);
}
