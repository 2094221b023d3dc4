//! FITS I/O acceptance tests: round trips of every BITPIX, compression, bad inputs.

use std::path::Path;

use super::*;
pub(crate) use crate::testkit::real;

/// Reading `path` fails with a message that names every one of `parts`.
fn read_fails(path: &Path, hdu: Option<HduSelector>, parts: &[&str]) {
    let msg = read_image(path, hdu).unwrap_err().to_string();
    for part in parts {
        assert!(msg.contains(part), "no '{part}' in {msg}");
    }
}

/// A 7x5 ramp with distinct values, some of them masked.
fn ramp(values: impl Fn(usize, usize) -> f64, masked: &[(usize, usize)]) -> Image {
    let (w, h) = (7, 5);
    let mut img = Image::filled(w, h, 0.0);
    for j in 0..h {
        for i in 0..w {
            img.set(i, j, values(i, j));
        }
    }
    if !masked.is_empty() {
        img.mask = vec![false; w * h];
        for &(i, j) in masked {
            img.mask[j * w + i] = true;
            img.set(i, j, 0.0);
        }
    }
    img
}

fn meta_cards() -> Vec<Card> {
    vec![
        Card::str(
            "DATE-OBS",
            "2011-02-24T12:00:00.250",
            "start of exposure, UTC",
        ),
        Card::float("EXPTIME", 120.5, "s"),
        Card::float("CRVAL1", 92.225_012_345_678_9, ""),
        Card::float("CD1_1", -5.805_555_555_555_555e-5, ""),
        Card::float("TINY", 1.0e-300, ""),
        Card::int("NCOMBINE", -7, ""),
        Card::bool("FLIPPED", true, ""),
        Card::str("OBSERVER", "O'Neil", "quote inside"),
        Card::str(
            "LONGSTR",
            "a string much longer than the sixty-eight characters that fit on one FITS card, continued",
            "",
        ),
    ]
}

fn assert_same_pixels(a: &Image, b: &Image) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    for j in 0..a.height {
        for i in 0..a.width {
            assert_eq!(a.is_masked(i, j), b.is_masked(i, j), "mask at ({i}, {j})");
            assert_eq!(
                a.get(i, j).to_bits(),
                b.get(i, j).to_bits(),
                "pixel ({i}, {j}): {} vs {}",
                a.get(i, j),
                b.get(i, j)
            );
        }
    }
}

fn assert_cards_back(header: &Header, cards: &[Card]) {
    for c in cards {
        let got = header
            .card(&c.key)
            .unwrap_or_else(|| panic!("{} missing", c.key));
        assert_eq!(got.value, c.value, "value of {}", c.key);
    }
    assert_eq!(header.cards().len(), cards.len(), "{:?}", header.cards());
}

fn round_trip(img: &Image, opts: &WriteOptions) -> (Image, Header) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame.fits");
    write_image_with(&path, img, &meta_cards(), opts).unwrap();
    let (back, header) = read_image(&path, None).unwrap();
    assert_same_pixels(img, &back);
    assert_cards_back(&header, &meta_cards());
    assert_eq!(header.bitpix(), opts.bitpix.code());
    assert_eq!(
        header.blank(),
        if opts.bitpix.is_float() {
            None
        } else {
            opts.blank
        }
    );
    if !opts.bitpix.is_float() {
        assert_eq!(header.bzero(), opts.bzero);
        assert_eq!(header.bscale(), opts.bscale);
    }
    // No temporary file is left behind.
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1);
    (back, header)
}

fn int_opts(bitpix: Bitpix, bzero: f64, bscale: f64, blank: Option<i64>) -> WriteOptions {
    WriteOptions {
        bitpix,
        bzero,
        bscale,
        blank,
        compression: None,
    }
}

#[test]
fn float32_default_writer_round_trips_with_nan_mask() {
    // Values exactly representable in f32, so the round trip must be bit-identical.
    let img = ramp(
        |i, j| (i as f64 - 3.0) * 0.25 + j as f64 * 1024.0,
        &[(2, 1), (6, 4)],
    );
    round_trip(&img, &WriteOptions::default());
}

#[test]
fn float64_round_trips() {
    let img = ramp(|i, j| (i as f64).sin() * 1e5 + j as f64 / 3.0, &[(0, 0)]);
    round_trip(
        &img,
        &WriteOptions {
            bitpix: Bitpix::F64,
            ..Default::default()
        },
    );
}

#[test]
fn uint8_with_signed_offset_and_blank_round_trips() {
    // BZERO -128 stores signed bytes; BSCALE 0.5 gives half-integer physical values.
    let img = ramp(|i, j| -64.0 + (i * 5 + j) as f64 * 0.5, &[(3, 3)]);
    round_trip(&img, &int_opts(Bitpix::U8, -128.0, 0.5, Some(255)));
}

#[test]
fn int16_unsigned_convention_round_trips() {
    let img = ramp(|i, j| (1 + i * 9000 + j * 17) as f64, &[(1, 0), (4, 2)]);
    round_trip(&img, &int_opts(Bitpix::I16, 32768.0, 1.0, Some(-32768)));
}

