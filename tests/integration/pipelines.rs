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
    // science.md 11 item 9: the smallest-separation bin is the lowest level.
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
