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
    // The scalar form sees one axis of the same isotropic noise.
    assert!(
        (first.median_rho_mas - expected).abs() < 0.12 * expected,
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
    let c = p.curve.expect("curve fitted").curve;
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

/// The magnitude cut and the frame-count rule, counted: exactly the pairs of stars brighter than
/// `g_max` enter, every one of them when all frames are there, none when fewer than
/// max(5, N/2) frames are, and all again at exactly that many.
#[test]
fn the_magnitude_cut_and_the_frame_rule_select_exactly_their_pairs() {
    let (res, stars) = synthetic_run(10, 3);
    let params = Params {
        g_max: 12.0,
        ..Params::default()
    };
    let bright = stars.values().filter(|s| s.g_mag < 12.0).count();
    assert!(
        bright > 50 && bright < stars.len() - 50,
        "{bright} bright stars"
    );
    let all = bright * (bright - 1) / 2;
    let pairs = pair_statistics(&res, &stars, 10, &params);
    assert_eq!(pairs.len(), all);
    assert!(
        pairs
            .iter()
            .all(|p| stars[&p.a].g_mag < 12.0 && stars[&p.b].g_mag < 12.0)
    );
    assert!(pairs.iter().all(|p| p.n_frames + p.n_rejected == 10));
    let first =
        |n: usize| -> Vec<Residual> { res.iter().copied().filter(|r| r.frame < n).collect() };
    assert!(pair_statistics(&first(4), &stars, 10, &params).is_empty());
    assert_eq!(pair_statistics(&first(5), &stars, 10, &params).len(), all);
    // An explicit min_frames wins over the rule.
    let six = Params {
        min_frames: 6,
        ..params.clone()
    };
    assert!(pair_statistics(&first(5), &stars, 10, &six).is_empty());
}

/// The bin rule, counted: each reported bin holds exactly the pairs whose separation lies in
/// [lo, hi), and exactly the bins with at least `min_pairs_per_bin` pairs are reported.
#[test]
fn bins_hold_exactly_their_pairs_and_only_full_bins_are_reported() {
    let (res, stars) = synthetic_run(10, 5);
    let params = Params {
        g_max: 12.0,
        min_pairs_per_bin: 40,
        ..Params::default()
    };
    let pairs = pair_statistics(&res, &stars, 10, &params);
    let bins = bin_pairs(&pairs, &params);
    let mut counts = std::collections::BTreeMap::new();
    for p in &pairs {
        *counts
            .entry((p.sep_arcsec / 10.0).floor() as usize)
            .or_insert(0usize) += 1;
    }
    let full: Vec<usize> = counts
        .iter()
        .filter(|(_, n)| **n >= 40)
        .map(|(k, _)| *k)
        .collect();
    assert!(full.len() >= 10 && full.len() < counts.len(), "{counts:?}");
    assert_eq!(bins.len(), full.len());
    for (b, k) in bins.iter().zip(&full) {
        assert_eq!(b.sep_lo_arcsec, *k as f64 * 10.0);
        assert_eq!(b.sep_hi_arcsec, b.sep_lo_arcsec + 10.0);
        assert_eq!(b.n_pairs, counts[k]);
    }
}

/// One star's centre thrown 200 mas off on one frame: each of its pairs leaves that frame out,
/// and its pairs' sigmas stay those of the clean run; clean Gaussian series lose almost nothing.
#[test]
fn a_bad_frame_of_one_star_is_left_out_of_its_pairs() {
    let (mut res, stars) = synthetic_run(30, 9);
    let params = Params {
        g_max: 12.0,
        ..Params::default()
    };
    let clean = pair_statistics(&res, &stars, 30, &params);
    let pair_frames: usize = clean.iter().map(|p| p.n_frames + p.n_rejected).sum();
    let lost: usize = clean.iter().map(|p| p.n_rejected).sum();
    assert!(
        (lost as f64) < 2e-3 * pair_frames as f64,
        "{lost} of {pair_frames} clean pair-frames lost"
    );
    let star = clean[0].a;
    let hit = res
        .iter_mut()
        .find(|r| r.source_id == star && r.frame == 7)
        .unwrap();
    hit.dxi_mas += 200.0;
    let dirty = pair_statistics(&res, &stars, 30, &params);
    let mut seen = 0;
    for (c, d) in clean.iter().zip(&dirty) {
        assert_eq!((c.a, c.b), (d.a, d.b));
        if c.a == star || c.b == star {
            seen += 1;
            assert!(
                d.n_rejected >= 1 && d.n_rejected <= c.n_rejected + 1,
                "{d:?}"
            );
            assert!(d.sigma_mas < 1.3 * c.sigma_mas, "{c:?} -> {d:?}");
        } else {
            assert_eq!(c, d);
        }
    }
    assert!(seen > 50, "{seen} pairs of the star");
}

/// The scalar form is the residual along the pair: an east-west pair whose residuals move only
/// north-south has no scatter in rho, all of it in eta.
#[test]
fn the_scalar_form_is_the_residual_along_the_pair() {
    let p = east_west_pair(30.0, |k| (0.0, if k % 2 == 0 { 3.0 } else { -3.0 }));
    assert!(p.sigma_rho_mas < 1e-9, "{p:?}");
    assert!(
        (p.sigma_eta_mas - 3.0 * (10f64 / 9.0).sqrt()).abs() < 1e-9,
        "{p:?}"
    );
}

/// The one pair of two G = 11 stars 0.01 deg of RA apart at `dec_deg`, over 10 frames on which
/// star 2 stays put and star 1 has the residual (dxi, deta) = `star1(k)` on frame k.
fn east_west_pair(dec_deg: f64, star1: impl Fn(usize) -> (f64, f64)) -> PairStat {
    let info = |ra_deg: f64| StarInfo {
        ra_deg,
        dec_deg,
        g_mag: 11.0,
    };
    let stars: HashMap<i64, StarInfo> = [(1, info(10.0)), (2, info(10.01))].into_iter().collect();
    let res: Vec<Residual> = (0..10)
        .flat_map(|k| {
            let (dxi, deta) = star1(k);
            [(1, dxi, deta), (2, 0.0, 0.0)].map(|(source_id, dxi_mas, deta_mas)| Residual {
                frame: k,
                source_id,
                dxi_mas,
                deta_mas,
            })
        })
        .collect();
    pair_statistics(&res, &stars, 10, &Params::default())[0]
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

/// The bins of the shipped M67 run (`data/golden/m67/premium.csv.gz`, 72 real frames).
fn m67_bins() -> Vec<Bin> {
    use std::io::Read;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/golden/m67/premium.csv.gz"
    );
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |k: usize| v[k].parse::<f64>().unwrap();
            Bin {
                sep_lo_arcsec: f(1),
                sep_hi_arcsec: f(2),
                n_pairs: v[3].parse().unwrap(),
                median_mas: f(4),
                err_mas: f64::NAN,
                mean_mas: f(5),
                median_xi_mas: f(6),
                median_eta_mas: f(7),
                median_rho_mas: f64::NAN,
                n_rejected: 0,
            }
        })
        .collect()
}

