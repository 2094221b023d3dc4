//! Every asked method on one frame's detections, ePSF included.

use std::sync::Arc;

use super::epsf::{self, Candidate, EpsfFit, FrameEpsf};
use super::{
    Center, Centers, Error, FWHM_PER_SIGMA, Method, NoiseModel, Params, SimulatedTruth, bound,
};
use crate::detect::DetectOutput;
use crate::flags;
use crate::image::Image;
use crate::psf::PsfField;

/// A frame's facts that centering needs besides its pixels and detections.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameNoise<'a> {
    pub gain_e_per_adu: Option<f64>,
    pub read_noise_e: Option<f64>,
    /// The simulator's header keys, when the frame is simulated.
    pub truth: Option<&'a SimulatedTruth>,
}

impl FrameNoise<'_> {
    /// The PSF sigma the fits use: the simulator's sigma_P on the paper's synthetic sets, else
    /// the frame's measured FWHM / 2.3548 (px).
    pub fn sigma_px(&self, measured_fwhm_px: f64) -> f64 {
        self.truth
            .and_then(|t| t.sigma_p_px)
            .unwrap_or(measured_fwhm_px / FWHM_PER_SIGMA)
    }

    /// The noise model for weights, S/N and the Cramer-Rao bound.
    pub fn model(&self) -> NoiseModel {
        match self.truth.and_then(|t| t.gaussian_sigma_b_adu) {
            Some(sb) => NoiseModel::synthetic(sb),
            None => NoiseModel {
                gain_e_per_adu: self.gain_e_per_adu.unwrap_or(1.0),
                read_noise_e: self.read_noise_e.unwrap_or(0.0),
                ..NoiseModel::default()
            },
        }
    }
}

/// One method's outcome on a frame.
#[derive(Debug)]
pub struct MethodReport {
    pub method: Method,
    pub fitted: usize,
    pub failed: usize,
    /// The ePSF builder's warnings (`epsf` only).
    pub warnings: Vec<String>,
    /// Why the method could not run on this frame (no ePSF could be built, no generating
    /// profile): it has no centres in [`FrameCenters::centers`], and the other methods are
    /// unaffected (docs/method/centering.md#failure-rules).
    pub unavailable: Option<Error>,
}

/// What [`run`] measured.
#[derive(Default)]
pub struct FrameCenters {
    pub centers: Centers,
    /// Per method, in method order.
    pub reports: Vec<MethodReport>,
    /// The ePSF built from the frame's stars (`epsf`), for its products.
    pub epsf: Option<Arc<FrameEpsf>>,
}

