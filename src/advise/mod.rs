//! Which centering method and settings suit a frame (docs/advise.md): the frame is measured, the
//! linearised least-squares error of every method and setting is predicted for the frame's own
//! stars with the frame's own ePSF and noise, and the best is chosen; the others' losses are
//! the ratios of their predictions to it.

mod centre;
mod measure;
mod table_noise;

use std::sync::Arc;

use crate::center::epsf::FrameEpsf;
use crate::center::predict::{self, Analytic, Prediction};
use crate::center::{self, Center, FrameCenters, FrameNoise, Method};
use crate::detect::{self, DetectOutput};
use crate::flags;
use crate::image::Image;
use crate::lsq::Weighting;
use crate::psf::{Epsf, PsfField};
use crate::simulate::profile::{Moffat, MoffatShape, PixelGaussian};

pub use centre::{Chosen, centre};
pub use measure::Measures;
use table_noise::TableNoise;

/// One method with the settings the advice may choose: the fit window (R_f in sigma; for
/// gauss, wgauss and moffat that of stars with room for it, the others keep the narrower
/// `fit_radius_sigma`) and the pixel weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    pub method: Method,
    pub window_sigma: f64,
    pub weights: Weighting,
}

impl Setting {
    /// The centering parameters that make this setting, from the run's.
    pub fn apply(&self, base: &center::Params) -> center::Params {
        let mut p = base.clone();
        p.methods = vec![self.method];
        match self.method {
            Method::Epsf | Method::TrueEpsf => {
                p.epsf.fit_radius_sigma = Some(self.window_sigma);
                p.epsf.weights = self.weights;
            }
            // The run's `weights`, should it set one, would override the setting's; a wider
            // `fit_radius_sigma` would widen the narrow setting.
            _ => {
                p.isolated_radius_sigma = self.window_sigma;
                p.fit_radius_sigma = p.fit_radius_sigma.min(self.window_sigma);
                p.weights = Some(self.weights);
            }
        }
        p
    }
}

/// The windows tried, in sigma: the paper's and the wider one that helps undersampled and
/// bright stars (docs/center.md).
pub const WINDOWS_SIGMA: [f64; 2] = [2.5, 3.5];

/// Every setting of the methods a frame can use; `epsf` only when it built an ePSF.
pub fn settings(with_epsf: bool) -> Vec<Setting> {
    let mut out = Vec::new();
    for window_sigma in WINDOWS_SIGMA {
        for (method, weights) in [
            (Method::Gauss, Weighting::Unit),
            (Method::Wgauss, Weighting::Counts),
            (Method::Moffat, Weighting::Counts),
        ] {
            out.push(Setting {
                method,
                window_sigma,
                weights,
            });
        }
        if with_epsf {
            for weights in [Weighting::Counts, Weighting::Model] {
                out.push(Setting {
                    method: Method::Epsf,
                    window_sigma,
                    weights,
                });
            }
        }
    }
    out
}

/// One setting's predicted error on the frame's stars.
#[derive(Debug, Clone, Copy)]
pub struct Predicted {
    pub setting: Setting,
    /// Error per axis over the advice stars, the rms weighted by each star's information (the
    /// inverse of its bound squared, [`Advice::star_weights`]), px.
    pub std_px: f64,
}

/// What [`frame`] found.
#[derive(Debug, Clone)]
pub struct Advice {
    pub measures: Measures,
    /// Every setting, in [`settings`] order.
    pub predicted: Vec<Predicted>,
    /// The best setting.
    pub choice: Predicted,
    /// Why `epsf` is not among the settings (too few sampling stars).
    pub epsf_unavailable: Option<String>,
    /// The detections the predictions are averaged over.
    pub star_ids: Vec<usize>,
    /// Their weights in the average, 1/bound^2 (px^-2): what each star can tell, so that a
    /// method is judged by what it loses on every star relative to that star's best, as a
    /// weighted plate fit or a bright-star premium judges it. An unweighted rms is the faint
    /// stars' alone, where every method is at the background's limit: on the paper's nights it
    /// puts all methods within 1 % of each other.
    pub star_weights: Vec<f64>,
}

impl Advice {
    /// The best setting of `method`.
    pub fn best_of(&self, method: Method) -> Option<Predicted> {
        self.predicted
            .iter()
            .filter(|p| p.setting.method == method)
            .min_by(|a, b| a.std_px.total_cmp(&b.std_px))
            .copied()
    }
}

/// Why a frame cannot be advised on.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Center(#[from] center::Error),
    #[error("no star was fitted well enough to predict from ({detections} detections)")]
    NoStars { detections: usize },
}

