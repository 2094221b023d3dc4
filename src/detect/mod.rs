//! Detection (docs/method/detection.md): background mesh, matched filter, threshold, 8-connected segments,
//! local maxima, first moments, flags and the frame's FWHM.

pub mod background;
pub mod filter;
pub mod fwhm;
pub mod segment;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_night;
#[cfg(test)]
mod tests_real;

pub use background::Background;
pub use fwhm::FwhmSource;

use crate::flags;
use crate::image::Image;
use crate::params_check::{positive, require, within, within_count};
use crate::psf::FWHM_PER_SIGMA;

/// Frame-sized working buffers, kept per thread between frames up to `KEEP_BUFFERS_MAX_PX`: fresh ones cost a page fault per
/// 4 KiB and a zeroing pass, about a quarter of the detection time of a 2048^2 frame. Every
/// element is overwritten before it is read, so stale contents never reach a result.
#[derive(Default)]
struct Buffers {
    residual: Vec<f32>,
    smoothed: Vec<f32>,
    tmp: Vec<f32>,
    above: Vec<bool>,
}

thread_local! {
    static BUFFERS: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Buffers::default());
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("image is empty ({width} x {height})")]
    EmptyImage { width: usize, height: usize },
    #[error("detect parameter `{key}`: {reason}")]
    InvalidParam { key: &'static str, reason: String },
    #[error("no background could be estimated: every mesh cell is (mostly) masked")]
    NoBackground,
}

crate::params_check::refusal_is_invalid_param!(Error);

/// Parameters of the `detect` stage; defaults from docs/method/detection.md.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Background mesh cell (px).
    pub mesh_px: usize,
    /// Clipping threshold of the mesh statistics (sigma).
    pub clip_sigma: f64,
    pub clip_iter: usize,
    /// Median filter of the mesh (cells).
    pub mesh_filter: usize,
    /// All mesh levels within this many sigma_bg of their median: the frame is flat and gets one
    /// global level and noise.
    pub flat_tolerance_sigma: f64,
    /// Expected FWHM: the matched filter's width and the first fitting radius (px).
    pub fwhm_px: f64,
    /// Detection threshold in sigma of the smoothed image's noise above the local background.
    pub threshold_sigma: f64,
    /// Minimum area of a segment above threshold (px).
    pub min_area_px: usize,
    /// R_f = fit_radius_sigma x sigma, for the edge, mask and saturation flags.
    pub fit_radius_sigma: f64,
    /// A neighbour within isolation_radius_rf x R_f ...
    pub isolation_radius_rf: f64,
    /// ... with more than this fraction of the star's flux sets `flags::NEIGHBOUR`.
    pub isolation_flux_ratio: f64,
    /// A pixel at or above this fraction of the saturation level is saturated.
    pub saturation_fraction: f64,
    /// Cosmic ray or hot pixel: along its sharpest direction (of the horizontal, vertical and two
    /// diagonal neighbour pairs) the peak pixel falls off to less than this fraction of what the
    /// expected PSF allows, by more than 3 sigma of the noise.
    pub cosmic_psf_fraction: f64,
    /// Also a neighbour: a star more than halo_flux_ratio times brighter within
    /// halo_radius_rf x R_f (its wing tilts the baseline of the fainter star).
    pub halo_radius_rf: f64,
    pub halo_flux_ratio: f64,
    /// Stars whose G fits give the frame FWHM (at most).
    pub fwhm_stars: usize,
    /// Fewer G fits than this: the FWHM falls back to second moments, with a warning.
    pub fwhm_min_stars: usize,
    /// Only detections of at least this matched-filter S/N enter the FWHM.
    pub fwhm_min_snr: f64,
    /// Measure the frame FWHM (false: report `fwhm_px`).
    pub measure_fwhm: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mesh_px: 64,
            clip_sigma: 3.0,
            clip_iter: 10,
            mesh_filter: 3,
            flat_tolerance_sigma: 0.2,
            fwhm_px: 3.0,
            threshold_sigma: 5.0,
            min_area_px: 5,
            fit_radius_sigma: 2.5,
            isolation_radius_rf: 2.0,
            isolation_flux_ratio: 0.01,
            saturation_fraction: 0.9,
            cosmic_psf_fraction: 0.5,
            halo_radius_rf: 4.0,
            halo_flux_ratio: 10.0,
            fwhm_stars: 50,
            fwhm_min_stars: 10,
            fwhm_min_snr: 5.0,
            measure_fwhm: true,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        require(self.mesh_px >= 8, "mesh_px", "must be at least 8")?;
        require(self.fwhm_stars >= 1, "fwhm_stars", "must be at least 1")?;
        require(
            self.fwhm_min_stars >= 1,
            "fwhm_min_stars",
            "must be at least 1",
        )?;
        require(
            self.fwhm_px > 0.3 && self.fwhm_px < 100.0,
            "fwhm_px",
            "must lie in (0.3, 100) px",
        )?;
        for (key, v) in [
            ("threshold_sigma", self.threshold_sigma),
            ("clip_sigma", self.clip_sigma),
            ("fit_radius_sigma", self.fit_radius_sigma),
            ("saturation_fraction", self.saturation_fraction),
            ("fwhm_min_snr", self.fwhm_min_snr),
        ] {
            positive(key, v, "must be positive")?;
        }
        // Ranges against allocations and loops sized from parameters (issue 15).
        for (key, n) in [
            ("mesh_px", self.mesh_px),
            ("mesh_filter", self.mesh_filter),
            ("clip_iter", self.clip_iter),
            ("fwhm_stars", self.fwhm_stars),
            ("fwhm_min_stars", self.fwhm_min_stars),
        ] {
            within_count("detect", key, n)?;
        }
        for (key, v) in [
            ("fit_radius_sigma", self.fit_radius_sigma),
            ("isolation_radius_rf", self.isolation_radius_rf),
            ("halo_radius_rf", self.halo_radius_rf),
        ] {
            within("detect", key, v, v)?;
        }
        Ok(())
    }
}

