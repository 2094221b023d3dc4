//! The ePSF of a group of ladder frames, built as the paper builds it: from a separate sampling
//! frame of the same profile and noise, through the pipeline's own path (detection, Gaussian
//! starts, sampling-star selection, builder and fiducial fallback of `center::run`). Only the
//! detections of the frame's own stars are candidates, as the paper builds from the stars it
//! made: on set 2 the matched filter also finds the edge of the R_s = 25 px truncation, a ring
//! 25-45 ADU high about 20 px from each bright star (docs/experiments.md), which no
//! real star has.

use std::sync::Arc;

use crate::center::epsf::FrameEpsf;
use crate::center::{self, FrameNoise, Method, SimulatedTruth};
use crate::detect::{self, DetectOutput};
use crate::image::Image;
use crate::simulate::paper::TruthStar;

/// What the build needs to know of the profile.
pub struct Profile {
    pub fwhm_px: f64,
    pub sigma_p_px: f64,
    pub sigma_b: f64,
}

impl Profile {
    /// What the simulator's header tells a run of the frame: sigma_P, the nominal FWHM and the
    /// Gaussian sigma_B (the generating profile is `true_epsf`'s, not the ePSF's).
    pub fn truth(&self) -> SimulatedTruth {
        SimulatedTruth {
            profile: None,
            sigma_p_px: Some(self.sigma_p_px),
            nominal_fwhm_px: Some(self.fwhm_px),
            gaussian_sigma_b_adu: Some(self.sigma_b),
        }
    }
}

/// The detections within 2 px of one of the frame's own stars, numbered afresh (centres are
/// indexed by detection id), and each one's index in `det`.
pub fn own_stars(det: &DetectOutput, stars: &[TruthStar]) -> (DetectOutput, Vec<usize>) {
    let own: Vec<usize> = (0..det.detections.len())
        .filter(|&i| {
            let d = &det.detections[i];
            stars.iter().any(|t| (t.x - d.x).hypot(t.y - d.y) <= 2.0)
        })
        .collect();
    let mut out = det.clone();
    out.detections = own
        .iter()
        .enumerate()
        .map(|(k, &i)| detect::Detection {
            id: k,
            ..det.detections[i].clone()
        })
        .collect();
    (out, own)
}

/// Builds the ePSF from `img`; the error is the builder's one line.
pub fn build(
    img: &Image,
    stars: &[TruthStar],
    profile: &Profile,
    r_f_sigma: f64,
    grid: [usize; 2],
    ovs: Option<usize>,
) -> Result<(Arc<FrameEpsf>, Vec<String>), String> {
    let all = detect::run(img, None, &detect_params(profile.fwhm_px)).map_err(|e| e.to_string())?;
    let (det, _) = own_stars(&all, stars);
    let truth = profile.truth();
    let mut params = center_params(r_f_sigma);
    params.methods = vec![Method::Epsf];
    params.epsf.grid.fiducials_x = grid[0];
    params.epsf.grid.fiducials_y = grid[1];
    params.epsf.ovs = ovs;
    let frame = FrameNoise {
        truth: Some(&truth),
        ..Default::default()
    };
    let out = center::run(img, &det, &frame, &params).map_err(|e| e.to_string())?;
    let report = &out.reports[0];
    match (&out.epsf, &report.unavailable) {
        (Some(e), None) => Ok((e.clone(), report.warnings.clone())),
        (_, Some(why)) => Err(why.to_string()),
        (None, None) => Err("no ePSF was built".into()),
    }
}

/// Detection as the paper's frames need it: the nominal FWHM.
pub fn detect_params(fwhm_px: f64) -> detect::Params {
    detect::Params {
        fwhm_px,
        ..Default::default()
    }
}

/// The paper's fitting choices: R_f = r_f_sigma sigma_P for every method and star, every pixel fitted,
/// no neighbour subtraction (the stars are isolated).
pub fn center_params(r_f_sigma: f64) -> center::Params {
    let mut p = center::Params {
        fit_radius_sigma: r_f_sigma,
        isolated_radius_sigma: 0.0,
        clip_hits: false,
        subtract_neighbours: false,
        ..Default::default()
    };
    p.epsf.fit_radius_sigma = Some(r_f_sigma);
    p.epsf.clip_hits = false;
    p
}