/// At most this many stars, evenly spread in brightness order, carry a frame's prediction:
/// enough for its rms to 2 %, and a bounded cost on frames of thousands of stars.
const MAX_STARS: usize = 400;

/// Noise draws per star over which a 1/M setting's error is averaged.
const WEIGHT_DRAWS: usize = 32;

/// At most this many of the brightest stars are fitted with a Moffat for the frame's beta when
/// an ePSF stands for the profile (all of them when none does: their fits give the flux then).
const BETA_STARS: usize = 60;

/// The fits the advice rests on.
struct Probe {
    gauss: Vec<Center>,
    /// Aligned with the detections when there is no ePSF; the brightest stars' otherwise.
    moffat: Vec<Center>,
    epsf: Option<(Vec<Center>, Arc<FrameEpsf>)>,
    epsf_unavailable: Option<String>,
}

impl Probe {
    /// `gauss` and `epsf` from `known` where the run made them with `base` already, else here.
    fn new(
        image: &Image,
        det: &DetectOutput,
        noise: &FrameNoise,
        base: &center::Params,
        known: Option<&FrameCenters>,
    ) -> Result<Self, Error> {
        let with = |methods: Vec<Method>| center::Params {
            methods,
            ..base.clone()
        };
        let has = |m: Method| known.is_some_and(|k| k.reports.iter().any(|r| r.method == m));
        let made;
        let from = match (has(Method::Gauss), has(Method::Epsf), known) {
            (true, true, Some(k)) => k,
            _ => {
                made = center::run(image, det, noise, &with(vec![Method::Gauss, Method::Epsf]))?;
                &made
            }
        };
        let gauss = from.centers.get(Method::Gauss).unwrap_or_default().to_vec();
        let epsf_unavailable = from
            .reports
            .iter()
            .find(|r| r.method == Method::Epsf)
            .and_then(|r| r.unavailable.as_ref())
            .map(|e| e.to_string());
        let epsf = match (from.centers.get(Method::Epsf), &from.epsf) {
            (Some(c), Some(f)) => Some((c.to_vec(), f.clone())),
            _ => None,
        };
        let sigma = noise.sigma_px(det.fwhm_px);
        let moffat_on: Vec<detect::Detection> = match epsf {
            None => det.detections.clone(),
            Some(_) => {
                let mut bright: Vec<&detect::Detection> = det
                    .detections
                    .iter()
                    .filter(|d| d.flags & flags::UNUSABLE == 0)
                    .collect();
                bright.sort_by(|a, b| b.flux.total_cmp(&a.flux));
                bright.into_iter().take(BETA_STARS).cloned().collect()
            }
        };
        let noise_model = noise.model();
        let moffat = center::run_analytic(
            image,
            &moffat_on,
            sigma,
            &noise_model,
            &with(vec![Method::Moffat]),
        )?;
        Ok(Probe {
            gauss,
            moffat,
            epsf,
            epsf_unavailable,
        })
    }
}