/// One detected star. Positions are 0-based pixels.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// Index in the frame's list (sorted by decreasing flux).
    pub id: usize,
    /// Intensity-weighted centroid in a (2 ceil(FWHM) + 1) box about the peak pixel.
    pub x: f64,
    pub y: f64,
    /// Background-subtracted sum over the box (ADU).
    pub flux: f64,
    /// Highest background-subtracted pixel of the box (ADU).
    pub peak: f64,
    /// Local background level (ADU).
    pub background: f64,
    /// Pixels of the segment above threshold.
    pub npix: usize,
    /// The segment (8-connected region above threshold) the detection's peak lies in.
    pub segment: usize,
    pub flags: u32,
    /// Matched-filter significance: smoothed peak / noise of the smoothed image.
    pub snr: f64,
}

/// What detection finds on one frame.
#[derive(Debug, Clone)]
pub struct DetectOutput {
    pub detections: Vec<Detection>,
    pub background: Background,
    /// The frame FWHM (px): 2.35482 x the median fitted sigma of the most significant unflagged
    /// stars, else of their second moments, else `Params::fwhm_px` (`fwhm_source` says which).
    pub fwhm_px: f64,
    /// Stars whose fits or moments gave `fwhm_px` (0: the expected value was kept).
    pub fwhm_stars: usize,
    pub fwhm_source: FwhmSource,
    /// What the run log must show as warnings: a FWHM resting on few stars, a second detection
    /// pass that was not kept, nothing measured.
    pub warnings: Vec<String>,
    /// What the run log shows as information: a detection redone with the measured FWHM (the
    /// normal course when the configured FWHM is only a starting guess).
    pub notes: Vec<String>,
}

