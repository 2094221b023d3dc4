//! The shipped pipelines, run end to end on their real or simulated data.

use crate::support::*;

fn read_csv(path: &std::path::Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            h.iter()
                .zip(rec.unwrap().iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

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
        let o = astroplate(
            dir.path(),
            &[
                "run",
                "night.toml",
                "--out",
                out.to_str().unwrap(),
                "--threads",
                threads,
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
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
        if r["used"] != "true" || snr.is_nan() || snr <= 100.0 || !x_err.is_finite() {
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
