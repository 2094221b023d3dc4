//! The shipped pipelines, run end to end on their real or simulated data.

use crate::support::*;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Issue 6 acceptance: the 72 real M67 frames all solve from the scale and the date alone
/// (mirrored field), with a median per-axis rms <= 18 mas at order 4.
#[test]
fn m67_centroids_solve_at_order_4() {
    let shared = root().join("../shared/data/real/m67_72frame_centroids_vancky");
    assert!(shared.is_dir(), "{} missing", shared.display());
    let out = tempfile::tempdir().unwrap();
    let o = astroplate(
        &root(),
        &[
            "run",
            "pipelines/m67-centroids.toml",
            "--out",
            out.path().to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let plates = read_csv(&out.path().join("plates.csv"));
    assert_eq!(plates.len(), 72);
    let f = |k: &str| {
        plates
            .iter()
            .map(|r| r[k].parse::<f64>().unwrap())
            .collect::<Vec<_>>()
    };
    let (xi, eta) = (median(f("rms_xi_mas")), median(f("rms_eta_mas")));
    assert!(xi <= 18.0 && eta <= 18.0, "median rms {xi} / {eta} mas");
    assert!(plates.iter().all(|r| r["order"] == "4"));
    let premium = read_csv(&out.path().join("premium.csv"));
    assert!(!premium.is_empty());
    // The smallest-separation bin is the lowest level (docs/method/premium.md#expected-shape).
    let v: Vec<f64> = premium
        .iter()
        .map(|r| r["std_mas"].parse().unwrap())
        .collect();
    assert!(
        v[0] <= v.iter().copied().fold(f64::INFINITY, f64::min) * 1.05,
        "{v:?}"
    );
}

/// A small simulated night through every stage, twice, with 1 and 2 threads: the products are
/// identical, and the plate's RA/Dec of bright stars agree with the truth.
#[test]
fn small_night_end_to_end_is_thread_independent() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("night.toml"),
        r#"
[run]
name = "small"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 3
width = 512
height = 512
n_stars = 60
seed = 5
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 2
[instrument]
scale_arcsec_per_px = 0.209
"#,
    )
    .unwrap();
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("out{threads}"));
        // The 2-thread run also prints its time per stage: the products must not change.
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_astroplate"))
            .current_dir(dir.path())
            .args(["run", "night.toml", "--out", out.to_str().unwrap()])
            .args(["--threads", threads])
            .env(
                "ASTROPLATE_STAGE_TIMES",
                if threads == "2" { "1" } else { "0" },
            )
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let times = stderr(&o).contains("stage times (s, summed over frames and threads):");
        assert_eq!(times, threads == "2", "{}", stderr(&o));
        if threads == "2" {
            for stage in [
                "read",
                "detect",
                "center: gauss",
                "center: epsf",
                "match + plate",
            ] {
                let line = format!("  {stage}: ");
                let found = stderr(&o)
                    .lines()
                    .find(|l| l.starts_with(&line))
                    .map(String::from);
                assert!(
                    found
                        .as_deref()
                        .is_some_and(|l| l.ends_with(" s in 3 spans")),
                    "{stage}: {found:?}"
                );
            }
        }
        for f in [
            "centers.csv",
            "astrometry.csv",
            "plates.csv",
            "pipeline.resolved.toml",
            "run.log",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        outputs.push(out);
    }
    for f in ["centers.csv", "astrometry.csv", "plates.csv"] {
        assert_eq!(
            std::fs::read(outputs[0].join(f)).unwrap(),
            std::fs::read(outputs[1].join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    let plates = read_csv(&outputs[0].join("plates.csv"));
    assert_eq!(plates.len(), 6, "3 frames x 2 methods");
    // The resolved file parses back and checks.
    let o = astroplate(
        dir.path(),
        &[
            "check",
            outputs[0].join("pipeline.resolved.toml").to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Issue 6 acceptance: on a simulated night without image motion, the plate's RA/Dec of bright
/// stars agree with the true positions to better than twice their centering error.
#[test]
fn plate_positions_agree_with_truth_within_twice_the_centering_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("still.toml"),
        r#"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 2
width = 1024
height = 1024
n_stars = 200
image_motion_mas = 0.0
seed = 11
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["wgauss"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 3
[instrument]
scale_arcsec_per_px = 0.209
"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = astroplate(
        dir.path(),
        &["run", "still.toml", "--out", out.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let truth: std::collections::HashMap<(String, String), (f64, f64)> =
        read_csv(&out.join("sim/truth.csv"))
            .into_iter()
            .map(|r| {
                (
                    (r["frame"].clone(), r["source_id"].clone()),
                    (r["ra"].parse().unwrap(), r["dec"].parse().unwrap()),
                )
            })
            .collect();
    let centers: std::collections::HashMap<(String, String), (f64, f64)> =
        read_csv(&out.join("centers.csv"))
            .into_iter()
            .map(|r| {
                (
                    (r["frame"].clone(), r["star"].clone()),
                    (
                        r["snr"].parse().unwrap_or(0.0),
                        r["x_err"].parse().unwrap_or(f64::NAN),
                    ),
                )
            })
            .collect();
    let (mut d2, mut e2, mut n) = (0.0, 0.0, 0usize);
    for r in read_csv(&out.join("astrometry.csv")) {
        let (snr, x_err) = centers[&(r["frame"].clone(), r["star"].clone())];
        // A catalogue blend's position is biased by its unresolved neighbour, and its errors say so.
        let blend = r["flags"].parse::<u32>().unwrap() & 8192 != 0;
        if r["used"] != "true" || blend || snr.is_nan() || snr <= 100.0 || !x_err.is_finite() {
            continue;
        }
        let (ra_t, dec_t) = truth[&(r["frame"].clone(), r["source_id"].clone())];
        let (ra, dec): (f64, f64) = (r["ra"].parse().unwrap(), r["dec"].parse().unwrap());
        let da = (ra - ra_t) * dec_t.to_radians().cos() * 3.6e6;
        let dd = (dec - dec_t) * 3.6e6;
        d2 += (da * da + dd * dd) / 2.0;
        e2 += (x_err * 209.0).powi(2);
        n += 1;
    }
    assert!(n >= 50, "{n} bright stars");
    let (rms, err) = ((d2 / n as f64).sqrt(), (e2 / n as f64).sqrt());
    eprintln!(
        "bright stars: {n}, RA/Dec rms vs truth {rms:.2} mas per axis, centering error {err:.2} mas"
    );
    assert!(
        rms < 2.0 * err,
        "rms {rms:.2} mas vs centering error {err:.2} mas"
    );
}

/// One simulated night, reduced with both plate weightings: per method, the RA/Dec of the
/// bright stars against the truth and the pulls of every star kept in the fit.
struct WeightedNight {
    /// (method, weights) -> figures.
    figures: Vec<(String, &'static str, NightFigures)>,
}

#[derive(Debug, Clone, Copy)]
struct NightFigures {
    /// Bright (G < 13) used stars that are not catalogue blends: star-frames, rms per axis against the truth (mas), and
    /// sqrt(centering^2 + catalogue(t)^2) per axis over the same stars (mas).
    n_bright: usize,
    rms_bright_mas: f64,
    expected_bright_mas: f64,
    /// Every used star: star-frames, and the std of (measured - truth) / ra_err_mas (dec_err_mas).
    n_used: usize,
    pull_std: f64,
    /// The stars the fit clipped: how many, and the pull std when they are included.
    n_clipped: usize,
    pull_std_with_clipped: f64,
    /// Every matched star, clipped ones included: 1.4826 x the median absolute pull (a std
    /// that the few blends cannot move).
    pull_robust_std_all: f64,
}

/// Issue 10 acceptance: a 1-m-like night without image motion, unlike the presets (Moffat beta
/// 3.3-3.5, FWHM 6-7 px at 0.2"/px, 1024^2 px, 4 frames, 300 stars per frame from the preset's
/// luminosity functions, so faint stars outnumber the bright ones about 10 to 1 below G = 13;
/// Gaia errors as the simulator draws them, propagated over the 4.35 yr from J2015.5), order 4.
fn weighted_night() -> WeightedNight {
    let dir = tempfile::tempdir().unwrap();
    let night = r#"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 4
width = 1024
height = 1024
scale_arcsec_per_px = 0.2
beta = [3.3, 3.5]
fwhm_px = [6.0, 7.0]
n_stars = 300
image_motion_mas = 0.0
seed = 7
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 4
"#;
    let mut figures = Vec::new();
    for weights in ["inverse_variance", "unit"] {
        let file = dir.path().join(format!("{weights}.toml"));
        std::fs::write(
            &file,
            format!("{night}weights = \"{weights}\"\n[instrument]\nscale_arcsec_per_px = 0.2\n"),
        )
        .unwrap();
        let out = dir.path().join(weights);
        let o = astroplate(
            dir.path(),
            &[
                "run",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        for method in ["gauss", "epsf"] {
            figures.push((method.to_string(), weights, night_figures(&out, method)));
        }
    }
    WeightedNight { figures }
}

fn night_figures(out: &std::path::Path, method: &str) -> NightFigures {
    use std::collections::HashMap;
    let f = |r: &HashMap<String, String>, k: &str| -> f64 { r[k].parse().unwrap() };
    let truth: HashMap<(String, String), (f64, f64)> = read_csv(&out.join("sim/truth.csv"))
        .into_iter()
        .map(|r| {
            (
                (r["frame"].clone(), r["source_id"].clone()),
                (f(&r, "ra"), f(&r, "dec")),
            )
        })
        .collect();
    let catalogue: HashMap<String, HashMap<String, String>> =
        read_csv(&out.join("sim/catalog_gaia.csv"))
            .into_iter()
            .map(|r| (r["source_id"].clone(), r))
            .collect();
    let epoch: HashMap<String, f64> = read_csv(&out.join("plates.csv"))
        .into_iter()
        .map(|r| (r["frame"].clone(), f(&r, "epoch_jyear")))
        .collect();
    let centers: HashMap<(String, String), (f64, f64)> = read_csv(&out.join("centers.csv"))
        .into_iter()
        .filter(|r| r["method"] == method)
        .map(|r| {
            (
                (r["frame"].clone(), r["star"].clone()),
                (f(&r, "x_err"), f(&r, "y_err")),
            )
        })
        .collect();
    let (mut d2, mut e2, mut n_bright) = (0.0, 0.0, 0usize);
    let (mut pulls, mut clipped_pulls) = (Vec::new(), Vec::new());
    for r in read_csv(&out.join("astrometry.csv")) {
        if r["method"] != method {
            continue;
        }
        let (ra_t, dec_t) = truth[&(r["frame"].clone(), r["source_id"].clone())];
        let da = (f(&r, "ra") - ra_t) * dec_t.to_radians().cos() * 3.6e6;
        let dd = (f(&r, "dec") - dec_t) * 3.6e6;
        let p = [da / f(&r, "ra_err_mas"), dd / f(&r, "dec_err_mas")];
        if r["used"] != "true" {
            clipped_pulls.extend(p);
            continue;
        }
        pulls.extend(p);
        // A catalogue blend's position is biased by its unresolved neighbour, and its errors say
        // so (it is in the pulls): one at G 12.6, 120 mas off with a 108 mas error, made the
        // bright rms 14.6 mas on its own.
        let blend = r["flags"].parse::<u32>().unwrap() & 8192 != 0;
        if f(&r, "g") < 13.0 && !blend {
            let (x_err, y_err) = centers[&(r["frame"].clone(), r["star"].clone())];
            let c = &catalogue[&r["source_id"]];
            let dt = epoch[&r["frame"]] - f(c, "ref_epoch");
            let cat2 = f(c, "ra_error").powi(2) + (dt * f(c, "pmra_error")).powi(2);
            d2 += (da * da + dd * dd) / 2.0;
            e2 += (x_err * x_err + y_err * y_err) / 2.0 * 200.0f64.powi(2) + cat2;
            n_bright += 1;
        }
    }
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|p| (p - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let n_clipped = clipped_pulls.len() / 2;
    let n_used = pulls.len() / 2;
    let with_clipped: Vec<f64> = pulls.iter().chain(&clipped_pulls).copied().collect();
    NightFigures {
        n_bright,
        rms_bright_mas: (d2 / n_bright as f64).sqrt(),
        expected_bright_mas: (e2 / n_bright as f64).sqrt(),
        n_used,
        pull_std: std(&pulls),
        n_clipped,
        pull_std_with_clipped: std(&with_clipped),
        pull_robust_std_all: 1.4826 * median_abs(&with_clipped),
    }
}

fn median_abs(v: &[f64]) -> f64 {
    median(v.iter().map(|p| p.abs()).collect())
}

#[test]
fn weighted_plate_reaches_the_centering_limit_and_its_errors_are_honest() {
    let night = weighted_night();
    for (method, weights, f) in &night.figures {
        eprintln!(
            "{method} {weights}: G < 13: {} star-frames, rms vs truth {:.2} mas, sqrt(centering^2 + catalogue^2) {:.2} mas ({:.2}x); pulls of {} used star-frames: std {:.3} ({} clipped: {:.3} with them; robust std of all {:.3})",
            f.n_bright,
            f.rms_bright_mas,
            f.expected_bright_mas,
            f.rms_bright_mas / f.expected_bright_mas,
            f.n_used,
            f.pull_std,
            f.n_clipped,
            f.pull_std_with_clipped,
            f.pull_robust_std_all,
        );
    }
    let get = |m: &str, w: &str| {
        night
            .figures
            .iter()
            .find(|(mm, ww, _)| mm == m && *ww == w)
            .map(|(_, _, f)| *f)
            .unwrap()
    };
    for method in ["gauss", "epsf"] {
        let w = get(method, "inverse_variance");
        let u = get(method, "unit");
        assert!(
            w.n_bright >= 30,
            "{method}: {} bright star-frames",
            w.n_bright
        );
        assert!(
            w.rms_bright_mas <= 1.3 * w.expected_bright_mas,
            "{method}: bright rms {:.2} mas vs sqrt(centering^2 + catalogue^2) {:.2} mas",
            w.rms_bright_mas,
            w.expected_bright_mas
        );
        assert!(
            (0.9..=1.1).contains(&w.pull_std),
            "{method}: pull std {:.3}",
            w.pull_std
        );
        // Issue 10: over every matched star, the clipped ones included. Before the catalogue
        // blends entered the errors, the unresolved pairs (4 % of the stars, offsets of
        // 0.2-0.8 px) took this std to 1.6-1.8 (docs/method/plate.md#catalogue-blends).
        assert!(
            (0.9..=1.1).contains(&w.pull_std_with_clipped),
            "{method}: pull std of all matched stars {:.3}",
            w.pull_std_with_clipped
        );
        assert!(
            (0.9..=1.1).contains(&w.pull_robust_std_all),
            "{method}: robust pull std of all matched stars {:.3}",
            w.pull_robust_std_all
        );
        // The faint stars dominate: unit weights let their noise into the bright stars.
        assert!(
            w.rms_bright_mas < 0.6 * u.rms_bright_mas,
            "{method}: bright rms weighted {:.2} mas, unit {:.2} mas",
            w.rms_bright_mas,
            u.rms_bright_mas
        );
        // The fit clips under a tenth of the stars (fewer than unit weights clip).
        assert!(
            w.n_clipped * 10 < w.n_used,
            "{method}: {} clipped",
            w.n_clipped
        );
        assert!(
            w.n_clipped < u.n_clipped,
            "{method}: {} clipped",
            w.n_clipped
        );
    }
}

/// Issue 15: a simulated 2.4-m night reduced with no `[instrument]` key (no scale, no pointing
/// given) matches every frame, through the approximate header WCS the simulator now writes, as
/// an observatory's frames would (it used to fail every frame with "no pixel scale").
#[test]
fn a_simulated_night_reduces_from_its_header_wcs_alone() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("n.toml"),
        "[[stage]]\nstage = \"simulate\"\npreset = \"ynao-2.4m-ngc1664\"\nframes = 2\nwidth = 768\nheight = 768\n\
         [[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\"]\n\
         [[stage]]\nstage = \"match\"\n[[stage]]\nstage = \"plate\"\norder = 2\n",
    )
    .unwrap();
    let o = astroplate(dir.path(), &["run", "n.toml", "--out", "o"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plates = read_csv(&dir.path().join("o/plates.csv"));
    assert_eq!(plates.len(), 2, "{}", stderr(&o));
    for p in &plates {
        let rms: f64 = p["rms_xi_mas"].parse().unwrap();
        assert!(
            p["n_used"].parse::<usize>().unwrap() > 100 && rms < 100.0,
            "{p:?}"
        );
    }
}
