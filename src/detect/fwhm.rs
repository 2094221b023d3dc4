//! The frame FWHM (docs/method/detection.md#frame-fwhm): unit-weight G fits to the most
//! significant unflagged stars, else truncation-corrected second moments of the most significant
//! isolated unsaturated stars, else the configured value with a loud warning. Never silent: the
//! result says which of the three it is and on how many stars it rests.

use super::{Detection, Params};
use crate::flags;
use crate::image::Image;
use crate::lsq::models::Gaussian;
use crate::lsq::{self, Options, Scratch, Weighting};
use crate::psf::FWHM_PER_SIGMA;

/// Where the frame FWHM comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FwhmSource {
    /// The median sigma of unit-weight Gaussian fits.
    GaussFits,
    /// Too few Gaussian fits: the median of windowed second moments.
    Moments,
    /// `measure_fwhm = false`: the configured `fwhm_px`, as asked.
    Configured,
    /// Nothing could be measured: the configured `fwhm_px`, with a warning.
    Unmeasured,
}

impl FwhmSource {
    pub fn describe(self) -> &'static str {
        match self {
            FwhmSource::GaussFits => "G fits",
            FwhmSource::Moments => "second moments",
            FwhmSource::Configured => "configured fwhm_px (measure_fwhm = false)",
            FwhmSource::Unmeasured => "configured fwhm_px: NOTHING MEASURED",
        }
    }
}

/// One FWHM estimate.
#[derive(Debug, Clone)]
pub struct FwhmEstimate {
    pub fwhm_px: f64,
    pub stars: usize,
    pub source: FwhmSource,
    pub warnings: Vec<String>,
}

/// Candidates of both estimators: stars detected well above the threshold, most significant
/// first. The matched-filter S/N orders them better than the box flux, whose noise grows with
/// the box and ranks noise peaks among the stars of faint frames.
fn candidates<'a>(dets: &'a [Detection], params: &Params, reject: u32) -> Vec<&'a Detection> {
    let mut v: Vec<&Detection> = dets
        .iter()
        .filter(|d| d.flags & reject == 0 && d.snr >= params.fwhm_min_snr)
        .collect();
    v.sort_by(|a, b| b.snr.total_cmp(&a.snr).then(a.id.cmp(&b.id)));
    v
}

