//! The `center` stage on one frame: every requested method on the same detections.

use super::context::FrameContext;
use super::log::FrameLog;
use crate::center::{self, Center, FWHM_PER_SIGMA, Method, NoiseModel};
use crate::detect::DetectOutput;
use crate::image::Image;

/// The frame's noise for weights, S/N and the Cramer-Rao bound.
pub fn noise_model(ctx: &FrameContext) -> NoiseModel {
    match ctx.synthetic_sigma_b {
        Some(sb) => NoiseModel::synthetic(sb),
        None => NoiseModel {
            gain_e_per_adu: ctx.gain_e_per_adu.unwrap_or(1.0),
            read_noise_e: ctx.read_noise_e.unwrap_or(0.0),
            ..NoiseModel::default()
        },
    }
}

/// Centres of every detection by every method of `cp`, in method order.
pub fn center_all(
    image: &Image,
    det: &DetectOutput,
    ctx: &FrameContext,
    cp: &center::Params,
    log: &mut FrameLog,
) -> Result<Vec<Center>, String> {
    let sigma = det.fwhm_px / FWHM_PER_SIGMA;
    let noise = noise_model(ctx);
    let mut out = Vec::new();
    for &m in &cp.methods {
        let centers = match m {
            Method::Gauss | Method::Wgauss | Method::Moffat => {
                let one = center::Params {
                    methods: vec![m],
                    ..cp.clone()
                };
                center::run(image, &det.detections, sigma, &noise, &one)
                    .map_err(|e| e.to_string())?
            }
            Method::Epsf | Method::TrueEpsf => {
                return Err(format!("method `{}` is not wired yet", m.name()));
            }
        };
        let failed = centers
            .iter()
            .filter(|c| c.flags & crate::flags::FIT_FAILED != 0)
            .count();
        log.info(
            "center",
            format!(
                "{}: {} fitted, {failed} failed",
                m.name(),
                centers.len() - failed
            ),
        );
        out.extend(centers);
    }
    Ok(out)
}
