//! Methods and stages that fail alone on real frames (issue 10): the frame keeps what the
//! others measured, and without a plate RA/Dec come from the header WCS.

use std::collections::HashMap;

use crate::support::*;

fn run_pipeline(text: &str) -> (tempfile::TempDir, std::process::Output) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.toml"), text).unwrap();
    let o = astroplate(dir.path(), &["run", "p.toml", "--out", "out"]);
    (dir, o)
}

/// The five M13 frames with the default detection: no ePSF can be built on any (0 sampling stars
/// survive), and each still gives its gauss centres. The claim is only that the frame is kept:
/// these frames are so faint (peak S/N ~ 8) that the fitted positions do not repeat between
/// frames 1-3, which share a pointing (measured: 0 common within 6 px), so they are not checked
/// against each other.
#[test]
fn m13_frames_give_gauss_positions_where_no_epsf_can_be_built() {
    let data = root().join("../shared/data/real/m13_amateur_5frames_astropy_data");
    assert!(data.is_dir(), "{} missing", data.display());
    let (dir, o) = run_pipeline(&format!(
        r#"
[run]
name = "m13"
[input]
frames = ["{}/M13_blue_000*.fits"]
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
"#,
        data.display()
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out");
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert_eq!(
        log.matches("center: warning: method epsf cannot run on this frame")
            .count(),
        5,
        "{log}"
    );
    assert!(log.contains("sampling stars survive"), "{log}");
    assert!(
        log.contains("done: 5 frames reduced (5 without a method or stage that failed alone"),
        "{log}"
    );
    assert!(stderr(&o).contains("method epsf cannot run on this frame"));
    let rows = read_csv(&out.join("centers.csv"));
    assert!(rows.iter().all(|r| r["method"] == "gauss"));
    for k in 1..=5 {
        let frame = format!("M13_blue_000{k}.fits");
        let fitted: Vec<&HashMap<String, String>> = rows
            .iter()
            .filter(|r| r["frame"] == frame && r["x"] != "NaN")
            .collect();
        // 5-28 per frame measured with the defaults.
        assert!(fitted.len() >= 3, "{frame}: {} gauss centres", fitted.len());
        for r in &fitted {
            let (x, y): (f64, f64) = (r["x"].parse().unwrap(), r["y"].parse().unwrap());
            assert!((1.0..=1392.0).contains(&x) && (1.0..=1040.0).contains(&y));
            // No WCS in these headers and no plate.
            assert_eq!(r["radec_source"], "none");
            assert_eq!(r["ra"], "NaN");
        }
        assert!(
            out.join("frames")
                .join(&frame)
                .join("centers.csv")
                .is_file()
        );
    }
}

/// The DECam cutout with its Gaia DR2 chunk: the match fails (6 of 147 detections matched), the
/// centres are kept and their RA/Dec come from the header's TPV WCS, which puts the cutout's
/// Gaia stars on their gauss centres.
#[test]
fn decam_cutout_keeps_its_centres_with_wcs_positions_when_the_match_fails() {
    let data = root().join("../shared/data/real/legacysurvey_decam_cutout_gaia_dr2");
    assert!(data.is_dir(), "{} missing", data.display());
    let chunk = data.join("chunk-05483.fits");
    let (dir, o) = run_pipeline(&format!(
        r#"
[run]
name = "decam"
[input]
frames = ["{}"]
catalog = "{}"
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
"#,
        data.join("c4d_171113_060340_ooi_r_ls9.N6.fits").display(),
        chunk.display()
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out");
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(
        log.contains("match: warning: ") && log.contains("RA/Dec from the header WCS"),
        "{log}"
    );
    assert!(!out.join("plates.csv").exists());
    let rows = read_csv(&out.join("centers.csv"));
    let fitted: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| {
            r["x"] != "NaN"
                && r["flags"].parse::<u32>().unwrap() & !astroplate::flags::WIDE_WINDOW == 0
        })
        .map(|r| {
            assert_eq!(r["radec_source"], "wcs");
            (r["ra"].parse().unwrap(), r["dec"].parse().unwrap())
        })
        .collect();
    assert!(fitted.len() >= 10, "{} clean gauss centres", fitted.len());
    assert!(
        rows.iter()
            .filter(|r| r["x"] == "NaN")
            .all(|r| r["radec_source"] == "none")
    );
    let cat = astroplate::catalog::read(&chunk, &Default::default()).unwrap();
    let image = data.join("c4d_171113_060340_ooi_r_ls9.N6.fits");
    let (img, header) = astroplate::image::read_image(&image, None).unwrap();
    let wcs = astroplate::image::Wcs::from_header(&header)
        .unwrap()
        .unwrap();
    let mut seps = Vec::new();
    for s in &cat.stars {
        let g = s.g_mag.unwrap_or(99.0);
        let (x, y) = wcs.world_to_pixel(s.ra_deg, s.dec_deg);
        let inside =
            x > 5.0 && y > 5.0 && x < img.width as f64 - 6.0 && y < img.height as f64 - 6.0;
        if g > 20.0 || !inside {
            continue;
        }
        let cosd = s.dec_deg.to_radians().cos();
        let best = fitted
            .iter()
            .map(|c| ((c.0 - s.ra_deg) * cosd).hypot(c.1 - s.dec_deg) * 3600.0)
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "Gaia {} G {g:.2} at ({x:.1}, {y:.1}): nearest gauss centre {best:.3}\"",
            s.source_id
        );
        seps.push(best);
    }
    // The data's README: 4 Gaia stars with G < 20 on the cutout. Measured 0.026-0.054"; a
    // 0-/1-based pixel slip would put them 0.5 px x 0.262"/px x sqrt 2 = 0.185" away, and
    // proper motion over the 2.4 years from the DR2 epoch is a few mas.
    assert_eq!(seps.len(), 4, "{seps:?}");
    assert!(seps.iter().all(|&s| s < 0.1), "{seps:?}");
}

/// Issue 15, quietly wrong: a frame whose header WCS is Galactic (GLON-CAR, Spitzer GLIMPSE)
/// is reduced in pixels with one warning, not refused; RA/Dec are then "none" without a plate.
#[test]
fn a_galactic_wcs_frame_is_reduced_in_pixels_with_a_warning() {
    let frame = root().join(
        "../shared/data/real/spitzer_irac_glimpse_photutils_datasets/spitzer_example_image.fits",
    );
    assert!(frame.is_file(), "{} missing", frame.display());
    let (dir, o) = run_pipeline(&format!(
        "[input]\nframes = [\"{}\"]\n[[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\"]\n",
        frame.display()
    ));
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let warned: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("header WCS not used"))
        .collect();
    assert_eq!(warned.len(), 1, "{err}");
    assert!(warned[0].contains("GLON-CAR/GLAT-CAR"), "{err}");
    let rows = read_csv(&dir.path().join("out/centers.csv"));
    // 7106 gauss centres on 2026-12-19.
    assert!(rows.len() > 5000, "{} centres", rows.len());
    assert!(rows.iter().all(|r| r["radec_source"] == "none"));
}

/// An ePSF whose in-range settings would take minutes a frame (16 nodes a pixel, a 255-node
/// 2-D kernel, a 20-sigma window: about 10^10 products a smoothing pass) is refused by the
/// builder with the keys to lower, and gauss's centres stay.
#[test]
fn an_epsf_too_costly_to_build_fails_alone_naming_its_keys() {
    let (dir, o) = run_pipeline(
        r#"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 1
width = 256
height = 256
n_stars = 40
seed = 3
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
epsf.ovs = 16
epsf.kernel = "quartic"
epsf.kernel_size = 255
epsf.fit_radius_sigma = 20
"#,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("out/run.log")).unwrap();
    assert!(
        log.contains("method epsf cannot run on this frame")
            && log.contains("lower epsf.ovs, epsf.kernel_size or epsf.fit_radius_sigma"),
        "{log}"
    );
    let rows = read_csv(&dir.path().join("out/centers.csv"));
    let gauss = rows
        .iter()
        .filter(|r| r["method"] == "gauss" && r["x"] != "NaN")
        .count();
    assert!(gauss >= 20, "{gauss} gauss centres");
}
