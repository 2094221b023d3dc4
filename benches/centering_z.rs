//! How close each centering method comes to the Cramer-Rao bound on simulated nights, as a new
//! user runs them: z = std(dx / sigma_CR) over isolated stars (1 = the bound of the generating
//! pixel-integrated profile with the background known, in a window of 6 FWHM: the
//! best any method can do), per S/N cut, with the
//! detection and centering defaults or the `[center]` table given in Z_CENTER.
//!
//!   cargo bench --bench centering_z                       # every case, defaults
//!   Z_CASES=2.4m-vary Z_CENTER='fit_radius_sigma = 3.5' cargo bench --bench centering_z
//!
//! Cases (preset + overrides, so that settings unlike the presets' are tried too): `1m` and
//! `2.4m` (the presets' frames, smaller), `1m-wide` (beta 2.2-2.6 on the 1-m frames), `2.4m-vary`
//! (FWHM and ellipticity +-25 % across the field), `1m-under` (FWHM 1.9-2.2 px). Z_FRAMES sets
//! the frames per case (default 3); Z_ALL=1 takes every star the detector left unflagged, isolated
//! or not; Z_WARN=1 prints the ePSF builds' warnings, Z_LOG=k the builder log of frame k,
//! Z_WORST=method the stars of that method with pulls over 6. Each case also counts the unflagged
//! detections of stars with S/N > 10 that a method left without a position. Figures:
//! docs/center.md#centering-against-the-bound.

use astroplate::center::{self, FrameNoise, Method, NoiseModel, SimulatedTruth};
use astroplate::detect;
use astroplate::image::Header;
use astroplate::simulate::night::{Night, NightConfig};
use astroplate::simulate::params::night_preset;
use astroplate::simulate::profile::disc_sum;

const METHODS: [Method; 5] = [
    Method::Gauss,
    Method::Wgauss,
    Method::Moffat,
    Method::Epsf,
    Method::TrueEpsf,
];
const SNR_CUTS: [f64; 3] = [50.0, 150.0, 400.0];
/// The bound's window radius (FWHM): wide enough that a larger one changes the bound by < 1 %.
const BOUND_WINDOW_FWHM: f64 = 6.0;

fn case(name: &str) -> Option<NightConfig> {
    let mut c = match name {
        "1m" | "1m-wide" | "1m-under" => night_preset("ynao-1m-m35")?,
        "2.4m" | "2.4m-vary" => night_preset("ynao-2.4m-ngc1664")?,
        _ => return None,
    };
    c.seed = 11;
    c.width = 1024;
    c.height = 1024;
    // The presets' star density on a quarter of the area.
    c.cluster.n_stars /= 4;
    match name {
        "1m-wide" => c.beta = [2.2, 2.6],
        "2.4m-vary" => c.psf_variation = 0.25,
        "1m-under" => {
            c.fwhm_px = [1.9, 2.2];
            c.cluster.n_stars = 290 / 4;
        }
        _ => {}
    }
    Some(c)
}

/// Per method and S/N cut, dx / sigma_CR of the isolated stars (both axes, each frame's mean
/// removed: an ePSF's centre convention is arbitrary).
type Pulls = Vec<[Vec<f64>; SNR_CUTS.len()]>;

