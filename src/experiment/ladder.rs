//! The flux-ladder experiment (docs/experiments.md): for every set, profile, sigma_B,
//! R_f and sampling-star count, the ladder's frames made in memory, detected, centred by every
//! asked method on the same stars, and the x residuals against the truth reduced to a row per
//! level and method.

use std::sync::Arc;

use rayon::prelude::*;

use super::epsf_from::{self, Profile};
use super::predict::{self, Star};
use super::{Error, Params};
use crate::advise::{self, Setting};
use crate::center::epsf::{FitParams, FitStar, fit_all};
use crate::center::{self, FrameNoise, Method, NoiseModel};
use crate::detect::{self, DetectOutput};
use crate::flags;
use crate::lsq::Weighting;
use crate::lsq::linalg::{Matrix, lstsq_svd};
use crate::psf::PsfField;
use crate::simulate::PaperConfig;
use crate::simulate::ProfileSpec;
use crate::simulate::noise::derive_seed;
use crate::simulate::paper::{
    PaperFrameSpec, TruthStar, central_psf, frame, ladder, sampling_frame_of,
};
use crate::simulate::profile::paper_set2;

/// One level and method of one group.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub set: u8,
    pub profile_id: usize,
    pub fwhm_px: f64,
    pub sigma_p_px: f64,
    pub sigma_b: f64,
    pub r_f_sigma: f64,
    /// Stars of the sampling frame the ePSF was built from.
    pub sampling_stars: usize,
    /// Ladder level (None: an explicit `flux_adu`).
    pub k: Option<usize>,
    pub peak_adu: f64,
    pub flux_adu: f64,
    /// S/N in the R_f aperture (the ladder's stopping rule).
    pub snr: f64,
    pub method: Method,
    pub weights: Weighting,
    /// Stars every method fitted.
    pub n: usize,
    pub std_x: f64,
    pub std_x_err: f64,
    pub mean_x: f64,
    pub mean_x_err: f64,
    /// After the 30-constant mapping of measured onto true positions, frame by frame.
    pub std_x_mapped: Option<f64>,
    /// The mean left after a term linear in magnitude, fitted over the group's levels.
    pub mean_x_after_mag: Option<f64>,
    pub bound_x: f64,
    /// The linearised least-squares error of the method.
    pub lsq_x: f64,
    /// `auto` only: the settings it chose on the level's frames, with how many frames each.
    pub chosen: Vec<(Setting, usize)>,
}

/// One profile of a set, resolved.
struct Group {
    set: u8,
    pid: usize,
    spec: ProfileSpec,
    field: Arc<dyn PsfField>,
    sigma_p: f64,
    fwhm: f64,
    sigma_b: f64,
    seed: u64,
}

fn groups(p: &Params) -> Result<Vec<Group>, Error> {
    let mut out = Vec::new();
    for &set in &p.sets {
        let mut cfg = PaperConfig::preset(set, p.width, p.height)?;
        if set == 2
            && let Some(f) = &p.fwhm_px
        {
            cfg.profiles = f
                .iter()
                .map(|&f| ProfileSpec::Moffat(paper_set2(f)))
                .collect();
        }
        let sigma_b = p.sigma_b.clone().unwrap_or(cfg.sigma_b.clone());
        for (pid, spec) in cfg.profiles.iter().enumerate() {
            let field = spec.build()?;
            for &sb in &sigma_b {
                out.push(Group {
                    set,
                    pid,
                    spec: spec.clone(),
                    field: field.clone(),
                    sigma_p: cfg.sigma_p(pid)?,
                    fwhm: spec.fwhm_px(),
                    sigma_b: sb,
                    // From what the frames are, not where they stand in the lists, so that a
                    // file asking one profile or one sigma_B gets the frames of the whole set.
                    seed: derive_seed(
                        p.seed,
                        1_000_000_000 * set as u64
                            + 1000 * (1000.0 * spec.fwhm_px()).round() as u64
                            + sb.round() as u64,
                    ),
                });
            }
        }
    }
    Ok(out)
}

impl Group {
    fn spec(&self, p: &Params, flux: f64) -> PaperFrameSpec {
        let [gx, gy] = if self.set == 5 { [20, 18] } else { [15, 15] };
        PaperFrameSpec {
            profile: self.spec.clone(),
            profile_id: self.pid as u32,
            width: p.width,
            height: p.height,
            grid_x: gx,
            grid_y: gy,
            flux,
            sigma_b: self.sigma_b,
            noise_free: p.noise_free,
            ..Default::default()
        }
    }

