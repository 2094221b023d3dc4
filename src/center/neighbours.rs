//! Neighbours subtracted before a crowded star is fitted again (docs/method/centering.md#neighbours).
//!
//! After the first pass every fitted star of a method is a model: its flux times its fitted
//! profile. All of them are subtracted from a copy of the frame; a star with a neighbour whose
//! model reaches its window is then fitted again on that copy with its own model added back, so
//! that the fit sees the star and the noise but not the neighbours' light. Stars without such a
//! neighbour keep their first fit to the last digit.

use super::{Center, Method, NoiseModel, Params, center_one};
use crate::detect::Detection;
use crate::flags;
use crate::image::Image;
use crate::lsq::Scratch;
use crate::lsq::window::disc;
use crate::psf::{Epsf, PsfField};
use std::sync::Arc;

use super::epsf::{Candidate, EpsfFit, FitParams, fit_star};

use super::bound::{SampledGaussian, SampledMoffat};

/// A fitted star as a model of its light.
struct Model {
    x: f64,
    y: f64,
    flux: f64,
    profile: Arc<dyn Epsf>,
}

impl Model {
    /// The star's light: its own fitted Moffat, or, for a Gaussian fit, the frame's Moffat
    /// `wings` (r0, beta) scaled to the fitted peak, since a Gaussian has no wings and the
    /// wings are what reaches a neighbour's window; the Gaussian itself without them.
    fn of(c: &Center, wings: Option<(f64, f64)>) -> Option<Model> {
        if !is_model(c) {
            return None;
        }
        let (profile, flux): (Arc<dyn Epsf>, f64) = match (c.sigma_px, c.beta, wings) {
            (Some(s), _, Some((r0, beta))) => {
                let peak = c.flux / (2.0 * std::f64::consts::PI * s * s);
                let flux = peak * std::f64::consts::PI * r0 * r0 / (beta - 1.0);
                (Arc::new(SampledMoffat { r0, beta }), flux)
            }
            (Some(sigma), _, None) => (Arc::new(SampledGaussian { sigma }), c.flux),
            (None, Some(beta), _) if beta.is_finite() && beta > 1.0 => (
                Arc::new(SampledMoffat {
                    r0: moffat_r0(c.fwhm_px, beta),
                    beta,
                }),
                c.flux,
            ),
            (None, _, _) => (
                Arc::new(SampledGaussian {
                    sigma: c.fwhm_px / crate::psf::FWHM_PER_SIGMA,
                }),
                c.flux,
            ),
        };
        Some(Model {
            x: c.x,
            y: c.y,
            flux,
            profile,
        })
    }

    /// Adds `sign` times the model to `img` within `radius` of its centre.
    fn paint(&self, img: &mut Image, radius: f64, sign: f64) {
        let (w, h) = (img.width as i64, img.height as i64);
        // An ePSF is zero beyond its support: no need to evaluate it there.
        let radius = radius.min(self.profile.support_radius());
        for (i, j, dx, dy) in disc(self.x, self.y, radius) {
            if i >= 0 && j >= 0 && i < w && j < h {
                img.data[j as usize * img.width + i as usize] +=
                    sign * self.flux * self.profile.value(dx, dy);
            }
        }
    }
}

/// Whether a first-pass centre is a star whose light can be modelled: a fit that succeeded, not
/// on a cosmic ray, and not saturated (a saturated core's fitted peak is too low for its wings).
fn is_model(c: &Center) -> bool {
    let not_a_model = flags::FIT_FAILED | flags::COSMIC | flags::SATURATED;
    c.flags & not_a_model == 0 && c.flux > 0.0 && c.x.is_finite()
}

/// r0 of a Moffat of this FWHM and beta: FWHM = 2 r0 sqrt(2^(1/beta) - 1).
fn moffat_r0(fwhm_px: f64, beta: f64) -> f64 {
    fwhm_px / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt())
}

/// The stars measured for the frame's wings: the brightest usable ones.
const WING_STARS: usize = 30;

