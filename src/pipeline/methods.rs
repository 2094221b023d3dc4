//! The `center` stage on one frame: every requested method on the same detections.

use std::path::Path;

use super::context::FrameContext;
use super::log::FrameLog;
use crate::center::epsf::{self, Candidate, EpsfFit};
use crate::center::{self, Center, Method, NoiseModel, bound};
use crate::detect::DetectOutput;
use crate::flags;
use crate::image::Image;
use crate::psf::FWHM_PER_SIGMA;
use crate::psf::PsfField;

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

/// Centres of every detection by every method of `cp`, in method order. ePSF products (table
/// FITS, sample counts, contour PNG, builder log) go into `products_dir`.
pub fn center_all(
    image: &Image,
    det: &DetectOutput,
    ctx: &FrameContext,
    cp: &center::Params,
    products_dir: &Path,
    log: &mut FrameLog,
) -> Result<Vec<Center>, String> {
    let sigma = ctx
        .sigma_override_px
        .unwrap_or(det.fwhm_px / FWHM_PER_SIGMA);
    let fwhm = ctx.fwhm_override_px.unwrap_or(det.fwhm_px);
    let noise = noise_model(ctx);
    let analytic = |m: Method| {
        let one = center::Params {
            methods: vec![m],
            ..cp.clone()
        };
        center::run(image, &det.detections, sigma, &noise, &one).map_err(|e| e.to_string())
    };
    // ePSF methods start from the G fit (science.md 4, step 3), or the detection where it failed.
    let gauss_start = if cp
        .methods
        .iter()
        .any(|m| matches!(m, Method::Epsf | Method::TrueEpsf))
    {
        Some(match cp.methods.contains(&Method::Gauss) {
            true => None,
            false => Some(analytic(Method::Gauss)?),
        })
    } else {
        None
    };
    let mut out: Vec<Center> = Vec::new();
    for &m in &cp.methods {
        let centers = match m {
            Method::Gauss | Method::Wgauss | Method::Moffat => analytic(m)?,
            Method::Loaded => {
                return Err(
                    "`loaded` is not a centering method: use the `load_centers` stage".into(),
                );
            }
            Method::Epsf | Method::TrueEpsf => {
                let g: &[Center] = match &gauss_start {
                    Some(Some(own)) => own,
                    _ => &out,
                };
                let candidates = candidates(det, g);
                let ep = &cp.epsf;
                let (fits, psf): (Vec<EpsfFit>, Option<std::sync::Arc<dyn PsfField>>) =
                    if m == Method::Epsf {
                        let (fits, field) = epsf::run_frame(
                            image,
                            &candidates,
                            fwhm,
                            sigma,
                            det.background.sigma_bg,
                            &noise,
                            ep,
                        )
                        .map_err(|e| format!("epsf: {e}"))?;
                        for w in field.warnings() {
                            log.warn("center", format!("epsf: {w}"));
                        }
                        std::fs::create_dir_all(products_dir)
                            .map_err(|e| format!("{}: {e}", products_dir.display()))?;
                        epsf::products::write_products(products_dir, m.name(), &field)
                            .map_err(|e| e.to_string())?;
                        (
                            fits,
                            Some(std::sync::Arc::new(field) as std::sync::Arc<dyn PsfField>),
                        )
                    } else {
                        let truth = ctx
                            .true_psf
                            .clone()
                            .ok_or("true_epsf needs a simulated frame (SIMPSF header keyword)")?;
                        let fp = ep.fit_params(sigma, &noise);
                        let stars: Vec<epsf::FitStar> = candidates
                            .iter()
                            .map(|c| epsf::FitStar {
                                x: c.x,
                                y: c.y,
                                background: c.background,
                            })
                            .collect();
                        let mut fits = epsf::fit_all(image, &stars, truth.as_ref(), &fp);
                        for (f, c) in fits.iter_mut().zip(&candidates) {
                            f.flags |= c.flags;
                        }
                        (fits, Some(truth))
                    };
                let rf = ep.fit_radius_sigma * sigma;
                fits.iter()
                    .zip(&det.detections)
                    .map(|(f, d)| {
                        to_center(
                            f,
                            d.id,
                            m,
                            fwhm,
                            rf,
                            &noise,
                            psf.as_deref(),
                            cp.crlb_background,
                        )
                    })
                    .collect()
            }
        };
        let failed = centers
            .iter()
            .filter(|c| c.flags & flags::FIT_FAILED != 0)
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

fn candidates(det: &DetectOutput, gauss: &[Center]) -> Vec<Candidate> {
    det.detections
        .iter()
        .map(|d| {
            let g = gauss.iter().find(|c| {
                c.method == Method::Gauss && c.star == d.id && c.flags & flags::FIT_FAILED == 0
            });
            let (x, y) = g.map_or((d.x, d.y), |c| (c.x, c.y));
            Candidate {
                x,
                y,
                flags: d.flags,
                background: None,
            }
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn to_center(
    f: &EpsfFit,
    star: usize,
    method: Method,
    fwhm_px: f64,
    fit_radius_px: f64,
    noise: &NoiseModel,
    psf: Option<&dyn PsfField>,
    crlb_background: bool,
) -> Center {
    let ok = f.flags & flags::FIT_FAILED == 0;
    let nan_unless = |v: f64| if ok { v } else { f64::NAN };
    let sky = noise.sky_at(f.background);
    let crlb = match (ok, psf) {
        (true, Some(field)) => bound::cramer_rao(
            field.at(f.x, f.y).as_ref(),
            f.x,
            f.y,
            f.flux,
            sky,
            noise,
            fit_radius_px,
            crlb_background,
        )
        .map_or(f64::NAN, |(sx, sy)| ((sx * sx + sy * sy) / 2.0).sqrt()),
        _ => f64::NAN,
    };
    Center {
        star,
        method,
        x: nan_unless(f.x),
        y: nan_unless(f.y),
        x_err: nan_unless(f.x_err),
        y_err: nan_unless(f.y_err),
        flux: f.flux,
        background: f.background,
        sigma_px: None,
        beta: None,
        fwhm_px,
        chi2_reduced: f.reduced_chi2,
        iterations: f.iterations,
        npix: f.n_pixels,
        flags: f.flags,
        snr: if ok {
            bound::predicted_snr(noise, f.flux, f.n_pixels, sky)
        } else {
            f64::NAN
        },
        crlb_px: crlb,
    }
}
