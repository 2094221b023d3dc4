//! The pixel-phase experiment (docs/experiments.md#keys): noise-free set-2 Moffat
//! beta = 1.2 stars scanned in x phase over [-1/2, 1/2) at y phase 0, fitted by G (unit
//! weights, the bias of docs/method/centering.md's item 4) and by E, built from a noisy
//! sampling frame as in the ladder (ovs 6 below FWHM 2.5) and fitted with its annulus background
//! as in the ladder, and T (true profile and background) for reference.

use rayon::prelude::*;

use super::epsf_from::{self, Profile};
use super::{Error, Params};
use crate::center::epsf::{FitParams, FitStar, fit_all};
use crate::center::{self, Method, NoiseModel};
use crate::detect::Detection;
use crate::flags;
use crate::image::Image;
use crate::psf::{Constant, Epsf, PsfField};
use crate::simulate::ProfileSpec;
use crate::simulate::noise::derive_seed;
use crate::simulate::paper::{PaperFrameSpec, sampling_frame_of};
use crate::simulate::profile::{Moffat, paper_set2, psi_max, sigma_p};
use crate::simulate::render::{Placed, add_star};

/// The bias of one method at one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub fwhm_px: f64,
    pub sigma_p_px: f64,
    pub method: Method,
    pub phase: f64,
    /// x_meas - x_true, less the method's mean over phase (E's origin convention, a constant).
    pub bias_px: f64,
    /// That mean.
    pub offset_px: f64,
}

/// Pixels between the scanned stars: the R_s = 25 px truncation discs do not touch.
const CELL: f64 = 52.0;
const PEDESTAL: f64 = 1000.0;

pub fn run(p: &Params) -> Result<(Vec<Row>, Vec<String>), Error> {
    let fwhms = p
        .fwhm_px
        .clone()
        .unwrap_or(vec![2.0, 2.25, 2.5, 3.0, 4.0, 5.0]);
    let rf_sigma = p.r_f_sigma[0];
    let results: Vec<(Vec<Row>, String)> = fwhms
        .par_iter()
        .enumerate()
        .map(|(i, &fwhm)| scan(p, fwhm, rf_sigma, derive_seed(p.seed, i as u64)))
        .collect::<Result<_, Error>>()?;
    let mut rows = Vec::new();
    let mut log = Vec::new();
    for (r, l) in results {
        rows.extend(r);
        log.push(l);
    }
    Ok((rows, log))
}