/// Detects the stars of `image`. `saturation_adu` is the level (typically SATURATE) at which the
/// detector saturates, `None` when unknown. Deterministic and free of shared state.
pub fn run(
    image: &Image,
    saturation_adu: Option<f64>,
    params: &Params,
) -> Result<DetectOutput, Error> {
    params.validate()?;
    let (w, h) = (image.width, image.height);
    if w == 0 || h == 0 || image.data.len() != w * h {
        return Err(Error::EmptyImage {
            width: w,
            height: h,
        });
    }
    let bg = Background::estimate(
        image,
        params.mesh_px,
        params.clip_sigma,
        params.clip_iter,
        params.mesh_filter,
        params.flat_tolerance_sigma,
    )
    .ok_or(Error::NoBackground)?;
    let mut buffers = BUFFERS.with(|b| std::mem::take(&mut *b.borrow_mut()));
    let mut notes = Vec::new();
    let (mut dets, mut est) = detect_pass(image, &bg, saturation_adu, params, &mut buffers);
    let measured = !matches!(est.source, FwhmSource::Configured | FwhmSource::Unmeasured);
    let ratio = est.fwhm_px / params.fwhm_px;
    // A FWHM far from the expected one leaves the matched filter, the peak radius, the centroid
    // box and the flags sized for the wrong stars (a 3 px filter on a plate's 10 px stars):
    // detection is redone once with the measured value (docs/method/detection.md#frame-fwhm).
    if params.measure_fwhm && measured && !(REDO_RATIO.0..=REDO_RATIO.1).contains(&ratio) {
        let again = Params {
            fwhm_px: est.fwhm_px,
            ..params.clone()
        };
        let note = format!(
            "expected FWHM {:.3} px, measured {:.3} px ({}, {} stars): detection redone with the measured FWHM",
            params.fwhm_px,
            est.fwhm_px,
            est.source.describe(),
            est.stars
        );
        let (dets2, est2) = detect_pass(image, &bg, saturation_adu, &again, &mut buffers);
        // The second pass wins when it measured something on enough stars, or on no fewer
        // than the first (on faint frames a narrower filter can find fewer stars).
        let measured2 = !matches!(est2.source, FwhmSource::Configured | FwhmSource::Unmeasured);
        if measured2 && (est2.stars >= params.fwhm_min_stars || est2.stars >= est.stars) {
            notes.push(note);
            (dets, est) = (dets2, est2);
        } else {
            est.warnings.push(format!(
                "{note}, which measured less ({} stars): the first pass is kept",
                est2.stars
            ));
        }
    }
    if image.data.len() <= crate::image::KEEP_BUFFERS_MAX_PX {
        BUFFERS.with(|b| *b.borrow_mut() = buffers);
    }
    Ok(DetectOutput {
        detections: dets,
        background: bg,
        fwhm_px: est.fwhm_px,
        fwhm_stars: est.stars,
        fwhm_source: est.source,
        warnings: est.warnings,
        notes,
    })
}

/// A measured FWHM outside this ratio to the expected one makes detection run again with it.
const REDO_RATIO: (f64, f64) = (0.8, 1.25);

/// One pass of detection with the FWHM of `params`: filter, threshold, peaks, moments, flags
/// and the FWHM estimate.
fn detect_pass(
    image: &Image,
    bg: &Background,
    saturation_adu: Option<f64>,
    params: &Params,
    buffers: &mut Buffers,
) -> (Vec<Detection>, fwhm::FwhmEstimate) {
    let (w, h) = (image.width, image.height);
    let frame = FrameView {
        image,
        bg,
        masked: image.has_mask(),
        params,
    };
    for v in [
        &mut buffers.residual,
        &mut buffers.smoothed,
        &mut buffers.tmp,
    ] {
        v.resize(w * h, 0.0);
    }
    buffers.above.resize(w * h, false);
    let Buffers {
        residual,
        smoothed,
        tmp,
        above,
    } = buffers;
    let mut rows = MeshRows {
        level: vec![0.0; w],
        rms: vec![0.0; w],
    };
    subtract_background(&frame, residual, &mut rows);
    let sigma_k = params.fwhm_px / FWHM_PER_SIGMA;
    let taps = filter::gaussian_taps(sigma_k);
    let nf = filter::noise_factor(&taps);
    filter::smooth(residual, w, h, &taps, tmp, smoothed);
    threshold(&frame, smoothed, above, nf, &mut rows);
    let offsets = segment::disc_offsets((params.fwhm_px / 2.0).max(2.0));
    let (peaks, comps) = segment::find_peaks(above, smoothed, w, h, params.min_area_px, &offsets);
    let mut dets = measure_peaks(&frame, residual, &peaks, &comps, Matched { sigma_k, nf });
    number_by_flux(&mut dets);
    let est = flag_and_measure_fwhm(image, &mut dets, saturation_adu, params);
    (dets, est)
}

/// The frame and what every pass of detection reads about it; `masked` is computed once
/// because it scans the whole mask.
struct FrameView<'a> {
    image: &'a Image,
    bg: &'a Background,
    /// Whether any pixel is masked.
    masked: bool,
    params: &'a Params,
}

/// One row of the background mesh's level and rms, reused for every row of the frame.
struct MeshRows {
    level: Vec<f64>,
    rms: Vec<f64>,
}