    fn profile(&self) -> Profile {
        Profile {
            fwhm_px: self.fwhm,
            sigma_p_px: self.sigma_p,
            sigma_b: self.sigma_b,
        }
    }

    fn err(&self, what: impl Into<String>) -> Error {
        Error::Group {
            set: self.set,
            profile: self.pid,
            sigma_b: self.sigma_b,
            what: what.into(),
        }
    }
}

/// One level to measure: (k, peak, flux, S/N).
type Level = (Option<usize>, f64, f64, f64);

fn levels(p: &Params, g: &Group, r_f_px: f64) -> Vec<Level> {
    let psf = central_psf(g.field.as_ref(), p.width, p.height);
    let (ladder, _) = ladder(psf.as_ref(), r_f_px, g.sigma_b);
    match &p.flux_adu {
        Some(fluxes) => {
            let pmax = crate::simulate::profile::psi_max(psf.as_ref());
            fluxes
                .iter()
                .map(|&f| (None, f * pmax, f, f64::NAN))
                .collect()
        }
        None => ladder
            .into_iter()
            .filter(|l| p.levels.as_ref().is_none_or(|ks| ks.contains(&l.k)))
            .enumerate()
            .filter(|(i, _)| p.keeps_level(*i))
            .map(|(_, l)| (Some(l.k), l.peak, l.flux, l.snr))
            .collect(),
    }
}

/// Every method's x residual (and measured position) of the stars all methods fitted on one
/// frame, in method order.
struct FrameResiduals {
    dx: Vec<Vec<f64>>,
    mapped: Vec<Vec<f64>>,
    /// The setting `auto` chose on the frame.
    chosen: Option<Setting>,
}

/// Every row of the experiment, and a log line per group.
pub fn run(p: &Params) -> Result<(Vec<Row>, Vec<String>), Error> {
    let mut rows = Vec::new();
    let mut log = Vec::new();
    for g in groups(p)? {
        for &rf in &p.r_f_sigma {
            for &per_ovs in &p.sampling_stars_per_ovs {
                let (mut r, line) = group_rows(p, &g, rf, per_ovs)?;
                if p.magnitude_term {
                    magnitude_term(&mut r);
                }
                rows.extend(r);
                log.push(line);
            }
        }
    }
    Ok((rows, log))
}

