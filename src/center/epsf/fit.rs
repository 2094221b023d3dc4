//! The E and T fits of docs/method/centering.md#epsf-model: model f psi(x - x_c, y - y_c) + B over the window S of
//! 4.1, B fixed at the local background (or free), weights 1/M by default. One routine serves
//! the built ePSF (`epsf`) and the exact generating profile (`true_epsf`).

use super::stats::clipped_median_std;
use crate::center::bound::NoiseModel;
use crate::flags;
use crate::image::Image;
use crate::lsq::hits::{drop_hits, within as hits_within};
use crate::lsq::models::VarianceModel;
use crate::lsq::window::{gather, same_pixels};
use crate::lsq::{self, HitTest, Model, Options, Pixel, Weighting};
use crate::psf::{AxisWeights, Epsf, PsfField};

/// Settings of one E/T fit.
#[derive(Debug, Clone, Copy)]
pub struct FitParams {
    /// R_f (px): pixels whose centres lie within it of the current centre are fitted.
    pub fit_radius_px: f64,
    pub weighting: Weighting,
    pub noise: NoiseModel,
    /// Fit B as a fourth parameter instead of holding the local background.
    pub background_free: bool,
    /// Rebuilds of S around the new centre (docs/method/centering.md#fitting-window: at most 3).
    pub max_window_rebuilds: usize,
    /// A centre that moved further than this from the start is flagged `FIT_MOVED`.
    pub max_shift_px: f64,
    pub lsq: Options,
    /// Leave hit pixels out and refit (docs/method/centering.md#hit-pixels).
    pub clip_hits: bool,
}

impl FitParams {
    pub fn new(fit_radius_px: f64) -> Self {
        FitParams {
            fit_radius_px,
            weighting: Weighting::Counts,
            noise: NoiseModel::default(),
            background_free: false,
            max_window_rebuilds: 3,
            max_shift_px: 1.5,
            lsq: Options::default(),
            clip_hits: false,
        }
    }
}

/// The result of one fit. `flags` holds the fit-failure bits of `crate::flags` (and EDGE /
/// MASKED when the window left the frame or held masked pixels); a star with
/// `flags & FIT_FAILED != 0` has no usable position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpsfFit {
    pub x: f64,
    pub y: f64,
    pub flux: f64,
    pub background: f64,
    pub x_err: f64,
    pub y_err: f64,
    pub flux_err: f64,
    pub reduced_chi2: f64,
    pub n_pixels: usize,
    pub iterations: usize,
    /// Windows fitted (1 + rebuilds of S).
    pub windows: usize,
    pub flags: u32,
}

impl EpsfFit {
    pub fn ok(&self) -> bool {
        self.flags & flags::FIT_FAILED == 0
    }
}

/// Errors that leave a star without any fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("star at ({x:.2}, {y:.2}): {source}")]
    Lsq {
        x: f64,
        y: f64,
        source: lsq::LsqError,
    },
    #[error("star at ({x:.2}, {y:.2}): no background pixels in the annulus")]
    NoBackground { x: f64, y: f64 },
}

/// Local background: the 3-sigma-clipped median (and std) of the unmasked pixels with
/// r_in <= r <= r_out of (x, y) (docs/method/centering.md#local-background: [R_f + 3, R_f + 8]).
pub fn local_background(
    image: &Image,
    x: f64,
    y: f64,
    r_in: f64,
    r_out: f64,
) -> Option<(f64, f64)> {
    let mut v =
        Vec::with_capacity((std::f64::consts::PI * (r_out * r_out - r_in * r_in)) as usize + 8);
    let (i0, i1) = (
        (x - r_out).ceil().max(0.0) as i64,
        (x + r_out).floor() as i64,
    );
    let (j0, j1) = (
        (y - r_out).ceil().max(0.0) as i64,
        (y + r_out).floor() as i64,
    );
    let (ri2, ro2) = (r_in * r_in, r_out * r_out);
    for j in j0..=j1.min(image.height as i64 - 1) {
        for i in i0..=i1.min(image.width as i64 - 1) {
            let d2 = (i as f64 - x).powi(2) + (j as f64 - y).powi(2);
            if d2 < ri2 || d2 > ro2 || image.is_masked(i as usize, j as usize) {
                continue;
            }
            v.push(image.get(i as usize, j as usize));
        }
    }
    clipped_median_std(&mut v, 3.0, 10)
}