/// The matched filter: its Gaussian sigma (px) and the factor by which it scales the noise.
#[derive(Clone, Copy)]
struct Matched {
    sigma_k: f64,
    nf: f64,
}

/// residual = image - background level, 0 at masked pixels, so neither the filter nor the
/// moments see the sky or a masked value (docs/method/detection.md#background-mesh).
fn subtract_background(frame: &FrameView, residual: &mut [f32], rows: &mut MeshRows) {
    let image = frame.image;
    let w = image.width;
    for j in 0..image.height {
        frame.bg.fill_row(j, &mut rows.level, &mut rows.rms);
        let src = &image.data[j * w..(j + 1) * w];
        let dst = &mut residual[j * w..(j + 1) * w];
        // Unmasked frames take the branch-free loop, which vectorises.
        for ((r, &v), &l) in dst.iter_mut().zip(src).zip(&rows.level) {
            *r = (v - l) as f32;
        }
        if frame.masked {
            for (i, r) in dst.iter_mut().enumerate() {
                if image.mask[j * w + i] {
                    *r = 0.0;
                }
            }
        }
    }
}

/// above = the smoothed residual exceeds threshold_sigma times the smoothed noise (the mesh rms,
/// or the one global sigma of a flat frame), never at a masked pixel
/// (docs/method/detection.md#matched-filter).
fn threshold(
    frame: &FrameView,
    smoothed: &[f32],
    above: &mut [bool],
    nf: f64,
    rows: &mut MeshRows,
) {
    let (image, bg, params) = (frame.image, frame.bg, frame.params);
    let w = image.width;
    let mut thr_row = vec![0.0f32; w];
    for j in 0..image.height {
        if bg.flat {
            thr_row.fill((params.threshold_sigma * bg.sigma_bg * nf) as f32);
        } else {
            bg.fill_row(j, &mut rows.level, &mut rows.rms);
            for (t, &r) in thr_row.iter_mut().zip(&rows.rms) {
                *t = (params.threshold_sigma * r * nf) as f32;
            }
        }
        let row = &smoothed[j * w..(j + 1) * w];
        let out = &mut above[j * w..(j + 1) * w];
        for ((a, &v), &t) in out.iter_mut().zip(row).zip(&thr_row) {
            *a = v > t;
        }
        if frame.masked {
            for (i, a) in out.iter_mut().enumerate() {
                *a &= !image.mask[j * w + i];
            }
        }
    }
}

/// The box of half-size ceil(FWHM) around a peak, clipped to the frame (inclusive bounds).
#[derive(Clone, Copy)]
struct PeakBox {
    i0: i64,
    i1: i64,
    j0: i64,
    j1: i64,
}

/// Turns each peak into a detection: first moments, flux and peak of its box, the cosmic-ray
/// test and the matched-filter significance (docs/method/detection.md#first-moments).
fn measure_peaks(
    frame: &FrameView,
    residual: &[f32],
    peaks: &[segment::Peak],
    comps: &[segment::Component],
    matched: Matched,
) -> Vec<Detection> {
    let (image, bg, params) = (frame.image, frame.bg, frame.params);
    let (w, h) = (image.width, image.height);
    let Matched { sigma_k, nf } = matched;
    let half = params.fwhm_px.ceil() as i64;
    let mut border: Vec<f64> = Vec::with_capacity(8 * half as usize + 4);
    // Neighbour-pair fall-off of the expected PSF: diagonal pairs of a pixel-integrated Gaussian.
    let psf_falloff = (-1.0 / (sigma_k * sigma_k + 1.0 / 12.0)).exp();
    let mut dets: Vec<Detection> = Vec::with_capacity(peaks.len());
    for pk in peaks {
        let (ip, jp) = (pk.i as i64, pk.j as i64);
        let (i0, i1) = ((ip - half).max(0), (ip + half).min(w as i64 - 1));
        let (j0, j1) = ((jp - half).max(0), (jp + half).min(h as i64 - 1));
        let bx = PeakBox { i0, i1, j0, j1 };
        let pedestal = local_pedestal(image, residual, bx, &mut border);
        let (sw, sx, sy, flux, peak) = box_moments(image, residual, bx, pedestal);
        let (x, y) = if sw > 0.0 {
            (sx / sw, sy / sw)
        } else {
            (pk.i as f64, pk.j as f64)
        };
        let rms = bg.rms_at(pk.i as f64, pk.j as f64);
        let mut f = 0;
        if is_sharp(
            residual,
            w,
            h,
            pk.i,
            pk.j,
            params.cosmic_psf_fraction * psf_falloff,
            rms,
        ) {
            f |= flags::COSMIC;
        }
        dets.push(Detection {
            id: 0,
            x,
            y,
            flux,
            peak,
            background: bg.level_at(x, y),
            npix: comps[pk.component].npix,
            flags: f,
            segment: pk.component,
            snr: if rms > 0.0 {
                pk.smoothed as f64 / (rms * nf)
            } else {
                f64::INFINITY
            },
        });
    }
    dets
}