fn scan(p: &Params, fwhm: f64, rf_sigma: f64, seed: u64) -> Result<(Vec<Row>, String), Error> {
    let shape = paper_set2(fwhm);
    let psf = Moffat::new(shape);
    let sp = sigma_p(&psf, fwhm);
    let rf = rf_sigma * sp;
    let n = p.phases;
    let flux = p.peak_adu / psi_max(&psf);
    let phases: Vec<f64> = (0..n).map(|k| -0.5 + k as f64 / n as f64).collect();
    let truth: Vec<(f64, f64)> = phases
        .iter()
        .enumerate()
        .map(|(k, ph)| (CELL / 2.0 + CELL * k as f64 + ph, CELL / 2.0))
        .collect();
    let (w, h) = ((CELL as usize) * n, CELL as usize);
    let mut img = Image::filled(w, h, PEDESTAL);
    for &(x, y) in &truth {
        add_star(
            &mut img.data,
            w,
            h,
            &Placed {
                x,
                y,
                flux,
                psf: &psf,
            },
            0.0,
        );
    }
    let noise = NoiseModel::synthetic(0.0);
    let dets: Vec<Detection> = truth
        .iter()
        .enumerate()
        .map(|(id, &(x, y))| Detection {
            id,
            x: x.round(),
            y,
            flux,
            peak: p.peak_adu,
            background: PEDESTAL,
            npix: 0,
            segment: id,
            flags: 0,
            snr: f64::INFINITY,
        })
        .collect();
    let mut cp = epsf_from::center_params(rf_sigma);
    cp.methods = vec![Method::Gauss];
    cp.weights = Some(crate::lsq::Weighting::Unit);
    let failed = |what: String| Error::Scan { fwhm, what };
    let g =
        center::run_analytic(&img, &dets, sp, &noise, &cp).map_err(|e| failed(e.to_string()))?;
    let mut out: Vec<(Method, Vec<f64>)> = vec![(
        Method::Gauss,
        g.iter()
            .zip(&truth)
            .map(|(c, t)| {
                if c.flags & flags::FIT_FAILED == 0 {
                    c.x - t.0
                } else {
                    f64::NAN
                }
            })
            .collect(),
    )];
    let starts: Vec<FitStar> = truth
        .iter()
        .map(|&(x, y)| FitStar {
            x: x + 0.1,
            y: y - 0.1,
            background: Some(PEDESTAL),
            flags: 0,
        })
        .collect();
    let fp = FitParams::new(rf);
    let mut note = String::new();
    if p.methods.contains(&Method::Epsf) {
        let ovs = p.ovs.unwrap_or(if fwhm < 2.5 { 6 } else { 4 });
        let stars = p.sampling_stars_per_ovs[0] * ovs;
        let spec = PaperFrameSpec {
            profile: ProfileSpec::Moffat(shape),
            sigma_b: 1.0,
            ..Default::default()
        };
        let (simg, truth_s) = sampling_frame_of(&spec, stars, seed)?;
        let profile = Profile {
            fwhm_px: fwhm,
            sigma_p_px: sp,
            sigma_b: 1.0,
        };
        let (built, _) = epsf_from::build(&simg, &truth_s, &profile, rf_sigma, [1, 1], Some(ovs))
            .map_err(|e| failed(format!("ePSF: {e}")))?;
        // E takes its background from the annulus, as the table it was built with did (on
        // beta = 1.2 wings the annulus holds light: the true pedestal would not match the table).
        let annulus: Vec<FitStar> = starts
            .iter()
            .map(|s| FitStar {
                background: None,
                ..*s
            })
            .collect();
        let field: &dyn PsfField = built.as_ref();
        out.push((
            Method::Epsf,
            residuals(&fit_all(&img, &annulus, field, &fp), &truth),
        ));
        note = format!(", ePSF at ovs {ovs} from {stars} sampling stars (sigma_B 1)");
    }
    if p.methods.contains(&Method::TrueEpsf) {
        let field = Constant(std::sync::Arc::new(psf.clone()) as std::sync::Arc<dyn Epsf>);
        out.push((
            Method::TrueEpsf,
            residuals(&fit_all(&img, &starts, &field, &fp), &truth),
        ));
    }
    let mut rows = Vec::new();
    let mut summary = Vec::new();
    for (m, d) in out {
        let ok: Vec<f64> = d.iter().copied().filter(|v| v.is_finite()).collect();
        // G's bias is odd in phase: its mean is zero by symmetry; E's constant is its origin.
        let offset = if m == Method::Gauss {
            0.0
        } else {
            ok.iter().sum::<f64>() / ok.len().max(1) as f64
        };
        let max = ok.iter().fold(0.0f64, |a, v| a.max((v - offset).abs()));
        let rms =
            (ok.iter().map(|v| (v - offset).powi(2)).sum::<f64>() / ok.len().max(1) as f64).sqrt();
        summary.push(format!("{} max {max:.5} rms {rms:.5}", m.name()));
        for (ph, v) in phases.iter().zip(&d) {
            rows.push(Row {
                fwhm_px: fwhm,
                sigma_p_px: sp,
                method: m,
                phase: *ph,
                bias_px: v - offset,
                offset_px: offset,
            });
        }
    }
    Ok((
        rows,
        format!(
            "FWHM {fwhm} (sigma_P {sp:.4}, R_f {rf:.3} px), {n} phases: {}{note}",
            summary.join(", ")
        ),
    ))
}

fn residuals(fits: &[crate::center::epsf::EpsfFit], truth: &[(f64, f64)]) -> Vec<f64> {
    fits.iter()
        .zip(truth)
        .map(|(f, t)| if f.ok() { f.x - t.0 } else { f64::NAN })
        .collect()
}