/// V = max(model - B, 0)/G + the frame's variance floor at B (docs/method/centering.md#objective-and-weights).
#[inline]
fn variance(noise: &NoiseModel, model: f64, b: f64) -> f64 {
    (model - b).max(0.0) / noise.gain_e_per_adu + noise.floor_adu2(noise.sky_at(b))
}

/// flux x ePSF + background over (x, y, flux) with the background held (N = 3), or over
/// (x, y, flux, background) with it fitted (N = 4).
struct EpsfModel<'a> {
    psf: &'a dyn Epsf,
    /// The held background, and the start of a fitted one.
    background: f64,
    weighting: Weighting,
    noise: NoiseModel,
    /// A separable table's weights along x per pixel column and along y per pixel row, at the
    /// centre being evaluated (None for an ePSF that is not separable).
    axes: Option<std::cell::RefCell<[AxisCache; 2]>>,
}

/// One axis's interpolation weights by integer pixel coordinate, for one centre coordinate:
/// the same numbers `value_grad` computes per pixel, computed once per column or row.
struct AxisCache {
    centre: f64,
    /// The pixel coordinate of slot 0: 32 px below the centre, whatever order the window's
    /// pixels come in.
    base: f64,
    /// Bumped at each new centre: a slot is valid when it carries the current generation.
    generation: u32,
    slots: [(u32, AxisWeights); AXIS_SLOTS],
}

/// Slots per axis (on the stack: no allocation per star): windows up to 32 px in radius; a
/// pixel beyond is computed directly.
const AXIS_SLOTS: usize = 64;

impl AxisCache {
    fn new() -> Self {
        AxisCache {
            centre: f64::NAN,
            base: 0.0,
            generation: 0,
            slots: [(0, AxisWeights(None)); AXIS_SLOTS],
        }
    }

    #[inline]
    fn get(&mut self, psf: &dyn Epsf, coord: f64, centre: f64) -> Option<AxisWeights> {
        if centre.to_bits() != self.centre.to_bits() {
            self.centre = centre;
            self.base = centre.floor() - (AXIS_SLOTS / 2) as f64;
            self.generation += 1;
        }
        let k = coord - self.base;
        if k.fract() != 0.0 || !(0.0..AXIS_SLOTS as f64).contains(&k) {
            return psf.axis_weights(coord - centre);
        }
        let slot = &mut self.slots[k as usize];
        if slot.0 != self.generation {
            *slot = (self.generation, psf.axis_weights(coord - centre)?);
        }
        Some(slot.1)
    }
}

impl EpsfModel<'_> {
    #[inline]
    fn value_grad(&self, x: f64, y: f64, cx: f64, cy: f64) -> (f64, f64, f64) {
        let Some(axes) = &self.axes else {
            return self.psf.value_grad(x - cx, y - cy);
        };
        let mut axes = axes.borrow_mut();
        let [ax, ay] = &mut *axes;
        match (ax.get(self.psf, x, cx), ay.get(self.psf, y, cy)) {
            (Some(wx), Some(wy)) => self.psf.value_grad_from(&wx, &wy),
            _ => self.psf.value_grad(x - cx, y - cy),
        }
    }
}

impl<const N: usize> Model<N> for EpsfModel<'_> {
    #[inline]
    fn eval(&self, p: &[f64; N], x: f64, y: f64, g: &mut [f64; N]) -> f64 {
        let (v, gx, gy) = self.value_grad(x, y, p[0], p[1]);
        g[0] = -p[2] * gx;
        g[1] = -p[2] * gy;
        g[2] = v;
        let b = if N == 4 {
            g[3] = 1.0;
            p[3]
        } else {
            self.background
        };
        p[2] * v + b
    }
    fn weight(&self, px: &Pixel, model: f64) -> f64 {
        match self.weighting {
            // The variance uses the held or starting background: the weight cannot see p[3].
            Weighting::Model => 1.0 / variance(&self.noise, model, self.background).max(1e-12),
            _ => px.weight,
        }
    }
    fn model_weights(&self) -> bool {
        self.weighting == Weighting::Model
    }
}