/// Centres every detection by every method of `params`, in method order. The ePSF methods start
/// from the Gaussian fit, or the detection where it failed (docs/method); the Gaussian fit is
/// made for them when `gauss` is not asked. A method that cannot run on this frame (too few
/// sampling stars for an ePSF, no generating profile for `true_epsf`) fails alone: its report
/// says why and it has no centres, the other methods' centres are kept
/// (docs/method/centering.md#failure-rules). Errors are bad parameters only.
pub fn run(
    image: &Image,
    det: &DetectOutput,
    frame: &FrameNoise,
    params: &Params,
) -> Result<FrameCenters, Error> {
    let truth = frame.truth;
    let sigma = frame.sigma_px(det.fwhm_px);
    let fwhm = truth.and_then(|t| t.nominal_fwhm_px).unwrap_or(det.fwhm_px);
    let noise = frame.model();
    let analytic = |m: Method| {
        let one = Params {
            methods: vec![m],
            ..params.clone()
        };
        let _timed = crate::timing::span(match m {
            Method::Gauss => "center: gauss",
            Method::Wgauss => "center: wgauss",
            _ => "center: moffat",
        });
        let mut centers = super::run_analytic(image, &det.detections, sigma, &noise, &one)?;
        let _refits = crate::timing::span("center: neighbour refits (analytic)");
        if params.subtract_neighbours {
            super::neighbours::refit_crowded(
                image,
                &det.detections,
                &mut centers,
                m,
                sigma,
                &noise,
                &one,
            );
        }
        Ok::<_, Error>(centers)
    };
    // The ePSF methods need the Gaussian fit before them; when `gauss` is not asked, or is
    // listed after an ePSF method, it is made here so that the method order changes nothing.
    let first_epsf = params.methods.iter().position(|m| m.is_epsf());
    let gauss_at = params.methods.iter().position(|&m| m == Method::Gauss);
    let own_gauss = match (first_epsf, gauss_at) {
        (Some(e), Some(g)) if g < e => None,
        (Some(_), _) => Some(analytic(Method::Gauss)?),
        (None, _) => None,
    };
    let mut out = FrameCenters {
        centers: Centers::default(),
        reports: Vec::new(),
        epsf: None,
    };
    for &m in &params.methods {
        let mut warnings = Vec::new();
        let measured: Result<Vec<Center>, Error> = match m {
            Method::Gauss | Method::Wgauss | Method::Moffat => Ok(analytic(m)?),
            Method::Auto => Err(Error::AutoIsAChoice),
            Method::Epsf | Method::TrueEpsf => {
                let g: &[Center] = match &own_gauss {
                    Some(own) => own,
                    None => out.centers.get(Method::Gauss).unwrap_or(&[]),
                };
                let _timed = crate::timing::span(match m {
                    Method::Epsf => "center: epsf",
                    _ => "center: true_epsf",
                });
                let candidates = candidates(det, g);
                let ep = &epsf::Params {
                    clip_hits: params.clip_hits,
                    ..params.epsf.clone()
                };
                // One window for T's fits, the neighbours' refits and the reported bound.
                let fp = ep.fit_params(fwhm, sigma, &noise);
                let fitted: Result<(Vec<EpsfFit>, Arc<dyn PsfField>), Error> = if m == Method::Epsf
                {
                    match epsf::run_frame(
                        image,
                        &candidates,
                        fwhm,
                        sigma,
                        det.background.sigma_bg,
                        &noise,
                        ep,
                    ) {
                        Ok((fits, field)) => {
                            warnings = field.warnings();
                            let field = Arc::new(field);
                            out.epsf = Some(field.clone());
                            Ok((fits, field as Arc<dyn PsfField>))
                        }
                        // The frame's stars cannot carry an ePSF: this method fails alone.
                        Err(e @ epsf::Error::Build(_)) => Err(Error::Epsf(e)),
                        Err(e) => return Err(e.into()),
                    }
                } else {
                    match truth.and_then(|t| t.profile.clone()) {
                        Some(profile) => {
                            let stars: Vec<epsf::FitStar> =
                                candidates.iter().map(epsf::FitStar::from).collect();
                            let mut fits = epsf::fit_all(image, &stars, profile.as_ref(), &fp);
                            for (f, c) in fits.iter_mut().zip(&candidates) {
                                f.flags |= c.flags;
                            }
                            Ok((fits, profile))
                        }
                        None => Err(Error::NoTrueProfile),
                    }
                };
                let rf = fp.fit_radius_px;
                fitted.map(|(mut fits, psf)| {
                    if params.subtract_neighbours {
                        super::neighbours::refit_crowded_epsf(
                            image,
                            &candidates,
                            &mut fits,
                            psf.as_ref(),
                            &fp,
                            fwhm,
                        );
                    }
                    fits.iter()
                        .zip(&det.detections)
                        .map(|(f, d)| {
                            to_center(
                                f,
                                d.id,
                                fwhm,
                                rf,
                                &noise,
                                psf.as_ref(),
                                params.crlb_background,
                            )
                        })
                        .collect()
                })
            }
        };
        match measured {
            Ok(centers) => {
                let failed = centers
                    .iter()
                    .filter(|c| c.flags & flags::FIT_FAILED != 0)
                    .count();
                out.reports.push(MethodReport {
                    method: m,
                    fitted: centers.len() - failed,
                    failed,
                    warnings,
                    unavailable: None,
                });
                out.centers.insert(m, centers);
            }
            Err(e) => out.reports.push(MethodReport {
                method: m,
                fitted: 0,
                failed: 0,
                warnings,
                unavailable: Some(e),
            }),
        }
    }
    Ok(out)
}

