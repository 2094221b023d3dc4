use std::path::Path;

use crate::support::*;

#[test]
fn missing_pipeline_file_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let o = astroplate(dir.path(), &["run", "nope.toml"]);
    assert_one_line_failure(&o, &["nope.toml", "cannot read"]);
}

/// A pipeline that detects and centres the given frames, failing the run on a bad frame.
fn detect_pipeline(dir: &Path, frame: &str) -> std::process::Output {
    std::fs::write(
        dir.join("p.toml"),
        format!(
            "[run]\non_frame_error = \"fail\"\n[input]\nframes = [\"{frame}\"]\n[[stage]]\nstage = \"detect\"\n[output]\ndir = \"out\"\n"
        ),
    )
    .unwrap();
    // Rerun into the same folder on purpose: the earlier run's products are replaced.
    astroplate(dir, &["run", "p.toml", "--force"])
}

#[test]
fn frame_glob_that_matches_nothing_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let o = detect_pipeline(dir.path(), "missing*.fits");
    assert_one_line_failure(&o, &["p.toml", "missing*.fits", "matches no file"]);
}

#[test]
fn truncated_fits_is_one_line_naming_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = vec![b' '; 2880];
    bytes[..30].copy_from_slice(b"SIMPLE  =                    T");
    std::fs::write(dir.path().join("cut.fits"), &bytes[..1000]).unwrap();
    let o = detect_pipeline(dir.path(), "cut.fits");
    assert_run_failure(&o, &["cut.fits", "read"]);
}

#[test]
fn a_failed_frame_prints_its_whole_cause_on_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = vec![b' '; 2880];
    bytes[..30].copy_from_slice(b"SIMPLE  =                    T");
    std::fs::write(dir.path().join("cut.fits"), &bytes[..1000]).unwrap();
    let o = detect_pipeline(dir.path(), "cut.fits");
    // The frame, the stage, then the image module's error with cfitsio's reason.
    let cause = "frame cut.fits: stage `read`: cut.fits: ";
    assert_run_failure(&o, &[cause, "truncated or corrupt FITS file (opening: "]);
    let log = std::fs::read_to_string(dir.path().join("out/run.log")).unwrap();
    let failed = log
        .lines()
        .find(|l| l.starts_with("warning: failed: "))
        .unwrap();
    assert!(
        failed.contains(cause) && failed.contains("truncated"),
        "{log}"
    );
}

#[test]
fn not_a_fits_file_is_one_line_naming_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("text.fits"), "hello").unwrap();
    let o = detect_pipeline(dir.path(), "text.fits");
    assert_run_failure(&o, &["text.fits"]);
}

#[test]
fn unparseable_date_is_one_line_naming_file_and_key() {
    use astroplate::image::{Card, Image, write_image};
    let dir = tempfile::tempdir().unwrap();
    let img = Image::filled(64, 64, 100.0);
    write_image(
        &dir.path().join("d.fits"),
        &img,
        &[Card::str("DATE-OBS", "yesterday", "")],
    )
    .unwrap();
    let o = detect_pipeline(dir.path(), "d.fits");
    assert_run_failure(&o, &["d.fits", "DATE-OBS", "yesterday"]);
}

#[test]
fn input_files_are_not_modified() {
    use astroplate::image::{Image, write_image};
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("flat.fits");
    write_image(&f, &Image::filled(128, 128, 1000.0), &[]).unwrap();
    let before = std::fs::read(&f).unwrap();
    let _ = detect_pipeline(dir.path(), "flat.fits");
    assert_eq!(before, std::fs::read(&f).unwrap());
}

