//! Real frames: the eight overlapping 2MASS Ks atlas tiles towards M17 (shared/data/real). The
//! same star measured on two tiles must land on the same sky position through the tiles' WCS.

use super::*;
use crate::detect;
use crate::flags;
use crate::image::{Wcs, read_image};
use crate::testkit::shared_real;
use std::path::PathBuf;

/// (RA, Dec) in degrees and formal per-axis error in arcsec of the bright, unflagged gauss
/// centres of one tile.
fn tile_stars(path: &std::path::Path) -> Vec<(f64, f64, f64)> {
    let (img, header) = read_image(path, None).expect("tile reads");
    let wcs = Wcs::from_header(&header)
        .expect("WCS parses")
        .expect("tile has a WCS");
    let out = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let sigma = out.fwhm_px / FWHM_PER_SIGMA;
    let params = Params {
        methods: vec![Method::Gauss],
        ..Default::default()
    };
    let cs = run_analytic(
        &img,
        &out.detections,
        sigma,
        &NoiseModel::default(),
        &params,
    )
    .expect("center");
    let scale_arcsec = 3600.0 * wcs.cd[1][1].abs().max(wcs.cd[0][1].abs());
    out.detections
        .iter()
        .zip(&cs)
        .filter(|(d, c)| c.flags & !flags::WIDE_WINDOW == 0 && d.snr > 100.0)
        .map(|(_, c)| {
            let (ra, dec) = wcs.pixel_to_world(c.x, c.y);
            (
                ra,
                dec,
                c.x_err.hypot(c.y_err) / std::f64::consts::SQRT_2 * scale_arcsec,
            )
        })
        .collect()
}

/// The eight 2MASS tiles, in name order.
fn twomass_tiles() -> Vec<PathBuf> {
    let dir = shared_real().join("2mass_m17_ks_tiles_astropy_data");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tile folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".fits.gz"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 8);
    files
}

#[test]
fn twomass_tiles_agree_through_their_wcs() {
    let files = twomass_tiles();
    let tiles: Vec<Vec<(f64, f64, f64)>> = files.iter().map(|f| tile_stars(f)).collect();
    // Pairs of measurements of one star: offsets (mas) after removing each tile pair's mean
    // offset (the tiles' WCS zero points differ), and the formal errors predicted for them.
    let (mut resid2, mut formal2, mut raw2, mut n, mut pairs) = (0.0, 0.0, 0.0, 0usize, 0);
    let mut all: Vec<f64> = Vec::new();
    for a in 0..tiles.len() {
        for b in a + 1..tiles.len() {
            let mut d: Vec<(f64, f64, f64)> = Vec::new();
            for s in &tiles[a] {
                let cosd = s.1.to_radians().cos();
                let best = tiles[b]
                    .iter()
                    .map(|t| {
                        (
                            ((t.0 - s.0) * cosd * 3.6e6),
                            ((t.1 - s.1) * 3.6e6),
                            s.2.hypot(t.2),
                        )
                    })
                    .min_by(|p, q| p.0.hypot(p.1).total_cmp(&q.0.hypot(q.1)));
                if let Some(m) = best.filter(|m| m.0.hypot(m.1) < 1500.0) {
                    d.push(m);
                }
            }
            if d.len() < 5 {
                continue;
            }
            pairs += 1;
            let k = d.len() as f64;
            let mx = d.iter().map(|v| v.0).sum::<f64>() / k;
            let my = d.iter().map(|v| v.1).sum::<f64>() / k;
            for v in &d {
                resid2 += (v.0 - mx).powi(2) + (v.1 - my).powi(2);
                raw2 += v.0 * v.0 + v.1 * v.1;
                all.push(v.0 - mx);
                all.push(v.1 - my);
                formal2 += 2.0 * (v.2 * 1e3).powi(2);
            }
            n += d.len();
            eprintln!(
                "tiles {a}-{b}: {} common bright stars, mean offset ({mx:+.0}, {my:+.0}) mas",
                d.len()
            );
        }
    }
    // Per-axis rms of the two-tile difference.
    let rms = (resid2 / (2 * n) as f64).sqrt();
    let raw = (raw2 / (2 * n) as f64).sqrt();
    let formal = (formal2 / (2 * n) as f64).sqrt();
    all.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let mad_sigma = 1.4826 * all[all.len() / 2].abs();
    let p90 = all[all.len() * 9 / 10].abs();
    eprintln!(
        "robust per-axis sigma (1.4826 MAD) {mad_sigma:.0} mas, 90th percentile |d| {p90:.0} mas, max {:.0}",
        all[all.len() - 1].abs()
    );
    eprintln!(
        "{pairs} overlapping pairs, {n} common stars: per-axis rms {rms:.0} mas (raw {raw:.0}), \
         formal {formal:.0} mas"
    );
    assert!(pairs >= 6 && n >= 200, "pairs {pairs}, stars {n}");
    // Bound (docs/center.md): 2.5 x the formal error of a difference (48 mas measured), for the
    // atlas tiles are resampled co-adds whose correlated noise makes formal errors too small, and
    // the scans' SIN WCS leave tens of mas between tiles; the data's README reports 60-240 mas
    // pair scatter for all sep detections.
    assert!(rms < 120.0, "rms {rms} mas");
    assert!(mad_sigma < 90.0, "robust sigma {mad_sigma} mas");
    assert!(
        rms > formal,
        "scatter below the formal errors: {rms} vs {formal}"
    );
}

/// Per method, (fitted, eligible) over the unflagged detections with S/N > 20 of one tile, with
/// the default parameters.
fn tile_fit_counts(path: &std::path::Path, methods: &[Method]) -> Vec<(Method, usize, usize)> {
    let (img, _) = read_image(path, None).expect("tile reads");
    let det = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let params = Params {
        methods: methods.to_vec(),
        ..Default::default()
    };
    let out = run(&img, &det, &FrameNoise::default(), &params).expect("center");
    let eligible: Vec<usize> = det
        .detections
        .iter()
        .filter(|d| d.flags == 0 && d.snr > 20.0)
        .map(|d| d.id)
        .collect();
    methods
        .iter()
        .map(|&m| {
            let cs = out.centers.get(m).expect("method ran");
            let fitted = eligible
                .iter()
                .filter(|&&i| cs[i].flags & crate::flags::FIT_FAILED == 0)
                .count();
            (m, fitted, eligible.len())
        })
        .collect()
}

/// Issue 10's acceptance: with the default solver settings every method fits >= 90 % of the
/// unflagged stars with S/N > 20 on each 2MASS tile. Before the Moffat's (s, u = 1/beta) form
/// and the bounded, Nielsen-damped solver (docs/method/centering.md#solver) moffat fitted 56 of
/// the 1454 on the first tile, its beta creeping towards the old bound 50 for hundreds of
/// iterations; measured now: gauss, wgauss 96-99 %, moffat 94-97 %, epsf >= 99.8 % per tile.
#[test]
fn every_method_fits_the_bright_stars_of_the_twomass_tiles() {
    let files = twomass_tiles();
    let methods = [Method::Gauss, Method::Wgauss, Method::Moffat, Method::Epsf];
    for f in &files {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned());
        for (m, fitted, n) in tile_fit_counts(f, &methods) {
            let frac = fitted as f64 / n as f64;
            eprintln!(
                "{name:?} {}: {fitted} of {n} ({:.1} %)",
                m.name(),
                100.0 * frac
            );
            assert!(n > 1000, "{name:?}: only {n} eligible stars");
            assert!(frac >= 0.90, "{name:?} {}: {fitted} of {n}", m.name());
        }
    }
}