fn group_rows(p: &Params, g: &Group, rf: f64, per_ovs: usize) -> Result<(Vec<Row>, String), Error> {
    let grid = p
        .epsf_grid
        .unwrap_or(if g.set == 5 { [3, 3] } else { [1, 1] });
    let ovs = p.ovs.unwrap_or(if g.fwhm < 2.5 { 6 } else { 4 });
    let n_sampling = per_ovs * ovs * grid[0] * grid[1];
    let profile = g.profile();
    let wants_e = p.methods.contains(&Method::Epsf);
    let built = if wants_e {
        let sspec = g.spec(p, 0.0);
        let (simg, truth_s) = sampling_frame_of(
            &sspec,
            n_sampling,
            derive_seed(g.seed, 1_000_000 + n_sampling as u64),
        )?;
        Some(
            epsf_from::build(&simg, &truth_s, &profile, rf, grid, Some(ovs))
                .map_err(|e| g.err(format!("ePSF from {n_sampling} sampling stars: {e}")))?,
        )
    } else {
        None
    };
    let levels = levels(p, g, rf * g.sigma_p);
    let jobs: Vec<(usize, usize)> = (0..levels.len())
        .flat_map(|l| (0..p.frames_per_level).map(move |r| (l, r)))
        .collect();
    let epsf: Option<Arc<dyn PsfField>> =
        built.as_ref().map(|(e, _)| e.clone() as Arc<dyn PsfField>);
    let frames: Vec<FrameResiduals> = jobs
        .par_iter()
        .map(|&(l, rep)| {
            let spec = g.spec(p, levels[l].2);
            let seed = derive_seed(
                g.seed,
                1000 * levels[l].0.unwrap_or(900 + l) as u64 + rep as u64,
            );
            measure_frame(p, g, &spec, seed, rf, epsf.as_deref())
        })
        .collect::<Result<_, Error>>()?;
    let mut rows = Vec::new();
    // The predictions' star: the frame centre's profile on the frames' own pedestal.
    let psf = central_psf(g.field.as_ref(), p.width, p.height);
    let pedestal = g.spec(p, 0.0).pedestal_adu;
    for (l, &(k, peak, flux, snr)) in levels.iter().enumerate() {
        let of_level: Vec<&FrameResiduals> = jobs
            .iter()
            .zip(&frames)
            .filter(|((jl, _), _)| *jl == l)
            .map(|(_, f)| f)
            .collect();
        let star = Star {
            psf: psf.as_ref(),
            flux,
            pedestal,
            sigma_b: g.sigma_b,
            poisson_sky: false,
            sigma_p: g.sigma_p,
            r_f_px: rf * g.sigma_p,
        };
        // Noise-free frames have no noise to predict.
        let bound = if p.noise_free {
            f64::NAN
        } else {
            predict::bound_x(&star)
        };
        for (mi, &m) in p.methods.iter().enumerate() {
            let dx: Vec<f64> = of_level
                .iter()
                .flat_map(|f| f.dx[mi].iter().copied())
                .collect();
            let (std, mean) = std_mean(&dx);
            let n = dx.len();
            let mapped = p.mapping.then(|| {
                let v: Vec<f64> = of_level
                    .iter()
                    .flat_map(|f| f.mapped[mi].iter().copied())
                    .collect();
                std_mean(&v).0
            });
            let chosen = match m {
                Method::Auto => tally(of_level.iter().filter_map(|f| f.chosen)),
                _ => Vec::new(),
            };
            // auto is predicted, bounded and labelled by the setting it chose most often at the
            // level.
            let (pm, w, star) = match (m, chosen.first()) {
                (Method::Auto, Some(&(s, _))) => (
                    s.method,
                    s.weights,
                    Star {
                        r_f_px: s.window_sigma * g.sigma_p,
                        ..star
                    },
                ),
                _ => (m, weighting(m, p.weights), star),
            };
            // auto's bound is that of the window it fitted in, as every row's is.
            let bound = match m {
                Method::Auto if !p.noise_free => predict::bound_x(&star),
                _ => bound,
            };
            let lsq = match pm {
                _ if p.noise_free => f64::NAN,
                Method::Gauss | Method::Wgauss => predict::gaussian_fit_x(&star, w),
                _ => predict::profile_fit_x(&star, w),
            };
            rows.push(Row {
                set: g.set,
                profile_id: g.pid,
                fwhm_px: g.fwhm,
                sigma_p_px: g.sigma_p,
                sigma_b: g.sigma_b,
                r_f_sigma: rf,
                sampling_stars: if wants_e { n_sampling } else { 0 },
                k,
                peak_adu: peak,
                flux_adu: flux,
                snr,
                method: m,
                weights: w,
                n,
                std_x: std,
                std_x_err: std / (2.0 * (n as f64 - 1.0)).sqrt(),
                mean_x: mean,
                mean_x_err: std / (n as f64).sqrt(),
                std_x_mapped: mapped,
                mean_x_after_mag: None,
                bound_x: bound,
                lsq_x: lsq,
                chosen,
            });
        }
    }
    let warn = built
        .as_ref()
        .map(|(_, w)| w.join("; "))
        .filter(|w| !w.is_empty())
        .map_or(String::new(), |w| format!(" (ePSF: {w})"));
    let line = format!(
        "set {} profile {} (FWHM {:.2} px) sigma_B {} R_f {} sigma_P: {} levels x {} frames{}{warn}",
        g.set,
        g.pid,
        g.fwhm,
        g.sigma_b,
        rf,
        levels.len(),
        p.frames_per_level,
        if wants_e {
            format!(", ePSF from {n_sampling} sampling stars")
        } else {
            String::new()
        },
    );
    Ok((rows, line))
}

/// gauss keeps unit weights; the other methods take the experiment's.
fn weighting(m: Method, w: Weighting) -> Weighting {
    if m == Method::Gauss {
        Weighting::Unit
    } else {
        w
    }
}

/// (x, y, fitted) of one detection by one method.
type Measured = (f64, f64, bool);