/// Linear flux estimate given the centre: f = sum w psi (M - B) / sum w psi^2.
fn initial_flux(psf: &dyn Epsf, pixels: &[Pixel], x0: f64, y0: f64, b: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for p in pixels {
        let v = psf.value(p.x - x0, p.y - y0);
        num += p.weight * v * (p.value - b);
        den += p.weight * v * v;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// A finished fit as the hit loop keeps it: (x, y, flux, background), their errors, the reduced
/// chi2, the window's pixel count and how many hits had been taken.
type Snapshot = ([f64; 4], [f64; 3], f64, usize, usize);

/// Fits one star starting at (x0, y0) with background `background` (held, or the start of B).
pub fn fit_star(
    image: &Image,
    psf: &dyn Epsf,
    x0: f64,
    y0: f64,
    background: f64,
    params: &FitParams,
) -> Result<EpsfFit, FitError> {
    let mut pixels = Vec::with_capacity(256);
    let mut next = Vec::with_capacity(256);
    let mut hits: Vec<(f64, f64)> = Vec::new();
    let gather_unhit = |x: f64, y: f64, out: &mut Vec<Pixel>, hits: &[(f64, f64)]| {
        let info = gather(image, x, y, params.fit_radius_px, params.weighting, out);
        drop_hits(out, hits);
        info
    };
    let mut info = gather_unhit(x0, y0, &mut pixels, &hits);
    let f0 = initial_flux(psf, &pixels, x0, y0, background);
    let f0 = if f0 > 0.0 {
        f0
    } else {
        pixels
            .iter()
            .map(|p| p.value - background)
            .sum::<f64>()
            .max(1.0)
    };
    let lsq_err = |source| FitError::Lsq {
        x: x0,
        y: y0,
        source,
    };
    let mut p4 = [x0, y0, f0, background];
    let mut iterations = 0;
    let (mut cov, mut chi2r, mut converged);
    let m = EpsfModel {
        psf,
        background,
        weighting: params.weighting,
        noise: params.noise,
        axes: psf
            .axis_weights(0.0)
            .map(|_| std::cell::RefCell::new([AxisCache::new(), AxisCache::new()])),
    };
    let hit_test = params.clip_hits.then(|| {
        HitTest::new(VarianceModel {
            gain_e_per_adu: params.noise.gain_e_per_adu,
            background_adu: background,
            floor_adu2: params.noise.floor_adu2(params.noise.sky_at(background)),
        })
    });
    let mut passes = 0;
    let mut rebuilds = 0;
    // The fit before the last hit pass, (p4, errors, chi2, pixels, hits): what the star keeps
    // if its refit without the hits fails.
    let mut before_hits: Option<Snapshot> = None;
    let mut npix;
    loop {
        let solved = if params.background_free {
            lsq::solve(&m, &pixels, p4, &params.lsq).map(|s| {
                (
                    s.params,
                    [s.error(0), s.error(1), s.error(2)],
                    s.reduced_chi2(),
                    s.converged,
                    s.iterations,
                )
            })
        } else {
            lsq::solve(&m, &pixels, [p4[0], p4[1], p4[2]], &params.lsq).map(|s| {
                let q = s.params;
                (
                    [q[0], q[1], q[2], background],
                    [s.error(0), s.error(1), s.error(2)],
                    s.reduced_chi2(),
                    s.converged,
                    s.iterations,
                )
            })
        };
        let refit_failed = match &solved {
            Ok((q, _, _, ok, _)) => !ok || !q[0].is_finite() || !q[1].is_finite(),
            Err(_) => true,
        };
        if let (true, Some((q, e, c, n, h))) = (refit_failed, before_hits) {
            (p4, cov, chi2r, converged, npix) = (q, e, c, true, n);
            hits.truncate(h);
            break;
        }
        let (q, e, c, ok, it) = solved.map_err(lsq_err)?;
        (p4, cov, chi2r, converged, npix) = (q, e, c, ok, pixels.len());
        iterations += it;
        if !p4[0].is_finite() || !p4[1].is_finite() {
            break;
        }
        let ni = gather_unhit(p4[0], p4[1], &mut next, &hits);
        if rebuilds < params.max_window_rebuilds && !same_pixels(&pixels, &next) {
            std::mem::swap(&mut pixels, &mut next);
            info = ni;
            rebuilds += 1;
            continue;
        }
        // The window is final: a converged fit's hit pixels go and the star is fitted again.
        let Some(test) = hit_test
            .as_ref()
            .filter(|_| converged && passes < lsq::hits::PASSES)
        else {
            break;
        };
        let model: Vec<f64> = pixels
            .iter()
            .map(|px| p4[2] * psf.value(px.x - p4[0], px.y - p4[1]) + p4[3])
            .collect();
        let before = hits.len();
        if test.find(&pixels, &model, &mut hits) == 0 {
            break;
        }
        passes += 1;
        before_hits = Some((p4, cov, chi2r, pixels.len(), before));
        drop_hits(&mut pixels, &hits[before..]);
    }
    let mut fl = 0;
    if !converged {
        fl |= flags::FIT_NO_CONVERGENCE;
    }
    if ((p4[0] - x0).powi(2) + (p4[1] - y0).powi(2)).sqrt() > params.max_shift_px
        || !p4[0].is_finite()
        || !p4[1].is_finite()
    {
        fl |= flags::FIT_MOVED;
    }
    if p4[2].is_nan() || p4[2] <= 0.0 {
        fl |= flags::FIT_BAD_FLUX;
    }
    if info.leaves_frame {
        fl |= flags::EDGE;
    }
    if info.masked > 0 {
        fl |= flags::MASKED;
    }
    if hits_within(&hits, p4[0], p4[1], params.fit_radius_px) > 0 {
        fl |= flags::HITS_CLIPPED;
    }
    Ok(EpsfFit {
        x: p4[0],
        y: p4[1],
        flux: p4[2],
        background: p4[3],
        x_err: cov[0],
        y_err: cov[1],
        flux_err: cov[2],
        reduced_chi2: chi2r,
        n_pixels: npix,
        iterations,
        windows: rebuilds + 1,
        flags: fl,
    })
}

/// A star to fit: its start and, optionally, a known background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitStar {
    pub x: f64,
    pub y: f64,
    /// None: measured in the annulus [R_f + 3, R_f + 8].
    pub background: Option<f64>,
    /// The detection's flags: a `COSMIC` detection is the hit itself, so it is not looked for
    /// hits (docs/method/centering.md#hit-pixels).
    pub flags: u32,
}

impl From<&super::Candidate> for FitStar {
    /// A candidate fitted where it is, with its known background (if any) and flags.
    fn from(c: &super::Candidate) -> Self {
        FitStar {
            x: c.x,
            y: c.y,
            background: c.background,
            flags: c.flags,
        }
    }
}

/// Fits every star with the local ePSF of `field` (the `true_epsf` method with the generating
/// profile, or `epsf` with a built table). Errors become flagged entries, index-aligned with
/// `stars`.
pub fn fit_all(
    image: &Image,
    stars: &[FitStar],
    field: &dyn PsfField,
    params: &FitParams,
) -> Vec<EpsfFit> {
    stars
        .iter()
        .map(|s| {
            let rf = params.fit_radius_px;
            let b = s
                .background
                .or_else(|| local_background(image, s.x, s.y, rf + 3.0, rf + 8.0).map(|b| b.0));
            let failed = |bits: u32| EpsfFit {
                x: s.x,
                y: s.y,
                flags: bits,
                ..Default::default()
            };
            let Some(b) = b else {
                return failed(flags::FIT_TOO_FEW_PIXELS | flags::EDGE);
            };
            let psf = field.at(s.x, s.y);
            let own = FitParams {
                clip_hits: params.clip_hits && s.flags & flags::COSMIC == 0,
                ..*params
            };
            match fit_star(image, psf.as_ref(), s.x, s.y, b, &own) {
                Ok(f) => f,
                Err(FitError::Lsq {
                    source: lsq::LsqError::TooFewPixels { .. },
                    ..
                }) => failed(flags::FIT_TOO_FEW_PIXELS),
                Err(_) => failed(flags::FIT_NO_CONVERGENCE),
            }
        })
        .collect()
}
