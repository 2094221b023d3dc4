//! The precision premium end to end against its prediction (docs/premium.md#the-expected-curve):
//! a simulated night with image motion is detected, centred, matched, plate-reduced and put
//! through the premium; each bin is compared with the value predicted from the centering errors
//! measured against the truth and the motion field's covariance after the plate's absorption.

use std::collections::HashMap;

use nalgebra::{DMatrix, DVector};

use crate::support::{astroplate, read_csv, stderr};

/// The simulated field: rms per axis (mas) and correlation length (arcsec) of the image motion.
const MOTION_MAS: f64 = 12.0;
const MOTION_L_ARCSEC: f64 = 40.0;
const SCALE: f64 = 0.209;
const SIZE_PX: f64 = 1024.0;
const ORDER: usize = 4;
const G_MAX: f64 = 16.0;

/// A night of `seed` in `dir`; `sky` replaces the generated sky by a catalogue's stars.
fn night(dir: &std::path::Path, seed: u64, sky: Option<&std::path::Path>) -> std::path::PathBuf {
    let file = dir.join(format!("night{seed}.toml"));
    let sky = sky.map_or(String::new(), |p| {
        format!("catalog = {:?}\n", p.to_str().unwrap())
    });
    std::fs::write(
        &file,
        format!(
            r#"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 16
width = {SIZE_PX}
height = {SIZE_PX}
n_stars = 250
image_motion_mas = {MOTION_MAS}
image_motion_corr_arcsec = {MOTION_L_ARCSEC}
seed = {seed}
{sky}[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = {ORDER}
[[stage]]
stage = "premium"
g_max = {G_MAX}
[instrument]
scale_arcsec_per_px = {SCALE}
"#
        ),
    )
    .unwrap();
    let out = dir.join(format!("out{seed}"));
    let o = astroplate(
        dir,
        &[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn num(r: &HashMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap()
}

/// The plate's monomials x^p y^q, p + q <= ORDER, on coordinates scaled to [-1, 1]: the same
/// space as the plate's own terms, whatever their normalisation.
fn terms(x: f64, y: f64) -> Vec<f64> {
    let (u, v) = (2.0 * x / SIZE_PX - 1.0, 2.0 * y / SIZE_PX - 1.0);
    let mut t = Vec::new();
    for n in 0..=ORDER as i32 {
        for q in 0..=n {
            t.push(u.powi(n - q) * v.powi(q));
        }
    }
    t
}

/// One frame's star as the prediction needs it.
struct Star {
    id: String,
    /// Measured position (px), for the plate's design matrix.
    x: f64,
    y: f64,
    /// True position (arcsec), for the motion's covariance.
    at: (f64, f64),
    used: bool,
    premium: bool,
    /// The plate's weight: 1 / (centering^2 + sigma_extra^2), mas^-2.
    weight: f64,
}

#[test]
fn every_bin_agrees_with_the_centering_and_the_absorbed_motion() {
    let dir = tempfile::tempdir().unwrap();
    let out = night(dir.path(), 3, None);
    let truth: HashMap<(String, String), HashMap<String, String>> =
        read_csv(&out.join("sim/truth.csv"))
            .into_iter()
            .map(|r| ((r["frame"].clone(), r["source_id"].clone()), r))
            .collect();
    let centers: HashMap<(String, String), (f64, f64)> = read_csv(&out.join("centers.csv"))
        .into_iter()
        .map(|r| {
            (
                (r["frame"].clone(), r["star"].clone()),
                (num(&r, "x_err"), num(&r, "y_err")),
            )
        })
        .collect();
    let extra: HashMap<String, f64> = read_csv(&out.join("plates.csv"))
        .into_iter()
        .map(|r| (r["frame"].clone(), num(&r, "sigma_extra_mas")))
        .collect();
    let mas_per_px = 1000.0 * SCALE;
    // Per frame its matched stars; per premium star its centering errors against the truth.
    let mut frames: HashMap<String, Vec<Star>> = HashMap::new();
    let mut errors: HashMap<String, Vec<(f64, f64)>> = HashMap::new();
    for r in read_csv(&out.join("astrometry.csv")) {
        let key = (r["frame"].clone(), r["source_id"].clone());
        let t = &truth[&key];
        let (ex, ey) = centers[&(r["frame"].clone(), r["star"].clone())];
        let premium = num(&r, "g") < G_MAX
            && r["flags"].parse::<u32>().unwrap() & astroplate::flags::UNUSABLE == 0;
        let (x, y) = (num(&r, "x"), num(&r, "y"));
        if premium {
            errors.entry(key.1.clone()).or_default().push((
                (x - num(t, "x")) * mas_per_px,
                (y - num(t, "y")) * mas_per_px,
            ));
        }
        let var = (ex * ex + ey * ey) / 2.0 * mas_per_px * mas_per_px;
        frames.entry(key.0.clone()).or_default().push(Star {
            id: key.1,
            x,
            y,
            at: (num(t, "x") * SCALE, num(t, "y") * SCALE),
            used: r["used"] == "true",
            premium,
            weight: 1.0 / (var + extra[&key.0].powi(2)),
        });
    }
    // Each star's centering variance per axis (mas^2) over the frames: a static offset leaves
    // the pairs' std, so the spread, not the rms, is what enters.
    let centering: HashMap<String, f64> = errors
        .iter()
        .filter(|(_, e)| e.len() >= 4)
        .map(|(id, e)| {
            let n = e.len() as f64;
            let (mx, my) = (
                e.iter().map(|p| p.0).sum::<f64>() / n,
                e.iter().map(|p| p.1).sum::<f64>() / n,
            );
            let v = e
                .iter()
                .map(|p| (p.0 - mx).powi(2) + (p.1 - my).powi(2))
                .sum::<f64>()
                / (2.0 * (n - 1.0));
            (id.clone(), v)
        })
        .collect();
    // Per pair and frame the predicted variance of the separation residual on one axis:
    // a^T R (C_motion + C_centering) R^T a, with R the plate's residual operator.
    let mut pair_var: HashMap<(String, String), Vec<f64>> = HashMap::new();
    for stars in frames.values() {
        let used: Vec<&Star> = stars.iter().filter(|s| s.used).collect();
        let xu = DMatrix::from_fn(used.len(), terms(0.0, 0.0).len(), |i, j| {
            terms(used[i].x, used[i].y)[j]
        });
        let w = DVector::from_iterator(used.len(), used.iter().map(|s| s.weight));
        let xtw = xu.transpose() * DMatrix::from_diagonal(&w);
        let g = (&xtw * &xu).try_inverse().expect("plate normal matrix") * xtw;
        // The stars the residuals involve: the premium's and the plate's, each once.
        let mut all: Vec<&Star> = used.clone();
        all.extend(stars.iter().filter(|s| s.premium && !s.used));
        let index: HashMap<&str, usize> = all
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id.as_str(), i))
            .collect();
        let bright: Vec<&Star> = all
            .iter()
            .copied()
            .filter(|s| s.premium && centering.contains_key(&s.id))
            .collect();
        let mut r = DMatrix::<f64>::zeros(bright.len(), all.len());
        for (b, s) in bright.iter().enumerate() {
            r[(b, index[s.id.as_str()])] += 1.0;
            let fit = DMatrix::from_row_slice(1, g.nrows(), &terms(s.x, s.y)) * &g;
            for (u, _) in used.iter().enumerate() {
                r[(b, u)] -= fit[(0, u)];
            }
        }
        let c = DMatrix::from_fn(all.len(), all.len(), |i, j| {
            let (a, b) = (all[i].at, all[j].at);
            let d2 = (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
            let motion = MOTION_MAS * MOTION_MAS * (-d2 / (2.0 * MOTION_L_ARCSEC.powi(2))).exp();
            let noise = if i == j {
                centering
                    .get(&all[i].id)
                    .copied()
                    .unwrap_or(1.0 / all[i].weight)
            } else {
                0.0
            };
            motion + noise
        });
        let m: DMatrix<f64> = &r * c * r.transpose();
        for i in 0..bright.len() {
            for j in i + 1..bright.len() {
                let (a, b) = if bright[i].id < bright[j].id {
                    (i, j)
                } else {
                    (j, i)
                };
                pair_var
                    .entry((bright[a].id.clone(), bright[b].id.clone()))
                    .or_default()
                    .push(m[(a, a)] + m[(b, b)] - 2.0 * m[(a, b)]);
            }
        }
    }
    // Separations from the truth of the first frame a star is on (arcsec, on the sky).
    let sky: HashMap<String, (f64, f64)> = truth
        .values()
        .map(|t| (t["source_id"].clone(), (num(t, "ra"), num(t, "dec"))))
        .collect();
    let sep = |a: &str, b: &str| {
        let ((ra1, d1), (ra2, d2)) = (sky[a], sky[b]);
        ((ra1 - ra2) * d1.to_radians().cos()).hypot(d1 - d2) * 3600.0
    };
    let mut predicted: HashMap<usize, Vec<f64>> = HashMap::new();
    for ((a, b), v) in &pair_var {
        if v.len() >= 8 {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            predicted
                .entry((sep(a, b) / 10.0) as usize)
                .or_default()
                .push(mean.sqrt());
        }
    }
    let mut worst_small: f64 = 0.0;
    let mut worst_plateau: f64 = 0.0;
    let mut n = 0;
    for row in read_csv(&out.join("premium.csv")) {
        let k = (num(&row, "sep_lo_arcsec") / 10.0).round() as usize;
        let Some(p) = predicted.get_mut(&k) else {
            continue;
        };
        p.sort_by(f64::total_cmp);
        let want = p[p.len() / 2];
        let got = num(&row, "std_mas");
        let dev = got / want - 1.0;
        let small = (k as f64 * 10.0) < 2.0 * MOTION_L_ARCSEC;
        eprintln!(
            "{:>3}-{:<3}\": {:>3} pairs, measured {got:.2} +- {:.2} mas, predicted {want:.2} mas ({:+.1} %){}",
            k * 10,
            k * 10 + 10,
            row["n_pairs"],
            num(&row, "std_err_mas"),
            100.0 * dev,
            if small { ", small separation" } else { "" }
        );
        if small {
            worst_small = worst_small.max(dev.abs());
        } else {
            worst_plateau = worst_plateau.max(dev.abs());
        }
        n += 1;
    }
    eprintln!(
        "{n} bins: worst {:.1} % below 2 L, {:.1} % beyond",
        100.0 * worst_small,
        100.0 * worst_plateau
    );
    assert!(n >= 10, "{n} bins");
    assert!(worst_small <= 0.10, "small separations: {worst_small}");
    assert!(worst_plateau <= 0.15, "plateau: {worst_plateau}");
}

/// Each bin's bootstrap error against the spread of its value over 20 nights of the same sky
/// (the first night's stars; other seeds, so other noise, seeing, dithers and motion fields):
/// the frames are what the bootstrap redraws, so the sky is held fixed.
#[test]
fn bin_errors_cover_the_spread_over_twenty_nights() {
    let dir = tempfile::tempdir().unwrap();
    let first = night(dir.path(), 100, None);
    let sky = first.join("sim/catalog_gaia.csv");
    let mut by_bin: HashMap<usize, Vec<(f64, f64)>> = HashMap::new();
    for seed in 101..121 {
        let out = night(dir.path(), seed, Some(&sky));
        for r in read_csv(&out.join("premium.csv")) {
            let k = (num(&r, "sep_lo_arcsec") / 10.0).round() as usize;
            by_bin
                .entry(k)
                .or_default()
                .push((num(&r, "std_mas"), num(&r, "std_err_mas")));
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
    let (n, std, within) = astroplate::premium::error_coverage(by_bin.values());
    eprintln!(
        "{n} bin-nights: normalised deviations std {std:.3}, {:.1} % within one error",
        100.0 * within
    );
    assert!(n >= 200, "{n} bin-nights");
    assert!((0.6..=0.8).contains(&within), "coverage {within}");
}