/// Local pedestal: the median of the box's unmasked border (at least 0), which takes out the
/// wing of a brighter neighbour before the first moments are taken. `border` is scratch.
fn local_pedestal(image: &Image, residual: &[f32], bx: PeakBox, border: &mut Vec<f64>) -> f64 {
    let w = image.width;
    border.clear();
    for j in bx.j0..=bx.j1 {
        for i in bx.i0..=bx.i1 {
            let on_border = i == bx.i0 || i == bx.i1 || j == bx.j0 || j == bx.j1;
            if on_border && !image.is_masked(i as usize, j as usize) {
                border.push(residual[j as usize * w + i as usize] as f64);
            }
        }
    }
    if border.is_empty() {
        0.0
    } else {
        let m = border.len() / 2;
        *border.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1
    }
    .max(0.0)
}

/// Sums over the box's unmasked pixels: the weight, x- and y-moments of the residual above the
/// pedestal, the total residual flux and its highest pixel, as (sw, sx, sy, flux, peak).
fn box_moments(
    image: &Image,
    residual: &[f32],
    bx: PeakBox,
    pedestal: f64,
) -> (f64, f64, f64, f64, f64) {
    let w = image.width;
    let (mut sw, mut sx, mut sy, mut flux, mut peak) = (0.0, 0.0, 0.0, 0.0, f64::NEG_INFINITY);
    for j in bx.j0..=bx.j1 {
        for i in bx.i0..=bx.i1 {
            let (iu, ju) = (i as usize, j as usize);
            if image.is_masked(iu, ju) {
                continue;
            }
            let r = residual[ju * w + iu] as f64;
            flux += r;
            peak = peak.max(r);
            let wgt = r - pedestal;
            if wgt > 0.0 {
                sw += wgt;
                sx += wgt * i as f64;
                sy += wgt * j as f64;
            }
        }
    }
    (sw, sx, sy, flux, peak)
}