/// Issue 15's crash inputs: (stage table lines, the key the one line names). Each once aborted
/// on memory, panicked or ran without end; now `check` and `run` refuse it before any frame.
const CRASHES: &[(&str, &str, &str)] = &[
    ("detect", "mesh_px = 100000", "mesh_px"),
    ("detect", "mesh_filter = 100001", "mesh_filter"),
    (
        "detect",
        "mesh_filter = 18446744073709551615",
        "mesh_filter",
    ),
    ("center", "[stage.epsf]\novs = 1000000000", "epsf.ovs"),
    (
        "center",
        "[stage.epsf]\novs = 18446744073709551615",
        "epsf.ovs",
    ),
    ("center", "[stage.epsf]\novs = 1000", "epsf.ovs"),
    (
        "center",
        "[stage.epsf]\nfit_radius_sigma = 1e12",
        "epsf.fit_radius_sigma",
    ),
    ("match", "n_brightest = 18446744073709551615", "n_brightest"),
    ("center", "fit_radius_sigma = 1e12", "fit_radius_sigma"),
    ("center", "max_iter = 1000000000", "max_iter"),
    ("center", "max_rebuilds = 1000000000", "max_rebuilds"),
    // Of the same kind: the offset vote's bin count overflows.
    ("match", "offset_bin_px = 1e-300", "offset_bin_px"),
];

/// detect, center and match with `lines` in the table of `stage`.
fn crash_pipeline(dir: &Path, stage: &str, lines: &str) {
    std::fs::write(dir.join("c.csv"), "").unwrap();
    let mut text = String::from("[input]\nframes = [\"f.fits\"]\ncatalog = \"c.csv\"\n");
    for s in ["detect", "center", "match"] {
        text.push_str(&format!("[[stage]]\nstage = \"{s}\"\n"));
        if s == stage {
            text.push_str(lines);
            text.push('\n');
        }
    }
    text.push_str("[output]\ndir = \"out\"\n");
    std::fs::write(dir.join("p.toml"), text).unwrap();
}

#[test]
fn crash_parameters_are_refused_by_check_and_run_naming_stage_and_key() {
    for (stage, lines, key) in CRASHES {
        let dir = tempfile::tempdir().unwrap();
        crash_pipeline(dir.path(), stage, lines);
        let stage_part = format!("stage `{stage}`");
        for cmd in [&["check", "p.toml"][..], &["run", "p.toml"][..]] {
            let o = astroplate(dir.path(), cmd);
            assert_one_line_failure(&o, &["p.toml", &stage_part, key, "must lie in"]);
        }
        assert!(!dir.path().join("out").exists(), "{lines}: run started");
    }
}

#[test]
fn threads_beyond_the_cores_are_capped_with_a_log_line() {
    use astroplate::image::{Image, write_image};
    let dir = tempfile::tempdir().unwrap();
    write_image(
        &dir.path().join("f.fits"),
        &Image::filled(64, 64, 100.0),
        &[],
    )
    .unwrap();
    std::fs::write(
        dir.path().join("p.toml"),
        "[input]\nframes = [\"f.fits\"]\n[[stage]]\nstage = \"detect\"\n[output]\ndir = \"out\"\n",
    )
    .unwrap();
    let o = astroplate(dir.path(), &["run", "p.toml", "--threads", "100000"]);
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("out/run.log")).unwrap();
    assert!(log.contains("threads: 100000 asked, "), "{log}");
}

/// A pipeline that simulates one small frame and matches it to `catalog.csv` of `dir`.
fn match_pipeline(dir: &Path, catalog: &str, extra: &str) -> std::process::Output {
    std::fs::write(dir.join("catalog.csv"), catalog).unwrap();
    std::fs::write(
        dir.join("p.toml"),
        format!("{extra}[input]\ncatalog = \"catalog.csv\"\n\
         [[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 1\nwidth = 200\nheight = 200\nn_stars = 20\n\
         [[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\"]\n\
         [[stage]]\nstage = \"match\"\n[output]\ndir = \"out\"\n"),
    )
    .unwrap();
    // Rerun into the same folder on purpose: the earlier run's products are replaced.
    astroplate(dir, &["run", "p.toml", "--force"])
}

const CATALOG_HEAD: &str = "source_id,ref_epoch,ra,dec,pmra,pmdec,phot_g_mean_mag\n";