/// The test's own minimum of the same weighted chi2 (weights n / value^2): a dense grid, s_0 in
/// 2" steps over the bin centres' range and w in 1" steps from 1" to twice the span,
/// the two levels from their 2 x 2 normal equations at each node.
fn grid_minimum(bins: &[Bin]) -> f64 {
    let pts: Vec<(f64, f64, f64)> = bins
        .iter()
        .map(|b| {
            let x = 0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec);
            (
                x,
                b.median_mas,
                b.n_pairs as f64 / (b.median_mas * b.median_mas),
            )
        })
        .collect();
    let (lo, hi) = (pts[0].0, pts[pts.len() - 1].0);
    let mut best = f64::INFINITY;
    let mut s0 = lo;
    while s0 <= hi {
        let mut w = 1.0;
        while w <= 2.0 * (hi - lo) {
            let f: Vec<f64> = pts
                .iter()
                .map(|p| 1.0 / (1.0 + ((p.0 - s0) / w).exp()))
                .collect();
            let mut m = [[0.0; 2]; 2];
            let mut r = [0.0; 2];
            for (p, fi) in pts.iter().zip(&f) {
                let basis = [1.0 - fi, *fi];
                for i in 0..2 {
                    r[i] += p.2 * basis[i] * p.1;
                    for j in 0..2 {
                        m[i][j] += p.2 * basis[i] * basis[j];
                    }
                }
            }
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            if det.abs() > 1e-12 {
                let s_inf = (r[0] * m[1][1] - r[1] * m[0][1]) / det;
                let s_zero = (m[0][0] * r[1] - m[1][0] * r[0]) / det;
                let chi2: f64 = pts
                    .iter()
                    .zip(&f)
                    .map(|(p, fi)| p.2 * (p.1 - s_inf - (s_zero - s_inf) * fi).powi(2))
                    .sum();
                best = best.min(chi2);
            }
            w += 1.0;
        }
        s0 += 2.0;
    }
    best
}