/// Orders the detections brightest first (ties by y, then x, so the order never depends on the
/// peak search) and numbers them in that order.
fn number_by_flux(dets: &mut [Detection]) {
    dets.sort_by(|a, b| {
        b.flux
            .total_cmp(&a.flux)
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    for (k, d) in dets.iter_mut().enumerate() {
        d.id = k;
    }
}

/// The geometric flags depend on the FWHM, which is measured on stars those flags select: a
/// first pass with the expected FWHM picks the FWHM stars, a second pass redoes the flags with
/// the measured one (docs/method/detection.md#frame-fwhm).
fn flag_and_measure_fwhm(
    image: &Image,
    dets: &mut [Detection],
    saturation_adu: Option<f64>,
    params: &Params,
) -> fwhm::FwhmEstimate {
    let base_flags: Vec<u32> = dets.iter().map(|d| d.flags).collect();
    let sat = saturation_adu.map(|s| s * params.saturation_fraction);
    let sigma0 = params.fwhm_px / FWHM_PER_SIGMA;
    set_geometric_flags(image, dets, &base_flags, sigma0, sat, params);
    let est = if params.measure_fwhm {
        fwhm::estimate(image, dets, sigma0, sat, params)
    } else {
        fwhm::FwhmEstimate {
            fwhm_px: params.fwhm_px,
            stars: 0,
            source: FwhmSource::Configured,
            warnings: Vec::new(),
        }
    };
    if est.stars > 0 {
        set_geometric_flags(
            image,
            dets,
            &base_flags,
            est.fwhm_px / FWHM_PER_SIGMA,
            sat,
            params,
        );
    }
    est
}

/// A peak pixel c whose neighbours fall off, along the sharpest of the four directions, to a pair
/// mean below `limit` x c by more than 3 sigma: sharper than the PSF, so a cosmic ray or a hot
/// pixel. Tracks are caught because their perpendicular neighbours are empty.
fn is_sharp(res: &[f32], w: usize, h: usize, i: usize, j: usize, limit: f64, rms: f64) -> bool {
    if i == 0 || j == 0 || i + 1 >= w || j + 1 >= h {
        return false;
    }
    let at = |a: usize, b: usize| res[b * w + a] as f64;
    let c = at(i, j);
    if c <= 0.0 {
        return false;
    }
    let pairs = [
        (at(i - 1, j) + at(i + 1, j)) / 2.0,
        (at(i, j - 1) + at(i, j + 1)) / 2.0,
        (at(i - 1, j - 1) + at(i + 1, j + 1)) / 2.0,
        (at(i - 1, j + 1) + at(i + 1, j - 1)) / 2.0,
    ];
    let weakest = pairs.iter().copied().fold(f64::INFINITY, f64::min);
    limit * c - weakest > 3.0 * rms / std::f64::consts::SQRT_2
}

/// EDGE, MASKED, SATURATED and NEIGHBOUR for the fitting radius of `sigma`.
fn set_geometric_flags(
    image: &Image,
    dets: &mut [Detection],
    base: &[u32],
    sigma: f64,
    sat: Option<f64>,
    params: &Params,
) {
    let rf = params.fit_radius_sigma * sigma;
    let (w, h) = (image.width as i64, image.height as i64);
    for (d, &b) in dets.iter_mut().zip(base) {
        let mut f = b;
        let (i0, i1) = ((d.x - rf).ceil() as i64, (d.x + rf).floor() as i64);
        let (j0, j1) = ((d.y - rf).ceil() as i64, (d.y + rf).floor() as i64);
        if i0 < 0 || j0 < 0 || i1 >= w || j1 >= h {
            f |= flags::EDGE;
        }
        // Saturation is looked for one pixel beyond R_f: a pixel next to a saturated one has
        // taken bleeding charge.
        let rs = rf + 1.5;
        for j in (d.y - rs).ceil().max(0.0) as i64..=((d.y + rs).floor() as i64).min(h - 1) {
            for i in (d.x - rs).ceil().max(0.0) as i64..=((d.x + rs).floor() as i64).min(w - 1) {
                let r2 = (i as f64 - d.x).powi(2) + (j as f64 - d.y).powi(2);
                if r2 > rs * rs {
                    continue;
                }
                let (iu, ju) = (i as usize, j as usize);
                let masked = image.is_masked(iu, ju);
                if masked && r2 <= rf * rf {
                    f |= flags::MASKED;
                }
                if let Some(s) = sat
                    && !masked
                    && image.get(iu, ju) >= s
                {
                    f |= flags::SATURATED;
                }
            }
        }
        d.flags = f;
    }
    // Neighbours: sweep over the stars sorted by x.
    let riso = params.isolation_radius_rf * rf;
    let rhalo = params.halo_radius_rf * rf;
    let reach = riso.max(rhalo);
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|&a, &b| dets[a].x.total_cmp(&dets[b].x));
    let mut crowded = vec![false; dets.len()];
    let mut blended = vec![false; dets.len()];
    for (oa, &a) in order.iter().enumerate() {
        for &b in &order[oa + 1..] {
            if dets[b].x - dets[a].x > reach {
                break;
            }
            let d2 = (dets[b].x - dets[a].x).powi(2) + (dets[b].y - dets[a].y).powi(2);
            let (fa, fb) = (dets[a].flux, dets[b].flux);
            // Two peaks of one segment closer than the isolation distance share light.
            if d2 <= riso * riso && dets[a].segment == dets[b].segment {
                blended[a] = true;
                blended[b] = true;
            }
            if d2 <= riso * riso {
                crowded[a] |= fb > params.isolation_flux_ratio * fa;
                crowded[b] |= fa > params.isolation_flux_ratio * fb;
            }
            if d2 <= rhalo * rhalo {
                crowded[a] |= fb > params.halo_flux_ratio * fa;
                crowded[b] |= fa > params.halo_flux_ratio * fb;
            }
        }
    }
    for ((d, c), b) in dets.iter_mut().zip(crowded).zip(blended) {
        if c {
            d.flags |= flags::NEIGHBOUR;
        }
        if b {
            d.flags |= flags::BLENDED;
        }
    }
}
