//! Real third-party frames: metadata against their headers, WCS against astropy.

use chrono::NaiveDateTime;

use super::tests::real;
use super::*;

fn dt(s: &str) -> NaiveDateTime {
    NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f").unwrap()
}

/// (x0, y0, ra_deg, dec_deg)
type SkyPoint = (f64, f64, f64, f64);

/// Sky positions of 0-based pixels made with astropy by tests/reference/wcs_reference.py (whose
/// docstring says how): for each file, `WCS(header).all_pix2world(x, y, 0)` at the four corner
/// pixels, the centre and (0.3 nx, 0.7 ny); last, the synthetic TAN-SIP header of
/// `sip_wcs_agrees_with_astropy_and_survives_a_file`.
const ASTROPY_TSV: &str = include_str!("../../tests/reference/wcs_astropy.tsv");
const SYNTHETIC_SIP: &str = "synthetic TAN-SIP";

/// The rows of `ASTROPY_TSV` as (file, point).
fn astropy_rows() -> Vec<(&'static str, SkyPoint)> {
    ASTROPY_TSV
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let num = |k: usize| f[k].parse::<f64>().unwrap();
            (f[0], (num(1), num(2), num(3), num(4)))
        })
        .collect()
}

/// The points of `name`, checked: each within 1 mas of astropy, and the inverse recovering the
/// pixel. Returns how many and the largest difference (mas).
fn check_against_astropy(name: &str, wcs: &Wcs) -> (usize, f64) {
    let (mut n, mut worst) = (0, 0.0f64);
    for (_, (x, y, ra, dec)) in astropy_rows().into_iter().filter(|r| r.0 == name) {
        let (r, d) = wcs.pixel_to_world(x, y);
        let s = sep_mas(r, d, ra, dec);
        assert!(
            s < 1.0,
            "{name} ({x}, {y}): ({r}, {d}) vs astropy ({ra}, {dec}): {s} mas"
        );
        let (xb, yb) = wcs.world_to_pixel(ra, dec);
        assert!(
            (xb - x).hypot(yb - y) < 1e-5,
            "{name} inverse ({x}, {y}) -> ({xb}, {yb})"
        );
        n += 1;
        worst = worst.max(s);
    }
    (n, worst)
}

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
    let mut files: Vec<&str> = astropy_rows().into_iter().map(|r| r.0).collect();
    files.dedup();
    files.retain(|f| *f != SYNTHETIC_SIP);
    assert_eq!(files.len(), 9);
    let mut worst: f64 = 0.0;
    for name in files {
        let frame = read_frame(&real(name), None, &MetaOverrides::default()).unwrap();
        let wcs = frame
            .meta
            .wcs
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no WCS"));
        let (n, w) = check_against_astropy(name, wcs);
        assert_eq!(n, 6, "{name}");
        worst = worst.max(w);
    }
    eprintln!("largest WCS difference to astropy: {worst:.2e} mas");
}

#[test]
fn twomass_tiles_metadata() {
    // (file stem, UT of frame, CRVAL1, CRVAL2, CROTA2) from the headers.
    let tiles = "\
        1350080 09:22:50.09 274.998757 -16.2469759 0.007435957782\n\
        1350092 09:23:07.91 274.9987206 -15.97753146 0.007425863228\n\
        1420186 09:42:49.54 275.122932 -16.03504219 0.006973311062\n\
        1420198 09:43:07.37 275.1229661 -16.30448663 0.006982826149\n\
        1430080 09:47:11.09 275.2466385 -16.24848491 0.008780726327\n\
        1430092 09:47:28.91 275.2465956 -15.97904047 0.008768805029\n\
        1440186 09:56:47.54 275.3706089 -16.03471421 0.005219049647\n\
        1440198 09:57:05.37 275.3706345 -16.30415865 0.005226170891\n\
    ";
    assert_eq!(tiles.lines().count(), 8);
    for line in tiles.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        let (stem, ut) = (f[0], f[1]);
        let [ra0, dec0, rot] = [2, 3, 4].map(|k| f[k].parse::<f64>().unwrap());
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
    assert_eq!(check_against_astropy(SYNTHETIC_SIP, &back).0, 6);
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

/// A TESS target-pixel file has no frame image: its only image HDU is the APERTURE bitmask,
/// which is never taken for the frame unless asked for (issue 15).
#[test]
fn a_target_pixel_files_aperture_mask_is_not_the_frame() {
    let tpf = real("tess_k2_tpf_lightkurve/tess25155310-s01-first-cadences.fits.gz");
    let e = read_image(&tpf, None).unwrap_err().to_string();
    assert!(
        e.contains("no 2-D image HDU in the file but pixel masks (#2 'APERTURE'"),
        "{e}"
    );
    let (img, _) = read_image(&tpf, Some(HduSelector::Name("APERTURE".into()))).unwrap();
    assert_eq!((img.width, img.height), (11, 11));
    // The K2 stamp's image HDU (EXTNAME IMAGE) is a frame.
    let k2 = real("tess_k2_tpf_lightkurve/ktwo201907706-c01-first-cadence.fits.gz");
    let (img, _) = read_image(&k2, None).unwrap();
    assert_eq!((img.width, img.height), (15, 14));
}