/// The estimate from stars flagged with the geometry of `sigma0` (the expected sigma).
pub(super) fn estimate(
    image: &Image,
    dets: &[Detection],
    sigma0: f64,
    saturation: Option<f64>,
    params: &Params,
) -> FwhmEstimate {
    let fits = gauss_sigmas(image, dets, sigma0, params);
    let min = params.fwhm_min_stars;
    if fits.len() >= min {
        return FwhmEstimate {
            fwhm_px: FWHM_PER_SIGMA * median(&fits),
            stars: fits.len(),
            source: FwhmSource::GaussFits,
            warnings: Vec::new(),
        };
    }
    let moments = moment_sigmas(image, dets, sigma0, saturation, params);
    let few = |n: usize, what: &str| {
        format!("FWHM from {what} of only {n} stars (fwhm_min_stars = {min}): uncertain")
    };
    if !moments.is_empty() && moments.len() >= fits.len() {
        let mut warnings = vec![format!(
            "only {} of the {} candidate stars gave a G fit: FWHM from second moments of {} stars",
            fits.len(),
            candidates(dets, params, flags::UNUSABLE).len(),
            moments.len()
        )];
        if moments.len() < min {
            warnings.push(few(moments.len(), "second moments"));
        }
        return FwhmEstimate {
            fwhm_px: FWHM_PER_SIGMA * median(&moments),
            stars: moments.len(),
            source: FwhmSource::Moments,
            warnings,
        };
    }
    if !fits.is_empty() {
        return FwhmEstimate {
            fwhm_px: FWHM_PER_SIGMA * median(&fits),
            stars: fits.len(),
            source: FwhmSource::GaussFits,
            warnings: vec![few(fits.len(), "G fits")],
        };
    }
    FwhmEstimate {
        fwhm_px: params.fwhm_px,
        stars: 0,
        source: FwhmSource::Unmeasured,
        warnings: vec![format!(
            "no star gave a FWHM ({} detections, none unflagged, unsaturated and isolated with S/N >= {}): \
             using the configured fwhm_px = {} px; set detect.fwhm_px to the frame's FWHM",
            dets.len(),
            params.fwhm_min_snr,
            params.fwhm_px
        )],
    }
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Sigmas of unit-weight G fits to the `fwhm_stars` most significant unflagged stars. The window
/// is 3.5 x the expected sigma, at least 3 px: the centering's 2.5 sigma leaves ~14 pixels for 5
/// parameters at 2 px FWHM, and a window narrower than the star biases sigma low (the former
/// 3.2 px window gave 7.6 px on 10 px plate stars, docs/method/detection.md#frame-fwhm).
fn gauss_sigmas(image: &Image, dets: &[Detection], sigma0: f64, params: &Params) -> Vec<f64> {
    let model = Gaussian { variance: None };
    let opts = Options::default();
    let mut scratch = Scratch::default();
    let radius = (3.5 * sigma0).max(3.0);
    let mut sigmas = Vec::new();
    for d in candidates(dets, params, flags::UNUSABLE)
        .into_iter()
        .take(params.fwhm_stars)
    {
        let p0 = [d.x, d.y, d.peak.max(1.0), sigma0, d.background];
        let Ok(f) = lsq::fit_in_window(
            &model,
            image,
            p0,
            radius,
            Weighting::Unit,
            &opts,
            3,
            None,
            &mut scratch,
        ) else {
            continue;
        };
        let p = f.solution.params;
        let s = p[3].abs();
        let moved = (p[0] - d.x).hypot(p[1] - d.y);
        if f.solution.converged && p[2] > 0.0 && moved < 1.5 && s > 0.3 * sigma0 && s < 3.0 * sigma0
        {
            sigmas.push(s);
        }
    }
    sigmas
}

/// Second moment of a circular Gaussian cut at K sigma, as a fraction of sigma^2:
/// <r^2>/2 over the disc = sigma^2 (1 - (K^2/2) e^(-K^2/2) / (1 - e^(-K^2/2))).
const MOMENT_RADIUS_SIGMA: f64 = 3.0;
fn truncated_moment_fraction(k: f64) -> f64 {
    let e = (-0.5 * k * k).exp();
    1.0 - 0.5 * k * k * e / (1.0 - e)
}

/// Sigmas from windowed second moments of the most significant stars that are unsaturated, away
/// from edges and masks, the brightest peak of their segment and without a detection of another
/// segment within two windows. The window (3 sigma) and the centre are iterated to a fixed point
/// from the expected sigma or the segment's size, whichever is larger, so a frame whose stars are
/// far wider than `fwhm_px` (a plate) is measured; the sky is the median of an annulus
/// 1-3 px outside the window.
fn moment_sigmas(
    image: &Image,
    dets: &[Detection],
    sigma0: f64,
    saturation: Option<f64>,
    params: &Params,
) -> Vec<f64> {
    let reject = flags::SATURATED | flags::EDGE | flags::MASKED | flags::COSMIC;
    let mut brightest_of_segment = std::collections::HashMap::new();
    for d in dets {
        let e = brightest_of_segment.entry(d.segment).or_insert(d.id);
        if dets[*e].flux < d.flux {
            *e = d.id;
        }
    }
    let frac = truncated_moment_fraction(MOMENT_RADIUS_SIGMA);
    let mut sigmas = Vec::new();
    let mut annulus = Vec::new();
    for d in candidates(dets, params, reject) {
        if sigmas.len() >= params.fwhm_stars {
            break;
        }
        if brightest_of_segment.get(&d.segment) != Some(&d.id) {
            continue;
        }
        let start = sigma0.max((d.npix as f64 / std::f64::consts::PI).sqrt() / 2.5);
        let Some(s) = star_moment_sigma(image, d, start, saturation, frac, &mut annulus) else {
            continue;
        };
        let r = 2.0 * MOMENT_RADIUS_SIGMA * s;
        let crowded = dets.iter().any(|o| {
            o.segment != d.segment && o.flux > 0.05 * d.flux && (o.x - d.x).hypot(o.y - d.y) < r
        });
        if !crowded {
            sigmas.push(s);
        }
    }
    sigmas
}

/// One star's truncation-corrected moment sigma, `None` when the window leaves the frame, meets
/// a masked or saturated pixel, holds no flux, is elongated (e > 0.3: a blend or trail) or does
/// not settle.
fn star_moment_sigma(
    image: &Image,
    d: &Detection,
    start_sigma: f64,
    saturation: Option<f64>,
    frac: f64,
    annulus: &mut Vec<f64>,
) -> Option<f64> {
    let (w, h) = (image.width as f64, image.height as f64);
    let (mut cx, mut cy, mut s) = (d.x, d.y, start_sigma);
    for _ in 0..40 {
        let r = MOMENT_RADIUS_SIGMA * s;
        let (r_in, r_out) = (r + 1.0, r + 3.0);
        if cx - r_out < 0.0 || cy - r_out < 0.0 || cx + r_out > w - 1.0 || cy + r_out > h - 1.0 {
            return None;
        }
        let (i0, i1) = ((cx - r_out).ceil() as usize, (cx + r_out).floor() as usize);
        let (j0, j1) = ((cy - r_out).ceil() as usize, (cy + r_out).floor() as usize);
        annulus.clear();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let r2 = (i as f64 - cx).powi(2) + (j as f64 - cy).powi(2);
                if r2 >= r_in * r_in && r2 <= r_out * r_out && !image.is_masked(i, j) {
                    annulus.push(image.get(i, j));
                }
            }
        }
        if annulus.len() < 8 {
            return None;
        }
        let m = annulus.len() / 2;
        let sky = *annulus.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1;
        let (mut s0, mut sx, mut sy) = (0.0, 0.0, 0.0);
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (dx, dy) = (i as f64 - cx, j as f64 - cy);
                if dx * dx + dy * dy > r * r {
                    continue;
                }
                if image.is_masked(i, j) {
                    return None;
                }
                let v = image.get(i, j);
                if saturation.is_some_and(|sat| v >= sat) {
                    return None;
                }
                let f = v - sky;
                s0 += f;
                sx += f * dx;
                sy += f * dy;
                sxx += f * dx * dx;
                syy += f * dy * dy;
                sxy += f * dx * dy;
            }
        }
        if s0 <= 0.0 {
            return None;
        }
        let (mx, my) = (sx / s0, sy / s0);
        let (vxx, vyy, vxy) = (sxx / s0 - mx * mx, syy / s0 - my * my, sxy / s0 - mx * my);
        let trace = vxx + vyy;
        if trace <= 0.0 {
            return None;
        }
        if ((vxx - vyy).powi(2) + 4.0 * vxy * vxy).sqrt() / trace > 0.3 {
            return None;
        }
        cx += mx;
        cy += my;
        let new_s = (0.5 * trace / frac).sqrt();
        if (cx - d.x).hypot(cy - d.y) > 1.5_f64.max(new_s) || new_s > 30.0 {
            return None;
        }
        let settled = (new_s - s).abs() < 1e-3 * s && mx.hypot(my) < 1e-2;
        s = new_s;
        if settled {
            return Some(s);
        }
    }
    None
}