/// Issue 12: on the real M67 bins the fit once stopped at S_0 0.00 mas, s_0 -240" (chi2 26.8
/// where a plain least-squares fit reaches 5.7). Now it finds the minimum a dense grid finds.
#[test]
fn the_m67_curve_reaches_the_minimum_of_an_independent_grid() {
    let bins = m67_bins();
    let fit = fit_curve(&bins).expect("a curve");
    let grid = grid_minimum(&bins);
    eprintln!("M67: {fit:?}; the test's grid minimum chi2 {grid:.4}");
    assert!(
        fit.chi2 <= grid * (1.0 + 1e-6),
        "chi2 {} vs grid {grid}",
        fit.chi2
    );
    let c = fit.curve;
    let centre = |b: &Bin| 0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec);
    let (first, last) = (&bins[0], bins.last().unwrap());
    assert!(
        c.s0_arcsec > centre(first) && c.s0_arcsec < centre(last),
        "{c:?}"
    );
    assert!(c.s_0_mas > 0.0 && c.s_0_mas < c.s_inf_mas, "{c:?}");
    // It describes the bins: the first within 5 %, the plateau (the last bin) within 3 %.
    let off = |b: &Bin| c.eval(centre(b)) / b.median_mas - 1.0;
    assert!(off(first).abs() < 0.05 && off(last).abs() < 0.03, "{c:?}");
}

/// Issue 12: flat bins (the demo's 5.2-5.9 mas) get no curve, and the reason says why; too few
/// bins likewise.
#[test]
fn flat_bins_and_too_few_bins_get_no_curve() {
    let mut rng = Pcg64::seed_from_u64(4);
    let noise = Normal::new(0.0, 0.15).unwrap();
    let flat: Vec<Bin> = (1..22)
        .map(|k| {
            let v = 5.5 + noise.sample(&mut rng);
            Bin {
                sep_lo_arcsec: 10.0 * k as f64,
                sep_hi_arcsec: 10.0 * (k + 1) as f64,
                n_pairs: 40,
                median_mas: v,
                err_mas: f64::NAN,
                mean_mas: v,
                median_xi_mas: v,
                median_eta_mas: v,
                median_rho_mas: f64::NAN,
                n_rejected: 0,
            }
        })
        .collect();
    let e = fit_curve(&flat).unwrap_err();
    assert!(matches!(e, NoCurve::Flat { .. }), "{e:?}");
    assert!(e.to_string().contains("flat"), "{e}");
    assert_eq!(fit_curve(&flat[..4]).unwrap_err(), NoCurve::TooFewBins(4));
    // The same bins on a logistic rise of 3 mas are a curve, found where it was put.
    let truth = Curve {
        s_inf_mas: 8.5,
        s_0_mas: 5.5,
        s0_arcsec: 80.0,
        w_arcsec: 20.0,
    };
    let rising: Vec<Bin> = flat
        .iter()
        .map(|b| {
            let s = 0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec);
            let v = b.median_mas - 5.5 + truth.eval(s);
            Bin {
                median_mas: v,
                ..*b
            }
        })
        .collect();
    let c = fit_curve(&rising).expect("a curve").curve;
    assert!(
        (c.s0_arcsec - 80.0).abs() < 10.0 && (c.s_inf_mas - 8.5).abs() < 0.3,
        "{c:?}"
    );
    // The same step the other way round (as a 2.4-m preset night's few wide bins once gave)
    // is no curve: the premium cannot fall with separation.
    let falling: Vec<Bin> = rising
        .iter()
        .map(|b| Bin {
            median_mas: 14.0 - b.median_mas,
            ..*b
        })
        .collect();
    let e = fit_curve(&falling).unwrap_err();
    assert!(matches!(e, NoCurve::Falls { .. }), "{e:?}");
}