#[test]
fn catalogue_stars_without_proper_motion_are_counted() {
    // Without proper-motion columns the default selection (5/6-parameter solutions) keeps no
    // star: one line says why and how to keep them (issue 15, "Quietly wrong").
    let dir = tempfile::tempdir().unwrap();
    let no_pm = "source_id,ref_epoch,ra,dec,phot_g_mean_mag\n1,2016.0,92.2,24.3,15.0\n\
                 2,2016.0,92.21,24.3,15.0\n";
    let o = match_pipeline(dir.path(), no_pm, "");
    assert_run_failure(
        &o,
        &[
            "catalog.csv",
            "no star passes the selection (of 2 rows: 2 without a 5/6-parameter solution left out)",
            "five_or_six_param_only = false",
        ],
    );
    // Kept, they are used at their catalogue position, and a warning counts them.
    let o = match_pipeline(
        dir.path(),
        no_pm,
        "[catalog]\nfive_or_six_param_only = false\n",
    );
    // The match itself fails alone (these stars are not on the frame); the run goes on.
    assert!(o.status.success(), "{}", stderr(&o));
    let want = "catalog.csv: 2 of 2 stars have no proper motion";
    assert!(stderr(&o).contains(want), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("out/run.log")).unwrap();
    assert!(log.contains(want), "{log}");
    // Rows whose motion is empty are left out by the default selection, and the log says so.
    let o = match_pipeline(
        dir.path(),
        &format!(
            "{CATALOG_HEAD}1,2016.0,92.2,24.3,1.0,2.0,15.0\n2,2016.0,92.21,24.3,,,15.0\n\
             3,2016.0,92.22,24.3,,,15.0\n"
        ),
        "",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("out/run.log")).unwrap();
    assert!(
        log.contains(
            "catalog.csv: 1 stars (of 3 rows: 2 without a 5/6-parameter solution left out)"
        ),
        "{log}"
    );
}

#[test]
fn a_catalogue_with_a_repeated_source_id_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let o = match_pipeline(
        dir.path(),
        &format!(
            "{CATALOG_HEAD}7,2016.0,92.2,24.3,1.0,2.0,15.0\n8,2016.0,92.21,24.3,1.0,2.0,15.0\n\
             7,2016.0,92.22,24.3,1.0,2.0,15.0\n"
        ),
        "",
    );
    assert_run_failure(
        &o,
        &[
            "catalog.csv",
            "source_id 7 is given twice (stars 1 and 3 of those the selection kept",
        ],
    );
}

/// Issue 15, lost or mixed work: two frames of one file name in two folders keep their own
/// names (and so their own `frames/<name>/` products), and a rerun whose glob reaches into the output folder does not read it back.
#[test]
fn same_named_frames_keep_their_own_products_and_the_output_folder_is_not_read_back() {
    use astroplate::image::{Image, write_image};
    let dir = tempfile::tempdir().unwrap();
    for (night, level) in [("n1", 1000.0), ("n2", 2000.0)] {
        std::fs::create_dir(dir.path().join(night)).unwrap();
        let f = dir.path().join(night).join("f001.fits");
        write_image(&f, &Image::filled(64, 64, level), &[]).unwrap();
    }
    let o = detect_pipeline(dir.path(), "**/*.fits");
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out");
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(
        log.contains("n1/f001.fits: ") && log.contains("n2/f001.fits: "),
        "{log}"
    );
    // A plate header among the products: the same glob now reaches it, and leaves it out; a
    // frame kept in the output folder itself is still read.
    let product = out.join("frames/n1/f001.fits/gauss.wcs.fits");
    std::fs::create_dir_all(product.parent().unwrap()).unwrap();
    write_image(&product, &Image::filled(1, 1, 0.0), &[]).unwrap();
    write_image(&out.join("kept.fits"), &Image::filled(64, 64, 5.0), &[]).unwrap();
    let o = detect_pipeline(dir.path(), "**/*.fits");
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(
        log.contains("1 matching files left out: products of an earlier run")
            && !log.contains("gauss.wcs.fits: ")
            && log.contains("kept.fits: read"),
        "{log}"
    );
}