fn run_case(name: &str, cfg: &NightConfig, params: &center::Params) -> Pulls {
    let night = Night::new(cfg).expect("night");
    let noise = NoiseModel {
        gain_e_per_adu: cfg.gain,
        read_noise_e: cfg.read_noise_e,
        sky_adu: None,
        quantisation_adu: center::bound::QUANTISATION_ADU,
    };
    let mut pulls: Pulls = METHODS.iter().map(|_| Default::default()).collect();
    let mut failed = vec![(0usize, 0usize); METHODS.len()];
    let mut unplaced = vec![(0usize, 0usize); METHODS.len()];
    for k in 0..cfg.frames {
        let fr = night.frame(k).expect("frame");
        let field = fr.profile.build().expect("profile");
        let truth = SimulatedTruth::from_header(&Header::from_cards(fr.cards.clone()))
            .expect("simulator header");
        let det = detect::run(
            &fr.image,
            Some(cfg.saturation_adu),
            &detect::Params::default(),
        )
        .expect("detect");
        let frame = FrameNoise {
            gain_e_per_adu: Some(cfg.gain),
            read_noise_e: Some(cfg.read_noise_e),
            truth: Some(&truth),
        };
        let out = center::run(&fr.image, &det, &frame, params).expect("center");
        for r in &out.reports {
            if let Some(e) = &r.unavailable {
                eprintln!("{name} frame {k}: {} unavailable: {e}", r.method.name());
            }
            if std::env::var("Z_WARN").is_ok() {
                for w in &r.warnings {
                    eprintln!("{name} frame {k}: {}: {w}", r.method.name());
                }
            }
        }
        if std::env::var("Z_LOG").is_ok_and(|f| f == k.to_string()) {
            for t in out.epsf.iter().flat_map(|e| e.tables()) {
                eprintln!("{}", t.log_text());
            }
        }
        // Issue 11's failure figure: unflagged detections with S/N > 10 of a star (one within
        // 1.5 px of a true position; the others are unflagged defects, which may not fit) left
        // without a position.
        let of_a_star: Vec<bool> = det
            .detections
            .iter()
            .map(|d| {
                fr.truth
                    .iter()
                    .any(|t| (t.x - 1.0 - d.x).hypot(t.y - 1.0 - d.y) < 1.5)
            })
            .collect();
        for (mi, &m) in METHODS.iter().enumerate() {
            let Some(cs) = out.centers.get(m) else {
                continue;
            };
            for ((d, c), &star) in det.detections.iter().zip(cs).zip(&of_a_star) {
                if star && d.flags & astroplate::flags::UNUSABLE == 0 && d.snr > 10.0 {
                    unplaced[mi].1 += 1;
                    if c.x.is_nan() {
                        unplaced[mi].0 += 1;
                        if std::env::var("Z_WARN").is_ok() {
                            let mut near: Vec<(f64, f64)> = fr
                                .truth
                                .iter()
                                .map(|t| ((t.x - 1.0 - d.x).hypot(t.y - 1.0 - d.y), t.flux))
                                .filter(|(r, _)| *r < 15.0)
                                .collect();
                            near.sort_by(|a, b| a.0.total_cmp(&b.0));
                            eprintln!(
                                "{name} frame {k} {}: no position at ({:.1}, {:.1}) S/N {:.0}: {}; true stars within 15 px (distance, flux): {near:.1?}",
                                m.name(),
                                d.x,
                                d.y,
                                d.snr,
                                astroplate::flags::describe(c.flags)
                            );
                        }
                    }
                }
            }
        }
        let fwhm = fr.profile.fwhm_px();
        let sigma = fwhm / 2.354_820_045;
        let t: Vec<(f64, f64, f64)> = fr
            .truth
            .iter()
            .map(|t| (t.x - 1.0, t.y - 1.0, t.flux))
            .collect();
        let r_iso = 3.5 * sigma;
        let isolated = |i: usize| {
            let (x, y, f) = t[i];
            let inside = x > 2.0 * fwhm
                && y > 2.0 * fwhm
                && x < (cfg.width as f64 - 2.0 * fwhm)
                && y < (cfg.height as f64 - 2.0 * fwhm);
            let alone = t.iter().enumerate().all(|(j, u)| {
                let d = (u.0 - x).hypot(u.1 - y);
                j == i || !((d < 2.0 * r_iso && u.2 > 0.01 * f) || (d < 4.0 * r_iso && u.2 > f))
            });
            // Z_ALL: every star the detector left unflagged, crowded or not (what a window's
            // neighbours cost).
            inside && (alone || std::env::var("Z_ALL").is_ok())
        };
        for (mi, &m) in METHODS.iter().enumerate() {
            let Some(cs) = out.centers.get(m) else {
                continue;
            };
            let mut per_cut: [Vec<f64>; SNR_CUTS.len()] = Default::default();
            for (d, c) in det.detections.iter().zip(cs) {
                // A star the detector flagged (cosmic, edge, neighbour...) is no failure of the
                // method's; with Z_ALL it is left out even when fitted. Failed fits of the
                // others are counted below.
                use astroplate::flags::{FIT_FAILED, UNUSABLE};
                let flagged = c.flags & UNUSABLE & !FIT_FAILED != 0;
                let failed_fit = c.flags & FIT_FAILED != 0;
                if flagged && (failed_fit || std::env::var("Z_ALL").is_ok()) {
                    continue;
                }
                let Some(i) = (0..t.len()).find(|&i| (t[i].0 - d.x).hypot(t[i].1 - d.y) < 1.5)
                else {
                    continue;
                };
                let (x, y, f) = t[i];
                if !isolated(i) || f * 4.0 > cfg.saturation_adu * fwhm * fwhm {
                    continue;
                }
                let psf = field.at(x, y);
                let rf = 2.5 * sigma;
                let snr = center::predicted_snr(
                    &noise,
                    f * disc_sum(psf.as_ref(), rf),
                    (std::f64::consts::PI * rf * rf).round() as usize,
                    cfg.sky_adu,
                );
                if snr <= SNR_CUTS[0] {
                    continue;
                }
                failed[mi].1 += 1;
                if c.x.is_nan() {
                    failed[mi].0 += 1;
                    continue;
                }
                let Some((bx, by)) = center::cramer_rao(
                    psf.as_ref(),
                    x,
                    y,
                    f,
                    cfg.sky_adu,
                    &noise,
                    BOUND_WINDOW_FWHM * fwhm,
                    false,
                ) else {
                    continue;
                };
                let pull = ((c.x - x) / bx).hypot((c.y - y) / by);
                if pull > 6.0 && std::env::var("Z_WORST").is_ok_and(|w| w == m.name()) {
                    let (dn, fr_n) = t
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != i)
                        .map(|(_, u)| ((u.0 - x).hypot(u.1 - y), u.2 / f))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .unwrap_or((f64::NAN, f64::NAN));
                    eprintln!(
                        "{name} frame {k} {}: pull {pull:.1} at ({x:.1}, {y:.1}) S/N {snr:.0} flags {:#x} chi2 {:.2}; nearest star {dn:.1} px, flux ratio {fr_n:.3}; dx {:.3} dy {:.3}",
                        m.name(),
                        c.flags,
                        c.chi2_reduced,
                        c.x - x,
                        c.y - y
                    );
                }
                for (ci, &cut) in SNR_CUTS.iter().enumerate() {
                    if snr > cut {
                        per_cut[ci].push((c.x - x) / bx);
                        per_cut[ci].push((c.y - y) / by);
                    }
                }
            }
            // x and y alternate: remove each axis's frame mean, taken over all the cut's stars
            // (S/N > 50) so that the brighter cuts with few stars per frame keep their scatter.
            let mean = |o: usize| {
                let s: Vec<f64> = per_cut[0].iter().skip(o).step_by(2).copied().collect();
                s.iter().sum::<f64>() / s.len().max(1) as f64
            };
            let (mx, my) = (mean(0), mean(1));
            for (ci, v) in per_cut.into_iter().enumerate() {
                pulls[mi][ci].extend(
                    v.iter()
                        .enumerate()
                        .map(|(j, p)| p - if j % 2 == 0 { mx } else { my }),
                );
            }
        }
    }
    for (mi, &m) in METHODS.iter().enumerate() {
        let (nu, n) = unplaced[mi];
        if n > 0 {
            eprintln!(
                "{name}: {} left {nu} of {n} unflagged S/N > 10 stars without a position ({:.2} %)",
                m.name(),
                100.0 * nu as f64 / n as f64
            );
        }
        let (nf, n) = failed[mi];
        if n > 0 {
            eprintln!(
                "{name}: {} failed on {nf} of {n} isolated S/N > 50 stars",
                m.name()
            );
        }
    }
    pulls
}