/// (value, error) per bin over many nights: `error_coverage`, printed.
fn coverage(by_bin: &HashMap<usize, Vec<(f64, f64)>>) -> (usize, f64, f64) {
    let (n, std, within) = super::error_coverage(by_bin.values());
    eprintln!(
        "{n} bin-nights: std of the normalised deviations {std:.3}, {within:.3} within one error"
    );
    (n, std, within)
}

/// Issue 12: each bin's bootstrap error (frames drawn with replacement) against the spread of
/// that bin's median over 20 independent nights (same generator, other seeds), pooled over the
/// bins. Measured: the normalised deviations have a std of 0.71 and 84 % lie within one error,
/// so the errors are about 1.4 x the spread (conservative; docs/method/premium.md#bin-errors).
/// Asserted: never too small (coverage >= 68 %, std <= 1.1) and not more than twice too large.
#[test]
fn bootstrap_bin_errors_match_the_spread_over_nights() {
    let params = Params {
        g_max: 12.0,
        bootstrap: 100,
        ..Params::default()
    };
    let mut by_bin: HashMap<usize, Vec<(f64, f64)>> = HashMap::new();
    for seed in 0..20 {
        let (res, stars) = synthetic_run(30, 100 + seed);
        for b in run(&res, &stars, 30, &params).bins {
            assert!(b.err_mas > 0.0, "{b:?}");
            let k = (b.sep_lo_arcsec / params.bin_width_arcsec).round() as usize;
            by_bin.entry(k).or_default().push((b.median_mas, b.err_mas));
        }
    }
    let (n, std, within) = coverage(&by_bin);
    assert!(n >= 200, "{n} bin-nights");
    assert!((0.5..=1.1).contains(&std), "std {std}");
    assert!((0.68..=0.95).contains(&within), "coverage {within}");
}

/// The same night measured twice: `method` as generated (2 mas centering per axis), `reference`
/// with 1.5 mas more in quadrature, so every bin's paired difference is sqrt(2.5^2 - 2^2) =
/// 1.5 mas per star, whatever the image motion, which both share.
fn two_methods(seed: u64, extra_mas: f64) -> (Premium, Premium, Params) {
    let (res, stars) = synthetic_run(30, seed);
    let mut rng = Pcg64::seed_from_u64(seed + 1000);
    let extra = Normal::new(0.0, extra_mas).unwrap();
    let noisier: Vec<Residual> = res
        .iter()
        .map(|r| Residual {
            dxi_mas: r.dxi_mas + extra.sample(&mut rng),
            deta_mas: r.deta_mas + extra.sample(&mut rng),
            ..*r
        })
        .collect();
    let params = Params {
        g_max: 12.0,
        bootstrap: 100,
        ..Params::default()
    };
    let reference = run(&noisier, &stars, 30, &params);
    let method = run(&res, &stars, 30, &params);
    (reference, method, params)
}