#[test]
fn int32_scaled_round_trips() {
    let img = ramp(
        |i, j| 1000.0 + (i as f64 - 3.0) * 1.0e6 * 2.0 + j as f64 * 2.0,
        &[(5, 1)],
    );
    round_trip(
        &img,
        &int_opts(Bitpix::I32, 1000.0, 2.0, Some(i32::MIN as i64)),
    );
}

#[test]
fn int64_round_trips() {
    let img = ramp(|i, j| (i as f64 - 3.0) * 1.0e12 + j as f64, &[(0, 4)]);
    round_trip(&img, &int_opts(Bitpix::I64, 0.0, 1.0, Some(i64::MIN)));
}

#[test]
fn int16_without_mask_or_blank_round_trips() {
    let img = ramp(|i, j| i as f64 * 3.0 - j as f64 * 100.0, &[]);
    round_trip(&img, &int_opts(Bitpix::I16, 0.0, 1.0, None));
}

#[test]
fn fpack_rice_int16_round_trips() {
    let img = ramp(|i, j| 500.0 + (i * 13 + j * 7) as f64, &[(2, 2)]);
    let mut opts = int_opts(Bitpix::I16, 32768.0, 1.0, Some(-32768));
    opts.compression = Some(Compression::Rice);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame.fits.fz");
    write_image_with(&path, &img, &meta_cards(), &opts).unwrap();
    // fpack's layout: an empty primary HDU, the image in a compressed binary-table extension.
    let bytes = std::fs::read(&path).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(
        text.contains("ZIMAGE  =                    T"),
        "not tile-compressed"
    );
    assert!(text.contains("RICE_1"));
    let (back, header) = read_image(&path, None).unwrap();
    assert_same_pixels(&img, &back);
    assert_cards_back(&header, &meta_cards());
    assert_eq!(header.bitpix(), 16);
    assert_eq!(header.bzero(), 32768.0);
}

#[test]
fn fpack_float_is_lossless_gzip() {
    let img = ramp(|i, j| (i as f64 * 0.37).exp() + j as f64 * 1e-3, &[(1, 1)]);
    let opts = WriteOptions {
        bitpix: Bitpix::F32,
        compression: Some(Compression::Rice),
        ..Default::default()
    };
    let img32 = Image {
        data: img.data.iter().map(|&v| v as f32 as f64).collect(),
        ..img
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.fits.fz");
    write_image_with(&path, &img32, &[], &opts).unwrap();
    let (back, _) = read_image(&path, Some(HduSelector::Index(1))).unwrap();
    assert_same_pixels(&img32, &back);
}

#[test]
fn writer_overwrites_and_selects_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.fits");
    write_image(&path, &Image::filled(3, 2, 1.0), &[]).unwrap();
    write_image(
        &path,
        &Image::filled(4, 3, 2.0),
        &[Card::str("EXTNAME", "SCI", "")],
    )
    .unwrap();
    let (img, h) = read_image(&path, Some(HduSelector::Name("SCI".into()))).unwrap();
    assert_eq!((img.width, img.height, img.get(3, 2)), (4, 3, 2.0));
    assert_eq!(h.get_str("EXTNAME"), Some("SCI"));
    read_fails(&path, Some(HduSelector::Name("NOPE".into())), &["NOPE"]);
    read_fails(&path, Some(HduSelector::Index(3)), &["not found"]);
}

#[test]
fn writer_refuses_what_it_cannot_store() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.fits");
    let masked = ramp(|i, _| i as f64, &[(0, 0)]);
    let e =
        write_image_with(&path, &masked, &[], &int_opts(Bitpix::I16, 0.0, 1.0, None)).unwrap_err();
    assert!(e.to_string().contains("BLANK"), "{e}");
    let big = ramp(|i, _| i as f64 * 100.0, &[]);
    let e = write_image_with(&path, &big, &[], &int_opts(Bitpix::U8, 0.0, 1.0, None)).unwrap_err();
    assert!(e.to_string().contains("does not fit BITPIX 8"), "{e}");
    let e = write_image(&path, &big, &[Card::int("NAXIS1", 3, "")]).unwrap_err();
    assert!(e.to_string().contains("NAXIS1"), "{e}");
    let gz = dir.path().join("x.fits.gz");
    let e = write_image(&gz, &big, &[]).unwrap_err();
    assert!(e.to_string().contains("gzip output"), "{e}");
    assert!(!path.exists() && !gz.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "temporary files left"
    );
}

#[test]
fn missing_file_is_named() {
    read_fails(
        Path::new("/nonexistent/dir/frame_042.fits"),
        None,
        &["frame_042.fits", "not found"],
    );
}

#[test]
fn truncated_file_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.fits");
    write_image(&path, &Image::filled(100, 100, 3.0), &meta_cards()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Cut inside the data, and inside the header.
    for cut in [bytes.len() - 5000, 1000] {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let e = read_image(&path, None).unwrap_err();
        let s = e.to_string();
        eprintln!("cut at {cut}: {s}");
        assert!(s.contains("cut.fits"), "{s}");
        assert!(
            s.contains("truncated") || s.contains("not a FITS"),
            "cut at {cut}: {s}"
        );
    }
}

