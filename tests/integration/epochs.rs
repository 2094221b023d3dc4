//! Issue 10: frames dated before 1972 in the old "DD/MM/YY" form reduce with their epoch, and
//! `[input] epoch` wins over a wrong or unreadable header date.

use std::path::{Path, PathBuf};

use astroplate::image::{Card, CardValue, read_image, write_image};

use crate::support::*;

/// One small simulated frame and its catalogue, in `dir/sim`.
fn simulate(dir: &Path) -> (PathBuf, PathBuf) {
    std::fs::write(
        dir.join("sim.toml"),
        r#"
[run]
name = "sim"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 1
width = 384
height = 384
n_stars = 60
seed = 11
"#,
    )
    .unwrap();
    let o = astroplate(dir, &["run", "sim.toml", "--out", "sim"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let find = |ext: &str| {
        glob::glob(&format!("{}/sim/**/*.{ext}", dir.display()))
            .unwrap()
            .filter_map(Result::ok)
            .find(|p| ext != "csv" || p.ends_with("catalog_gaia.csv"))
            .unwrap_or_else(|| panic!("no .{ext} written"))
    };
    (find("fits"), find("csv"))
}

/// The frame with its date cards replaced by `date` (DATE-OBS), written as `name`.
fn redate(frame: &Path, date: &str, name: &str) -> PathBuf {
    let (img, header) = read_image(frame, None).unwrap();
    let mut cards: Vec<Card> = header
        .cards()
        .iter()
        .filter(|c| !matches!(c.key.as_str(), "DATE-OBS" | "MJD-OBS" | "TIME-OBS"))
        .cloned()
        .collect();
    cards.push(Card::new("DATE-OBS", CardValue::Str(date.into()), ""));
    let out = frame.parent().unwrap().parent().unwrap().join(name);
    write_image(&out, &img, &cards).unwrap();
    out
}

/// Detect, gauss, match and an order-1 plate on `frame`, with `extra` in `[input]`.
fn reduce(
    dir: &Path,
    frame: &Path,
    catalog: &Path,
    extra: &str,
    out: &str,
) -> std::process::Output {
    std::fs::write(
        dir.join(format!("{out}.toml")),
        format!(
            r#"
[run]
name = "{out}"
on_frame_error = "fail"
[input]
frames = ["{}"]
catalog = "{}"
{extra}
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 1
[instrument]
scale_arcsec_per_px = 0.209
"#,
            frame.display(),
            catalog.display()
        ),
    )
    .unwrap();
    astroplate(dir, &["run", &format!("{out}.toml"), "--out", out])
}

/// The epochs written in the run's plates.csv.
fn plate_epochs(out: &Path) -> Vec<f64> {
    let mut r = csv::Reader::from_path(out.join("plates.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let k = h
        .iter()
        .position(|c| c.starts_with("epoch"))
        .unwrap_or_else(|| panic!("no epoch column in {h:?}"));
    r.records()
        .map(|x| x.unwrap()[k].parse().unwrap())
        .collect()
}

#[test]
fn a_frame_dated_29_11_51_reduces_with_epoch_1951_9() {
    let dir = tempfile::tempdir().unwrap();
    let (frame, catalog) = simulate(dir.path());
    let old = redate(&frame, "29/11/51", "plate51.fits");
    let o = reduce(dir.path(), &old, &catalog, "", "r51");
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("r51/run.log")).unwrap();
    // 1951-11-29T00:00 UTC + EXPTIME/2, Delta T 29.8 s: J1951.9083 (src/image/time.rs tests).
    assert!(log.contains("epoch J1951.908"), "{log}");
    // The log says where the frame FWHM comes from.
    assert!(log.contains("px from G fits of"), "{log}");
    let epochs = plate_epochs(&dir.path().join("r51"));
    assert!(!epochs.is_empty(), "no plate: {log}");
    for e in epochs {
        assert!((e - 1951.9083).abs() < 1e-3, "plate epoch {e}");
    }
}

#[test]
fn input_epoch_wins_over_a_wrong_or_unreadable_header_date() {
    let dir = tempfile::tempdir().unwrap();
    let (frame, catalog) = simulate(dir.path());
    let (_, header) = read_image(&frame, None).unwrap();
    let date = header.get_str("DATE-OBS").unwrap().to_string();
    for (bad, name) in [
        ("garbage", "garbage.fits"),
        ("1931-01-01T00:00:00", "wrong.fits"),
    ] {
        let f = redate(&frame, bad, name);
        let out = name.trim_end_matches(".fits");
        // Without the override: a one-line error naming the file, the key and its value, or
        // (the wrong year) a reduction at the wrong epoch.
        if bad == "garbage" {
            let o = reduce(dir.path(), &f, &catalog, "", &format!("{out}_plain"));
            assert_run_failure(&o, &[name, "DATE-OBS", "garbage"]);
        }
        let o = reduce(
            dir.path(),
            &f,
            &catalog,
            &format!("epoch = \"{date}\""),
            out,
        );
        assert!(o.status.success(), "{bad}: {}", stderr(&o));
        let epochs = plate_epochs(&dir.path().join(out));
        let want = plate_epochs_of_the_original(dir.path(), &frame, &catalog);
        assert!(!epochs.is_empty());
        for e in epochs {
            assert!(
                (e - want).abs() < 1e-9,
                "{bad}: epoch {e} vs the header's {want}"
            );
        }
        // A Julian year works as well.
        let o = reduce(
            dir.path(),
            &f,
            &catalog,
            "epoch = \"2016.25\"",
            &format!("{out}_j"),
        );
        assert!(o.status.success(), "{bad}: {}", stderr(&o));
        for e in plate_epochs(&dir.path().join(format!("{out}_j"))) {
            assert_eq!(e, 2016.25);
        }
    }
}

/// The epoch the untouched frame reduces with.
fn plate_epochs_of_the_original(dir: &Path, frame: &Path, catalog: &Path) -> f64 {
    let out = dir.join("orig");
    if !out.join("plates.csv").is_file() {
        let o = reduce(dir, frame, catalog, "", "orig");
        assert!(o.status.success(), "{}", stderr(&o));
    }
    plate_epochs(&out)[0]
}
