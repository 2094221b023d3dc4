//! Issue 14: `astroplate advise` on frames it did not make, its CSV and its refusals.

use std::path::Path;

use crate::support::*;

const COLUMNS: &str = "frame,method,window_sigma,weights,predicted_std_px_gauss,\
predicted_std_px_wgauss,predicted_std_px_moffat,predicted_std_px_epsf,fwhm_px,beta,sigma_bg_adu,\
stars,snr_p10,snr_p50,snr_p90,sampling_stars,stars_per_phase,ellipticity,note";

/// One simulated 1-m-like frame of 120 stars in `dir/sim`.
fn simulate(dir: &Path) {
    std::fs::write(
        dir.join("sim.toml"),
        "[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 1\nwidth = 512\n\
         height = 512\nn_stars = 120\nseed = 5\n",
    )
    .unwrap();
    let o = astroplate(dir, &["simulate", "sim.toml", "--out", "sim"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The CSV has its documented columns and one row; the choice is the setting of least
/// predicted error, and the table names the frame.
#[test]
fn advise_writes_one_row_per_frame_with_the_least_predicted_error_chosen() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path());
    let o = astroplate(
        dir.path(),
        &["advise", "sim/m35_001.fits", "--out", "advice.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("m35_001.fits"), "{table}");
    let text = std::fs::read_to_string(dir.path().join("advice.csv")).unwrap();
    assert_eq!(text.lines().next(), Some(COLUMNS));
    let rows = read_csv(&dir.path().join("advice.csv"));
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    let method = r["method"].as_str();
    let std = |m: &str| r[&format!("predicted_std_px_{m}")].parse::<f64>().ok();
    let chosen = std(method).expect("the choice has a prediction");
    for m in ["gauss", "wgauss", "moffat", "epsf"] {
        if let Some(s) = std(m) {
            assert!(s >= chosen && s < 1.0, "{m}: {s} vs {method} {chosen}");
        }
    }
    assert!(r["stars"].parse::<usize>().unwrap() >= 50, "{r:?}");
    let fwhm: f64 = r["fwhm_px"].parse().unwrap();
    assert!(fwhm > 2.0 && fwhm < 10.0, "{fwhm}");
}

/// A file that is not a FITS frame, and a pipeline file that does not parse: one line each,
/// naming the file, and no CSV.
#[test]
fn advise_refuses_bad_input_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("not.fits"), "not a frame").unwrap();
    let o = astroplate(dir.path(), &["advise", "not.fits", "--out", "a.csv"]);
    assert_one_line_failure(&o, &["not.fits", "read"]);
    assert!(!dir.path().join("a.csv").exists());
    std::fs::write(
        dir.path().join("bad.toml"),
        "[[stage]]\nstage = \"detect\"\nfwhm = 3\n",
    )
    .unwrap();
    let o = astroplate(
        dir.path(),
        &["advise", "not.fits", "--pipeline", "bad.toml"],
    );
    assert_one_line_failure(&o, &["bad.toml", "fwhm"]);
}

/// `methods = ["gauss", "auto"]` on a small simulated night: every frame is advised, its auto
/// centres and plate name the method chosen, advice.csv and the report carry the choice, and a
/// resumed run takes the advice back from the checkpoints byte for byte.
#[test]
fn method_auto_writes_its_choice_to_the_tables_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("night.toml"),
        "[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 3\nwidth = 512\n\
         height = 512\nn_stars = 120\nseed = 8\n\
         [[stage]]\nstage = \"detect\"\n\
         [[stage]]\nstage = \"center\"\nmethods = [\"gauss\", \"auto\"]\n\
         [[stage]]\nstage = \"match\"\n\
         [[stage]]\nstage = \"plate\"\norder = 2\n\
         [instrument]\nscale_arcsec_per_px = 0.209\n",
    )
    .unwrap();
    let o = astroplate(dir.path(), &["run", "night.toml", "--out", "out"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out");
    let advice = read_csv(&out.join("advice.csv"));
    assert_eq!(advice.len(), 3);
    let methods = ["gauss", "wgauss", "moffat", "epsf"];
    for a in &advice {
        assert!(methods.contains(&a["method"].as_str()), "{a:?}");
    }
    let centers = read_csv(&out.join("centers.csv"));
    let auto: Vec<_> = centers.iter().filter(|c| c["method"] == "auto").collect();
    assert!(auto.len() > 100, "{} auto rows", auto.len());
    for c in &auto {
        let chose = advice.iter().find(|a| a["frame"] == c["frame"]).unwrap();
        assert_eq!(c["chosen_method"], chose["method"], "{c:?}");
    }
    assert!(
        centers
            .iter()
            .filter(|c| c["method"] == "gauss")
            .all(|c| c["chosen_method"] == "gauss")
    );
    let plates = read_csv(&out.join("plates.csv"));
    let auto_plates: Vec<_> = plates.iter().filter(|p| p["method"] == "auto").collect();
    assert_eq!(auto_plates.len(), 3);
    assert!(
        auto_plates
            .iter()
            .all(|p| methods.contains(&p["chosen_method"].as_str()))
    );
    let report = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(report.contains("Centering advice (method auto)"));
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(log.matches("center: auto: ").count() >= 3, "{log}");
    let before = std::fs::read(out.join("advice.csv")).unwrap();
    std::fs::remove_file(out.join("advice.csv")).unwrap();
    let o = astroplate(
        dir.path(),
        &["run", "night.toml", "--out", "out", "--resume"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(log.contains("resume: 3 of 3 frames taken"), "{log}");
    assert_eq!(std::fs::read(out.join("advice.csv")).unwrap(), before);
}