#[test]
fn paired_difference_recovers_the_added_centering_error() {
    let (reference, method, params) = two_methods(21, 1.5);
    let d = paired(&reference, &method, 30, &params);
    assert_eq!(d.len(), method.bins.len());
    let mut all = Vec::new();
    for (x, b) in d.iter().zip(&method.bins) {
        assert_eq!(x.sep_lo_arcsec, b.sep_lo_arcsec);
        assert!(x.n_pairs <= b.n_pairs);
        if x.d2_mas2.is_finite() {
            all.push(x.d_center_mas());
            // One bin of ~20-60 pairs over 30 frames: d is good to ~25 %, and its error says so.
            assert!(
                (x.d_center_mas() - 1.5).abs() < 3.0 * x.d_err_mas + 0.1,
                "{x:?}"
            );
        }
    }
    assert!(all.len() >= 10, "{} bins with a difference", all.len());
    let med = crate::stats::median(&all);
    assert!(
        (med - 1.5).abs() < 0.15,
        "median d_center {med} over {all:?}"
    );
    // The shared motion (10 mas) cancels: each bin alone tells the methods apart.
    // The shared motion (10 mas) cancels pair by pair: each bin below 300" alone tells the
    // methods apart (measured z 4.5-11; the bins beyond, fewer pairs and more motion, 1.4-6).
    let z_min = d
        .iter()
        .filter(|x| x.sep_lo_arcsec < 300.0)
        .map(Difference::z)
        .fold(f64::INFINITY, f64::min);
    assert!(z_min > 4.0, "smallest z below 300\": {z_min}");
}

/// Two methods that differ only by noise of the same size: the differences scatter about zero
/// within their errors.
#[test]
fn paired_difference_of_equal_methods_is_within_its_errors() {
    let (reference, method, params) = two_methods(33, 0.0);
    let d = paired(&reference, &method, 30, &params);
    for x in d.iter().filter(|x| x.d2_mas2.is_finite()) {
        assert!(x.d2_mas2.abs() < 1e-9, "identical series: {x:?}");
    }
    // Independent noise of the same 1 mas on both sides: z mostly below 2.
    let (res, stars) = synthetic_run(30, 44);
    let add = |seed: u64| {
        let mut rng = Pcg64::seed_from_u64(seed);
        let n = Normal::new(0.0, 1.0).unwrap();
        res.iter()
            .map(|r| Residual {
                dxi_mas: r.dxi_mas + n.sample(&mut rng),
                deta_mas: r.deta_mas + n.sample(&mut rng),
                ..*r
            })
            .collect::<Vec<_>>()
    };
    let a = run(&add(1), &stars, 30, &params);
    let b = run(&add(2), &stars, 30, &params);
    let z: Vec<f64> = paired(&a, &b, 30, &params)
        .iter()
        .map(Difference::z)
        .filter(|z| z.is_finite())
        .collect();
    let within = z.iter().filter(|z| z.abs() < 2.0).count() as f64 / z.len() as f64;
    assert!(z.len() >= 10 && within >= 0.8, "{within} of {z:?}");
}

/// The paired differences' bootstrap errors against their spread over 20 nights (the generator
/// of `two_methods`, other seeds), pooled over the bins, as for the bins' own errors above.
/// Measured: 1191 bin-nights, std of the normalised deviations 1.13, 64 % within one error (the
/// issue-12 band is 60-80 %); the nights' stars differ, which the bootstrap over one night's
/// frames cannot see.
#[test]
fn paired_errors_match_the_spread_over_nights() {
    let mut by_bin: HashMap<usize, Vec<(f64, f64)>> = HashMap::new();
    for seed in 0..20 {
        let (reference, method, params) = two_methods(200 + seed, 1.5);
        for x in paired(&reference, &method, 30, &params) {
            if x.d2_mas2.is_finite() {
                let k = (x.sep_lo_arcsec / params.bin_width_arcsec).round() as usize;
                by_bin
                    .entry(k)
                    .or_default()
                    .push((x.d2_mas2, x.d2_err_mas2));
            }
        }
    }
    let (n, std, within) = coverage(&by_bin);
    assert!(n >= 200, "{n} bin-nights");
    assert!((0.8..=1.3).contains(&std), "std {std}");
    assert!((0.6..=0.8).contains(&within), "coverage {within}");
}