fn candidates(det: &DetectOutput, gauss: &[Center]) -> Vec<Candidate> {
    det.detections
        .iter()
        .map(|d| {
            let g = gauss.get(d.id).filter(|c| c.flags & flags::FIT_FAILED == 0);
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

fn to_center(
    f: &EpsfFit,
    star: usize,
    fwhm_px: f64,
    fit_radius_px: f64,
    noise: &NoiseModel,
    psf: &dyn PsfField,
    crlb_background: bool,
) -> Center {
    let ok = f.flags & flags::FIT_FAILED == 0;
    let nan_unless = |v: f64| if ok { v } else { f64::NAN };
    let sky = noise.sky_at(f.background);
    let crlb = match ok {
        true => bound::cramer_rao(
            psf.at(f.x, f.y).as_ref(),
            f.x,
            f.y,
            f.flux,
            sky,
            noise,
            fit_radius_px,
            crlb_background,
        )
        .map_or(f64::NAN, |(sx, sy)| ((sx * sx + sy * sy) / 2.0).sqrt()),
        false => f64::NAN,
    };
    Center {
        star,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect;
    use crate::simulate::profile::PixelGaussian;
    use crate::testkit::grid_frame;

    /// Four stars cannot carry an ePSF (`min_stars` = 5) and the frame is not simulated: epsf and
    /// true_epsf fail alone with their reasons, gauss keeps its centres, within 0.05 px of the
    /// truth (S/N ~ 400 stars: formal errors ~ 0.005 px).
    #[test]
    fn a_method_that_cannot_run_fails_alone() {
        let sigma = 1.5;
        let (img, truth) = grid_frame(&PixelGaussian::new(sigma), 2e5, 5.0, 2, 30.0, 7, true);
        let dparams = detect::Params {
            fwhm_px: FWHM_PER_SIGMA * sigma,
            ..Default::default()
        };
        let det = detect::run(&img, None, &dparams).expect("detect");
        assert_eq!(det.detections.len(), 4);
        let p = Params {
            methods: vec![Method::Gauss, Method::Epsf, Method::TrueEpsf],
            ..Default::default()
        };
        let out = run(&img, &det, &FrameNoise::default(), &p)
            .expect("a frame too poor for an ePSF still runs");
        let unavailable: Vec<(Method, String)> = out
            .reports
            .iter()
            .filter_map(|r| r.unavailable.as_ref().map(|e| (r.method, e.to_string())))
            .collect();
        assert_eq!(unavailable.len(), 2, "{unavailable:?}");
        assert_eq!(unavailable[0].0, Method::Epsf);
        assert!(
            unavailable[0].1.contains("4 sampling stars survive"),
            "{}",
            unavailable[0].1
        );
        assert_eq!(unavailable[1].0, Method::TrueEpsf);
        assert!(matches!(
            out.reports[2].unavailable,
            Some(Error::NoTrueProfile)
        ));
        assert!(out.centers.get(Method::Epsf).is_none());
        assert!(out.centers.get(Method::TrueEpsf).is_none());
        assert!(out.epsf.is_none());
        let g = out.centers.get(Method::Gauss).expect("gauss kept");
        assert_eq!(out.reports[0].fitted, 4);
        for c in g {
            let d = truth
                .iter()
                .map(|t| (c.x - t.0).hypot(c.y - t.1))
                .fold(f64::INFINITY, f64::min);
            assert!(d < 0.05, "star {}: {d} px from the truth", c.star);
        }
    }

    /// The ePSF starts from the Gaussian fit whether `gauss` is listed before or after it.
    #[test]
    fn the_epsf_centres_do_not_depend_on_the_method_order() {
        let sigma = 1.5;
        let (img, _) = grid_frame(&PixelGaussian::new(sigma), 2e5, 5.0, 12, 30.0, 11, true);
        let dparams = detect::Params {
            fwhm_px: FWHM_PER_SIGMA * sigma,
            ..Default::default()
        };
        let det = detect::run(&img, None, &dparams).expect("detect");
        let noise = FrameNoise {
            gain_e_per_adu: None,
            read_noise_e: None,
            truth: None,
        };
        let with = |methods: Vec<Method>| {
            let p = Params {
                methods,
                ..Default::default()
            };
            run(&img, &det, &noise, &p).expect("center")
        };
        let before = with(vec![Method::Gauss, Method::Epsf]);
        let after = with(vec![Method::Epsf, Method::Gauss]);
        let (a, b) = (
            before.centers.get(Method::Epsf).expect("epsf"),
            after.centers.get(Method::Epsf).expect("epsf"),
        );
        assert!(a.iter().filter(|c| c.x.is_finite()).count() > 100);
        for (p, q) in a.iter().zip(b) {
            assert_eq!(p.x.to_bits(), q.x.to_bits(), "star {}", p.star);
            assert_eq!(p.y.to_bits(), q.y.to_bits(), "star {}", p.star);
        }
    }
}