#[test]
fn table_only_file_has_no_image_hdu() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("table.fits");
    {
        let _lock = fits::cfitsio_lock();
        let mut f = fitsio::FitsFile::create(&path).open().unwrap();
        let col = fitsio::tables::ColumnDescription::new("X")
            .with_type(fitsio::tables::ColumnDataType::Double)
            .create()
            .unwrap();
        let hdu = f.create_table("CAT", &[col]).unwrap();
        hdu.write_col(&mut f, "X", &[1.0f64, 2.0]).unwrap();
    }
    read_fails(&path, None, &["table.fits", "no 2-D image HDU"]);
    read_fails(&path, Some(HduSelector::Index(1)), &["is a table"]);
}

/// Many threads opening good and bad files at once: before every cfitsio call took one lock,
/// a run hung in cfitsio's own half-initialised lock, and a file's error could carry another's
/// message. A watchdog turns a hang into a failure.
#[test]
fn parallel_reads_neither_hang_nor_mix_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.fits");
    write_image(&good, &Image::filled(64, 64, 7.0), &meta_cards()).unwrap();
    let garbage = dir.path().join("garbage.fits");
    std::fs::write(&garbage, "not FITS at all\n".repeat(300)).unwrap();
    let cut = dir.path().join("cut.fits");
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() - 3000]).unwrap();
    let (done, finished) = std::sync::mpsc::channel();
    for t in 0..8 {
        let (good, garbage, cut, done) = (good.clone(), garbage.clone(), cut.clone(), done.clone());
        std::thread::spawn(move || {
            for k in 0..30 {
                let (img, _) = read_image(&good, None).unwrap();
                assert_eq!(img.get(10, 10), 7.0);
                let e = read_image(&garbage, None).unwrap_err().to_string();
                assert!(
                    e.contains("garbage.fits") && e.contains("not a FITS"),
                    "{t}/{k}: {e}"
                );
                let e = read_image(&cut, None).unwrap_err().to_string();
                assert!(
                    e.contains("cut.fits") && e.contains("truncated"),
                    "{t}/{k}: {e}"
                );
                let out = good.with_file_name(format!("w{t}.fits"));
                write_image(&out, &Image::filled(16, 16, k as f64), &[]).unwrap();
            }
            done.send(t).unwrap();
        });
    }
    for _ in 0..8 {
        finished
            .recv_timeout(std::time::Duration::from_secs(120))
            .expect("a reader thread panicked or hung");
    }
}

#[test]
fn garbage_is_not_fits() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.fits");
    std::fs::write(&path, "hello, this is not FITS\n".repeat(200)).unwrap();
    read_fails(&path, None, &["notes.fits", "not a FITS"]);
}

#[test]
fn real_files_open_gzip_fpack_and_bzero() {
    // The file opens, with this width, height and BITPIX.
    let open = |rel: &str, want: (usize, usize, i32)| {
        let (img, h) = read_image(&real(rel), None).unwrap();
        assert_eq!((img.width, img.height, h.bitpix()), want, "{rel}");
        (img, h)
    };
    let (_, h) = open(
        "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s1350080.fits.gz",
        (512, 1024, -32),
    );
    assert_eq!(h.get_str("CTYPE1"), Some("RA---SIN"));
    assert_eq!(h.get_f64("CRVAL2"), Some(-16.2469759));
    let (_, h) = open(
        "legacysurvey_decam_cutout_gaia_dr2/c4d_171113_060340_ooi_r_ls9.N6.fits",
        (280, 375, -32),
    );
    // Inherited from the primary header, and the extension's own keys.
    assert_eq!(h.get_str("DATE-OBS"), Some("2017-11-13T06:03:40.037227"));
    assert_eq!(h.get_str("EXTNAME"), Some("N6"));
    assert_eq!(h.get_f64("PV2_10"), Some(-0.0004451106481842));
    let (img, h) = open(
        "m13_amateur_5frames_astropy_data/M13_blue_0001.fits",
        (1392, 1040, 16),
    );
    assert_eq!(h.bzero(), 32768.0);
    // uint16 data: every value is an integer in [0, 65535]; the sky is about 510 ADU.
    assert!(
        img.data
            .iter()
            .all(|&v| v.fract() == 0.0 && (0.0..=65535.0).contains(&v))
    );
    let mut sorted = img.data.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!((450.0..600.0).contains(&median), "median {median}");
}

#[test]
fn a_failed_overwrite_leaves_the_old_file_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("keep.fits");
    let good = ramp(|i, j| (i + 10 * j) as f64, &[]);
    write_image(&path, &good, &meta_cards()).unwrap();
    let before = std::fs::read(&path).unwrap();
    // Fails while converting pixels, after the temporary file has been created.
    let big = ramp(|i, _| i as f64 * 100.0, &[]);
    let opts = int_opts(Bitpix::U8, 0.0, 1.0, None);
    assert!(write_image_with(&path, &big, &[], &opts).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