/// The curve's bootstrap errors: finite and positive, from most replicates, and a band that
/// holds the fitted curve.
#[test]
fn curve_errors_and_band_come_from_the_replicates() {
    let (res, stars) = synthetic_run(30, 11);
    let params = Params {
        bootstrap: 50,
        ..Params::default()
    };
    let p = run(&res, &stars, 30, &params);
    let fit = p.curve.expect("curve fitted");
    let e = p.curve_errors.expect("curve errors");
    eprintln!("{fit:?}\n{e:?}");
    assert_eq!(e.drawn, 50);
    assert!(e.fitted >= 25, "{} of 50 replicates fitted", e.fitted);
    for v in [e.s_0_mas, e.s_inf_mas, e.s0_arcsec, e.w_arcsec] {
        assert!(v.is_finite() && v > 0.0, "{e:?}");
    }
    // The levels are known to a few tenths of a mas, as the bins are.
    assert!(e.s_0_mas < 1.0 && e.s_inf_mas < 1.5, "{e:?}");
    assert_eq!(e.band.len(), 101);
    let inside = e
        .band
        .iter()
        .filter(|(s, lo, hi)| (*lo..=*hi).contains(&fit.curve.eval(*s)))
        .count();
    assert!(
        inside >= 80,
        "the fit inside the band at {inside} of 101 separations"
    );
}

/// Frames the reference's pairs leave out as outliers are left out of the pairs' differences
/// too: every star thrown +-2 arcsec (random) on frame 3 in the reference only changes no d2
/// beyond the loss of that frame, where keeping it would add ~(2000 mas)^2 / N to every pair.
#[test]
fn the_reference_outliers_stay_out_of_the_paired_difference() {
    let (res, stars) = synthetic_run(30, 61);
    let params = Params {
        g_max: 12.0,
        bootstrap: 0,
        ..Params::default()
    };
    let clean = run(&res, &stars, 30, &params);
    let mut rng = Pcg64::seed_from_u64(62);
    let kick = Normal::new(0.0, 2000.0).unwrap();
    let hit: Vec<Residual> = res
        .iter()
        .map(|r| Residual {
            dxi_mas: r.dxi_mas
                + if r.frame == 3 {
                    kick.sample(&mut rng)
                } else {
                    0.0
                },
            ..*r
        })
        .collect();
    let reference = run(&hit, &stars, 30, &params);
    let rejected = reference.pairs.iter().filter(|p| p.n_rejected > 0).count();
    assert!(
        rejected * 10 > reference.pairs.len() * 9,
        "{rejected} pairs clipped"
    );
    let d = paired(&reference, &clean, 30, &params);
    assert!(d.iter().filter(|d| d.d2_mas2.is_finite()).count() >= 10);
    for d in &d {
        // Identical series but for frame 3: d2 moves by the sampling of 29 frames instead of
        // 30, under a mas^2, where frame 3 kept would give hundreds.
        assert!(d.d2_mas2.is_nan() || d.d2_mas2.abs() < 1.0, "{d:?}");
    }
}

/// More than half the frames alike on an axis (a zero MAD) clip nothing on that axis: the
/// scatter of the rest is the pair's.
#[test]
fn a_zero_mad_clips_nothing() {
    let dxi = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, -0.5, 0.3, -0.3];
    let p = east_west_pair(0.0, |k| (dxi[k], 0.0));
    assert_eq!(p.n_rejected, 0, "{p:?}");
    assert!(p.sigma_xi_mas > 0.2, "{p:?}");
}