fn std(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|p| (p - m) * (p - m)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// 1.4826 x the median absolute deviation: the z of the bulk, beside `std`, which outliers (a
/// star hit by a cosmic ray, an unseen neighbour) can dominate.
fn robust_std(v: &[f64]) -> f64 {
    let med = |mut a: Vec<f64>| {
        a.sort_by(f64::total_cmp);
        a[a.len() / 2]
    };
    let m = med(v.to_vec());
    1.4826 * med(v.iter().map(|p| (p - m).abs()).collect())
}

fn main() {
    let cases =
        std::env::var("Z_CASES").unwrap_or_else(|_| "1m,2.4m,1m-wide,2.4m-vary,1m-under".into());
    let frames: usize = std::env::var("Z_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let mut params: center::Params = toml::from_str(&std::env::var("Z_CENTER").unwrap_or_default())
        .expect("Z_CENTER: a [center] table");
    params.methods = METHODS.to_vec();
    params.validate().expect("Z_CENTER");
    println!(
        "z = std, robust std (n = pulls, 2 per star)\ncase        method     S/N > 50             S/N > 150            S/N > 400"
    );
    for name in cases.split(',') {
        let Some(mut cfg) = case(name) else {
            eprintln!("unknown case {name}");
            continue;
        };
        cfg.frames = frames;
        let pulls = run_case(name, &cfg, &params);
        for (mi, &m) in METHODS.iter().enumerate() {
            let cells: Vec<String> = pulls[mi]
                .iter()
                .map(|v| match v.len() {
                    0..=9 => "      -           ".to_string(),
                    n => format!("{:5.2} {:5.2} ({n:4})", std(v), robust_std(v)),
                })
                .collect();
            println!("{name:<11} {:<10} {}", m.name(), cells.join("   "));
        }
    }
}