/// Measures the frame, predicts every setting's error for its stars and chooses. `base` gives
/// the fitting parameters the settings modify (iteration limits, the ePSF builder's); `known`
/// are the run's own fits of the frame with `base`, whose gauss and epsf the advice then
/// reuses (the same fits it would make).
pub fn frame(
    image: &Image,
    det: &DetectOutput,
    noise: &FrameNoise,
    base: &center::Params,
    known: Option<&FrameCenters>,
) -> Result<Advice, Error> {
    let probe = Probe::new(image, det, noise, base, known)?;
    let gauss = &probe.gauss[..];
    let stars = advice_stars(gauss);
    if stars.is_empty() {
        return Err(Error::NoStars {
            detections: det.detections.len(),
        });
    }
    let sigma = noise.sigma_px(det.fwhm_px);
    let field = probe.epsf.as_ref().map(|(_, f)| f.clone());
    let measures = Measures::new(det, gauss, &probe.moffat, field.as_deref());
    let epsf_unavailable = probe.epsf_unavailable.clone();
    let model = noise.model();
    // The frame's own profile stands for the truth: its ePSF, else the Moffat of its stars.
    // A Moffat of beta <= 1 has no finite flux: no profile to stand for the truth.
    let fallback: Arc<dyn Epsf> = match measures.beta {
        Some(beta) if beta.is_finite() && beta > 1.0 => {
            Arc::new(Moffat::new(MoffatShape::from_fwhm(det.fwhm_px, beta)))
        }
        _ => Arc::new(PixelGaussian::new(sigma)),
    };
    let tables = field
        .as_deref()
        .map(|f| TableNoise::of(f, &model))
        .unwrap_or_default();
    let settings = settings(field.is_some());
    // Flux and background come from the fit of the profile that stands for the truth: a
    // Gaussian's flux of a star with wings is short by as much as a quarter (measured: beta 2.5,
    // every prediction 1.33 times the measured error).
    let own = match &probe.epsf {
        Some((c, _)) => &c[..],
        None => &probe.moffat[..],
    };
    let mut sums = vec![(0.0, 0.0); settings.len()];
    let (mut star_ids, mut star_weights) = (Vec::new(), Vec::new());
    for g in &stars {
        let Some(c) = own
            .get(g.star)
            .filter(|c| c.flags & flags::FIT_FAILED == 0 && c.flux > 0.0)
        else {
            continue;
        };
        let psf = match &field {
            Some(f) => f.at(c.x, c.y),
            None => fallback.clone(),
        };
        let star = predict::Star {
            psf: psf.as_ref(),
            flux: c.flux,
            background: c.background,
            noise: &model,
            weight_draws: WEIGHT_DRAWS,
        };
        let phase = (c.x - c.x.round(), c.y - c.y.round());
        let table_var = tables.at(c.x, c.y);
        let per: Vec<Option<Prediction>> = settings
            .iter()
            .map(|s| predict_one(&star, phase, sigma, s, &table_var))
            .collect();
        // A star counts only where every setting has a prediction, so that all are averaged
        // over the same stars.
        let bound = predict::profile_fit(&star, phase, 3.5 * sigma, Weighting::Model, &|_, _| 0.0)
            .map(|p| p.mse());
        let Some(w) = bound.map(|b| 1.0 / b).filter(|w| w.is_finite() && *w > 0.0) else {
            continue;
        };
        if per.iter().all(|p| p.is_some_and(|p| p.mse().is_finite())) {
            star_ids.push(c.star);
            star_weights.push(w);
            for (sum, p) in sums.iter_mut().zip(per.into_iter().flatten()) {
                sum.0 += w * p.mse();
                sum.1 += w;
            }
        }
    }
    let predicted: Vec<Predicted> = settings
        .iter()
        .zip(&sums)
        .map(|(&setting, &(s, w))| Predicted {
            setting,
            std_px: if w > 0.0 { (s / w).sqrt() } else { f64::NAN },
        })
        .collect();
    let choice = predicted
        .iter()
        .filter(|p| p.std_px.is_finite())
        .min_by(|a, b| a.std_px.total_cmp(&b.std_px))
        .copied()
        .ok_or(Error::NoStars {
            detections: det.detections.len(),
        })?;
    Ok(Advice {
        measures,
        predicted,
        choice,
        epsf_unavailable,
        star_ids,
        star_weights,
    })
}

fn predict_one(
    star: &predict::Star,
    phase: (f64, f64),
    sigma: f64,
    s: &Setting,
    table_var: &dyn Fn(f64, f64) -> f64,
) -> Option<Prediction> {
    let r_f = s.window_sigma * sigma;
    match s.method {
        Method::Gauss | Method::Wgauss => {
            let m = Analytic::Gaussian { sigma_px: sigma };
            predict::analytic_fit(star, phase, r_f, s.weights, m)
        }
        Method::Moffat => {
            let m = Analytic::Moffat { sigma_px: sigma };
            predict::analytic_fit(star, phase, r_f, s.weights, m)
        }
        Method::Epsf => predict::profile_fit(star, phase, r_f, s.weights, table_var),
        Method::TrueEpsf => predict::profile_fit(star, phase, r_f, s.weights, &|_, _| 0.0),
        Method::Auto => None,
    }
}

/// The isolated, unflagged, well-fitted stars, at most [`MAX_STARS`] of them spread evenly over
/// the brightness order.
fn advice_stars(gauss: &[Center]) -> Vec<Center> {
    let mut ok: Vec<Center> = gauss
        .iter()
        .filter(|c| c.flags & flags::UNUSABLE == 0 && c.flux > 0.0 && c.x.is_finite())
        .cloned()
        .collect();
    ok.sort_by(|a, b| b.flux.total_cmp(&a.flux));
    if ok.len() <= MAX_STARS {
        return ok;
    }
    let step = ok.len() as f64 / MAX_STARS as f64;
    (0..MAX_STARS)
        .map(|k| ok[(k as f64 * step) as usize].clone())
        .collect()
}

#[cfg(test)]
mod tests;
