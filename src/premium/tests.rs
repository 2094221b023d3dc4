use std::collections::HashMap;

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;

use super::*;

const CENTERING_MAS: f64 = 2.0;
const MOTION_MAS: f64 = 10.0;

/// 300 stars over a 600" square at Dec 0; each frame adds a smooth image-motion field (a sum of
/// plane waves, wavelengths ~1000") and independent centering noise of 2 mas per axis.
fn synthetic_run(n_frames: usize, seed: u64) -> (Vec<Residual>, HashMap<i64, StarInfo>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let stars: HashMap<i64, StarInfo> = (0..300)
        .map(|k| {
            let info = StarInfo {
                ra_deg: rng.random_range(0.0..600.0) / 3600.0,
                dec_deg: rng.random_range(0.0..600.0) / 3600.0,
                g_mag: rng.random_range(10.0..15.0),
            };
            (k as i64, info)
        })
        .collect();
    let noise = Normal::new(0.0, CENTERING_MAS).unwrap();
    let kdist = Normal::new(0.0, 1.0 / 1000.0).unwrap();
    let mut res = Vec::new();
    for frame in 0..n_frames {
        let modes: Vec<[f64; 5]> = (0..20)
            .map(|_| {
                [
                    kdist.sample(&mut rng),
                    kdist.sample(&mut rng),
                    rng.random_range(0.0..std::f64::consts::TAU),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ]
            })
            .collect();
        for id in 0..300i64 {
            let s = &stars[&id];
            let (x, y) = (s.ra_deg * 3600.0, s.dec_deg * 3600.0);
            let (mut fx, mut fy) = (0.0, 0.0);
            for m in &modes {
                let c = (std::f64::consts::TAU * (m[0] * x + m[1] * y) + m[2]).cos();
                fx += m[3] * c;
                fy += m[4] * c;
            }
            let scale = MOTION_MAS / (20f64 / 3.0).sqrt();
            res.push(Residual {
                frame,
                source_id: id,
                dxi_mas: scale * fx + noise.sample(&mut rng),
                deta_mas: scale * fy + noise.sample(&mut rng),
            });
        }
    }
    (res, stars)
}

#[test]
fn small_separation_level_is_sqrt2_times_centering() {
    let (res, stars) = synthetic_run(30, 7);
    let p = run(&res, &stars, 30, &Params::default());
    let first = p.bins.first().expect("a first bin");
    let expected = 2f64.sqrt() * CENTERING_MAS;
    // A median of >= 20 pair stds over 30 frames: about 13 % / sqrt(n_pairs) relative scatter,
    // plus the bias of the median of chi-distributed values (-1 %) and a little motion.
    assert!(
        (first.median_mas - expected).abs() < 0.08 * expected,
        "first bin {first:?}, expected {expected}"
    );
    // The motion field decorrelates with separation: the largest bins are well above.
    let last = p.bins.last().unwrap();
    assert!(last.median_mas > 2.0 * first.median_mas, "{last:?}");
}

#[test]
fn curve_rises_from_the_smallest_bin() {
    let (res, stars) = synthetic_run(30, 11);
    let p = run(&res, &stars, 30, &Params::default());
    let c = p.curve.expect("curve fitted");
    assert!(c.s_0_mas < c.s_inf_mas, "{c:?}");
    assert!(c.eval(0.0) < c.eval(300.0));
    // docs/method/premium.md#expected-shape: non-decreasing on average from the smallest bin.
    let v: Vec<f64> = p.bins.iter().map(|b| b.median_mas).collect();
    let half = v.len() / 2;
    let (a, b) = (&v[..half], &v[half..]);
    assert!(a.iter().sum::<f64>() / a.len() as f64 <= b.iter().sum::<f64>() / b.len() as f64);
    // The small-separation level is the lowest, within the ~5 % scatter of a median of ~20 pairs.
    let rest_min = v[1..].iter().copied().fold(f64::INFINITY, f64::min);
    assert!(v[0] <= 1.05 * rest_min, "{v:?}");
}

#[test]
fn faint_stars_and_short_series_are_left_out() {
    let (res, stars) = synthetic_run(10, 3);
    let params = Params {
        g_max: 12.0,
        ..Params::default()
    };
    let pairs = pair_statistics(&res, &stars, 10, &params);
    assert!(
        pairs
            .iter()
            .all(|p| stars[&p.a].g_mag < 12.0 && stars[&p.b].g_mag < 12.0)
    );
    // Only frames 0..4 present: fewer than max(5, 10/2) = 5 common frames is still enough at 5,
    // 4 is not.
    let few: Vec<Residual> = res.iter().copied().filter(|r| r.frame < 4).collect();
    assert!(pair_statistics(&few, &stars, 10, &params).is_empty());
}

#[test]
fn separation_of_known_points() {
    let a = StarInfo {
        ra_deg: 10.0,
        dec_deg: 60.0,
        g_mag: 0.0,
    };
    let b = StarInfo {
        ra_deg: 10.0 + 1.0 / 3600.0 / 0.5,
        dec_deg: 60.0,
        g_mag: 0.0,
    };
    // 2" of RA at Dec 60 is 1" on the sky (to second order in the separation).
    assert!((separation_arcsec(&a, &b) - 1.0).abs() < 1e-6);
}