fn measure_frame(
    p: &Params,
    g: &Group,
    spec: &PaperFrameSpec,
    seed: u64,
    rf: f64,
    epsf: Option<&dyn PsfField>,
) -> Result<FrameResiduals, Error> {
    let (img, truth) = frame(spec, seed)?;
    let det = detect::run(&img, None, &epsf_from::detect_params(g.fwhm))
        .map_err(|e| g.err(e.to_string()))?;
    let noise = NoiseModel::synthetic(if p.noise_free { 0.0 } else { g.sigma_b });
    let dets = &det.detections;
    let analytic = |m: Method| {
        let mut cp = epsf_from::center_params(rf);
        cp.methods = vec![m];
        cp.weights = Some(weighting(m, p.weights));
        center::run_analytic(&img, dets, g.sigma_p, &noise, &cp).map_err(|e| g.err(e.to_string()))
    };
    let gauss = analytic(Method::Gauss)?;
    let starts: Vec<FitStar> = gauss
        .iter()
        .zip(dets)
        .map(|(c, d)| FitStar {
            x: if c.x.is_finite() { c.x } else { d.x },
            y: if c.y.is_finite() { c.y } else { d.y },
            background: None,
            flags: 0,
        })
        .collect();
    let mut fp = FitParams::new(rf * g.sigma_p);
    fp.noise = noise;
    fp.weighting = p.weights;
    // Per method, per detection.
    let mut measured: Vec<Vec<Measured>> = Vec::new();
    let mut chosen = None;
    for &m in &p.methods {
        let v: Vec<Measured> = match m {
            Method::Gauss => gauss
                .iter()
                .map(|c| (c.x, c.y, c.flags & flags::FIT_FAILED == 0))
                .collect(),
            Method::Auto => {
                let (centres, setting) = auto(&img, &det, &truth, g, rf)?;
                chosen = Some(setting);
                centres
            }
            // Refused by `Params::validate`; `analytic` says why should it come here.
            Method::Wgauss | Method::Moffat => analytic(m)?
                .iter()
                .map(|c| (c.x, c.y, c.flags & flags::FIT_FAILED == 0))
                .collect(),
            Method::Epsf => {
                let field = epsf.expect("built when epsf is asked");
                fit_all(&img, &starts, field, &fp)
                    .iter()
                    .map(|f| (f.x, f.y, f.ok()))
                    .collect()
            }
            Method::TrueEpsf => {
                // T: the exact profile and the exact background (docs/method/bounds.md).
                let known: Vec<FitStar> = starts
                    .iter()
                    .map(|s| FitStar {
                        background: Some(spec.pedestal_adu),
                        ..*s
                    })
                    .collect();
                fit_all(&img, &known, g.field.as_ref(), &fp)
                    .iter()
                    .map(|f| (f.x, f.y, f.ok()))
                    .collect()
            }
        };
        measured.push(v);
    }
    let mut matched: Vec<(usize, &TruthStar)> = Vec::new();
    for (i, d) in dets.iter().enumerate() {
        if let Some(t) = nearest(&truth, d.x, d.y, 2.0)
            && measured.iter().all(|m| m[i].2)
        {
            matched.push((i, t));
        }
    }
    let dx: Vec<Vec<f64>> = measured
        .iter()
        .map(|m| matched.iter().map(|&(i, t)| m[i].0 - t.x).collect())
        .collect();
    let mapped = if p.mapping {
        let half = p.width.max(p.height) as f64 / 2.0;
        let centre = ((p.width as f64 - 1.0) / 2.0, (p.height as f64 - 1.0) / 2.0);
        measured
            .iter()
            .map(|m| {
                let pos: Vec<(f64, f64)> = matched.iter().map(|&(i, _)| (m[i].0, m[i].1)).collect();
                let tx: Vec<f64> = matched.iter().map(|&(_, t)| t.x).collect();
                mapped_residuals(&pos, &tx, half, centre)
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(FrameResiduals { dx, mapped, chosen })
}

/// `auto` as a run applies it (docs/advise.md), on the frame's own stars (the rule
/// of every ePSF the experiment builds: set 2's truncation ring is detected too), with the
/// frame's sigma_P and Gaussian noise as the simulator's header would give them: centres by
/// detection, and the setting chosen.
fn auto(
    img: &crate::image::Image,
    det: &DetectOutput,
    truth: &[TruthStar],
    g: &Group,
    rf: f64,
) -> Result<(Vec<Measured>, Setting), Error> {
    let (own_det, own) = epsf_from::own_stars(det, truth);
    let sim = g.profile().truth();
    let noise = FrameNoise {
        gain_e_per_adu: None,
        read_noise_e: None,
        truth: Some(&sim),
    };
    let base = epsf_from::center_params(rf);
    let chosen = advise::centre(img, &own_det, &noise, &base, None)
        .map_err(|e| g.err(format!("auto: {e}")))?;
    let mut out = vec![(f64::NAN, f64::NAN, false); det.detections.len()];
    for (c, &i) in chosen.centres.iter().zip(&own) {
        out[i] = (c.x, c.y, c.flags & flags::FIT_FAILED == 0);
    }
    Ok((out, chosen.advice.choice.setting))
}

/// Each distinct setting with how many times it came, the most frequent first.
fn tally(settings: impl Iterator<Item = Setting>) -> Vec<(Setting, usize)> {
    let mut out: Vec<(Setting, usize)> = Vec::new();
    for s in settings {
        match out.iter_mut().find(|(t, _)| *t == s) {
            Some((_, n)) => *n += 1,
            None => out.push((s, 1)),
        }
    }
    out.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    out
}

fn nearest(truth: &[TruthStar], x: f64, y: f64, max_px: f64) -> Option<&TruthStar> {
    truth
        .iter()
        .map(|t| (t, (t.x - x).hypot(t.y - y)))
        .filter(|(_, d)| *d <= max_px)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(t, _)| t)
}

/// The x residuals after a least-squares mapping of measured onto true x by the 15 terms of
/// order <= 4 in normalised coordinates: the x half of the 30-constant plate model
/// (docs/method/plate.md#polynomial-orders).
pub fn mapped_residuals(
    meas: &[(f64, f64)],
    true_x: &[f64],
    half: f64,
    centre: (f64, f64),
) -> Vec<f64> {
    let terms: Vec<(i32, i32)> = (0..=4)
        .flat_map(|d| (0..=d).map(move |q| (d - q, q)))
        .collect();
    let rows = meas.len();
    if rows <= terms.len() {
        return vec![f64::NAN; rows];
    }
    let mut a = Matrix::zeros(rows, terms.len());
    let mut b = Matrix::zeros(rows, 1);
    for (k, &(x, y)) in meas.iter().enumerate() {
        let (u, v) = ((x - centre.0) / half, (y - centre.1) / half);
        for (c, &(p, q)) in terms.iter().enumerate() {
            a[(k, c)] = u.powi(p) * v.powi(q);
        }
        b[(k, 0)] = true_x[k] - x;
    }
    let Ok(coef) = lstsq_svd(a.clone(), b.clone(), 1e-12) else {
        return vec![f64::NAN; rows];
    };
    (0..rows)
        .map(|k| {
            let fit: f64 = (0..terms.len()).map(|c| a[(k, c)] * coef[(c, 0)]).sum();
            fit - b[(k, 0)]
        })
        .collect()
}

/// Per method, mean_x = a + b m over the group's levels (m = -2.5 log10 F, weights 1/mean_err^2),
/// as the plate's magnitude term would absorb it; what is left goes to `mean_x_after_mag`.
fn magnitude_term(rows: &mut [Row]) {
    let methods: Vec<Method> = rows.iter().map(|r| r.method).collect();
    for m in methods {
        let idx: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].method == m && rows[i].n > 1)
            .collect();
        if idx.len() < 3 {
            continue;
        }
        let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &i in &idx {
            let r = &rows[i];
            let w = 1.0 / r.mean_x_err.powi(2).max(1e-30);
            let x = -2.5 * r.flux_adu.log10();
            s += w;
            sx += w * x;
            sy += w * r.mean_x;
            sxx += w * x * x;
            sxy += w * x * r.mean_x;
        }
        let det = s * sxx - sx * sx;
        if det.abs() < 1e-300 {
            continue;
        }
        let b = (s * sxy - sx * sy) / det;
        let a = (sy - b * sx) / s;
        for &i in &idx {
            let x = -2.5 * rows[i].flux_adu.log10();
            rows[i].mean_x_after_mag = Some(rows[i].mean_x - (a + b * x));
        }
    }
}

/// (std, mean) with the n - 1 std; NaN for fewer than two values.
fn std_mean(v: &[f64]) -> (f64, f64) {
    let n = v.len();
    if n < 2 {
        return (f64::NAN, v.first().copied().unwrap_or(f64::NAN));
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (var.sqrt(), mean)
}