/// The frame's Moffat (r0, beta): the medians of Moffat fits of its brightest usable stars of
/// `centers`. None with fewer than 5 such fits or a Gaussian-like median (beta > 20).
fn frame_wings(
    image: &Image,
    detections: &[Detection],
    centers: &[Center],
    frame_sigma_px: f64,
    noise: &NoiseModel,
    params: &Params,
) -> Option<(f64, f64)> {
    let mut bright: Vec<usize> = (0..centers.len())
        .filter(|&k| centers[k].flags & flags::UNUSABLE == 0 && centers[k].flux > 0.0)
        .collect();
    bright.sort_by(|&a, &b| centers[b].flux.total_cmp(&centers[a].flux));
    let mut scratch = Scratch::default();
    let (mut betas, mut fwhms) = (Vec::new(), Vec::new());
    for &k in bright.iter().take(WING_STARS) {
        let c = center_one(
            image,
            &detections[k],
            Method::Moffat,
            frame_sigma_px,
            noise,
            params,
            params.fit_radius_sigma,
            &mut scratch,
        );
        if let Some(beta) = c
            .beta
            .filter(|b| c.flags & flags::FIT_FAILED == 0 && b.is_finite())
        {
            betas.push(beta);
            fwhms.push(c.fwhm_px);
        }
    }
    let beta = crate::stats::median(&betas);
    let fwhm = crate::stats::median(&fwhms);
    (betas.len() >= 5 && beta > 1.0 && beta <= 20.0 && fwhm > 0.0)
        .then(|| (moffat_r0(fwhm, beta), beta))
}

/// Refits, on the frame with the neighbours' models subtracted, every star of `centers` (one
/// analytic method's first pass, aligned with `detections`) that has a neighbour within the
/// reach of its window, failed first fits included; flags the refitted ones
/// `NEIGHBOURS_SUBTRACTED`. A refit that fails keeps the first fit (or failure).
pub fn refit_crowded(
    image: &Image,
    detections: &[Detection],
    centers: &mut [Center],
    method: Method,
    frame_sigma_px: f64,
    noise: &NoiseModel,
    params: &Params,
) {
    let fwhm = crate::psf::FWHM_PER_SIGMA * frame_sigma_px;
    let window = params.fit_radius_sigma * frame_sigma_px;
    // A model is painted out to where a star of the frame's width has < 1e-3 of its peak
    // (Gaussian) or its Moffat wings are a few percent of the window's light.
    let reach = 2.0 * fwhm + window;
    // A star whose first fit failed is tried again too, at its detection (a neighbour may have
    // made it fail), unless its detection is a cosmic ray or saturated, which no neighbour
    // explains.
    let hopeless = flags::COSMIC | flags::SATURATED;
    let at: Vec<(f64, f64)> = (0..centers.len())
        .map(|k| match is_model(&centers[k]) {
            true => (centers[k].x, centers[k].y),
            false => (detections[k].x, detections[k].y),
        })
        .collect();
    let modelled: Vec<bool> = centers.iter().map(is_model).collect();
    let crowded = crowded(&at, &modelled, window + reach, |k| {
        modelled[k] || detections[k].flags & hopeless == 0
    });
    if crowded.is_empty() {
        return;
    }
    let wings = match method {
        Method::Gauss | Method::Wgauss => {
            frame_wings(image, detections, centers, frame_sigma_px, noise, params)
        }
        _ => None,
    };
    let models: Vec<Option<Model>> = centers.iter().map(|c| Model::of(c, wings)).collect();
    let mut residual = subtracted(image, &models, reach);
    let mut scratch = Scratch::default();
    for k in crowded {
        let own = &models[k];
        if let Some(m) = own {
            m.paint(&mut residual, reach, 1.0);
        }
        let again = center_one(
            &residual,
            &detections[k],
            method,
            frame_sigma_px,
            noise,
            params,
            params.fit_radius_sigma,
            &mut scratch,
        );
        if let Some(m) = own {
            m.paint(&mut residual, reach, -1.0);
        }
        if again.flags & flags::FIT_FAILED == 0 {
            centers[k] = Center {
                flags: again.flags | flags::NEIGHBOURS_SUBTRACTED,
                ..again
            };
        }
    }
    give_back(residual);
}

/// The stars `eligible` among `at` that have a modelled neighbour within `radius`.
fn crowded(
    at: &[(f64, f64)],
    modelled: &[bool],
    radius: f64,
    eligible: impl Fn(usize) -> bool,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..at.len()).filter(|&k| modelled[k]).collect();
    order.sort_by(|&a, &b| at[a].0.total_cmp(&at[b].0));
    (0..at.len())
        .filter(|&k| eligible(k))
        .filter(|&k| {
            let (x, y) = at[k];
            let lo = order.partition_point(|&l| at[l].0 < x - radius);
            order[lo..]
                .iter()
                .take_while(|&&l| at[l].0 <= x + radius)
                .any(|&l| l != k && (at[l].0 - x).hypot(at[l].1 - y) < radius)
        })
        .collect()
}

thread_local! {
    /// The frame-sized copy the neighbours are subtracted from, kept per thread between frames
    /// and methods: a fresh copy of a 2048^2 frame faults in 32 MiB each time
    /// (docs/performance.md). Every pixel is overwritten before it is read.
    static RESIDUAL: std::cell::RefCell<Image> = std::cell::RefCell::new(Image::filled(0, 0, 0.0));
}

/// A copy of `image` with every model subtracted out to `reach` of its centre, in this thread's
/// buffer; `give_back` returns it.
fn subtracted(image: &Image, models: &[Option<Model>], reach: f64) -> Image {
    let mut residual =
        RESIDUAL.with(|r| std::mem::replace(&mut *r.borrow_mut(), Image::filled(0, 0, 0.0)));
    residual.width = image.width;
    residual.height = image.height;
    residual.data.clear();
    residual.data.extend_from_slice(&image.data);
    residual.mask.clear();
    residual.mask.extend_from_slice(&image.mask);
    for m in models.iter().flatten() {
        m.paint(&mut residual, reach, -1.0);
    }
    residual
}

fn give_back(residual: Image) {
    if residual.data.len() <= crate::image::KEEP_BUFFERS_MAX_PX {
        RESIDUAL.with(|r| *r.borrow_mut() = residual);
    }
}

/// The ePSF methods' second pass: every fitted star of `fits` (aligned with `candidates`) is its
/// flux times the local ePSF of `field`; a crowded star that fitted is fitted again on the frame
/// without its neighbours, with the background it was fitted with. A refit that fails keeps
/// the first fit.
pub fn refit_crowded_epsf(
    image: &Image,
    candidates: &[Candidate],
    fits: &mut [EpsfFit],
    field: &dyn PsfField,
    fit: &FitParams,
    fwhm_px: f64,
) {
    let _timed = crate::timing::span("center: neighbour refits (epsf)");
    let reach = 2.0 * fwhm_px + fit.fit_radius_px;
    let not_a_model = flags::COSMIC | flags::SATURATED;
    let modelled: Vec<bool> = fits
        .iter()
        .map(|f| f.ok() && f.flux > 0.0 && f.flags & not_a_model == 0)
        .collect();
    let at: Vec<(f64, f64)> = fits.iter().map(|f| (f.x, f.y)).collect();
    let crowded = crowded(&at, &modelled, fit.fit_radius_px + reach, |k| modelled[k]);
    if crowded.is_empty() {
        return;
    }
    let models: Vec<Option<Model>> = fits
        .iter()
        .zip(&modelled)
        .map(|(f, &ok)| {
            ok.then(|| Model {
                x: f.x,
                y: f.y,
                flux: f.flux,
                profile: field.at(f.x, f.y),
            })
        })
        .collect();
    let mut residual = subtracted(image, &models, reach);
    for k in crowded {
        let Some(own) = &models[k] else { continue };
        own.paint(&mut residual, reach, 1.0);
        let c = &candidates[k];
        let psf = field.at(c.x, c.y);
        let again = fit_star(&residual, psf.as_ref(), c.x, c.y, fits[k].background, fit);
        own.paint(&mut residual, reach, -1.0);
        if let Ok(f) = again
            && f.ok()
        {
            fits[k] = EpsfFit {
                flags: f.flags | c.flags | flags::NEIGHBOURS_SUBTRACTED,
                ..f
            };
        }
    }
    give_back(residual);
}
