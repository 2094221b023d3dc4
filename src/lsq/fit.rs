//! The window loop of docs/method/centering.md#fitting-window shared by every analytic model: gather S around the current
//! centre, fit, rebuild S around the new centre and refit until S no longer changes.

use super::hits::{HitTest, PASSES as HIT_PASSES, drop_hits, within as hits_within};
use super::window::{self, Weighting, WindowInfo};
use super::{LsqError, Model, Options, Pixel, Solution, solve};
use crate::image::Image;

/// Reusable buffers of one caller (one frame or one thread): no allocation per star.
#[derive(Debug, Default)]
pub struct Scratch {
    pub(crate) current: Vec<Pixel>,
    pub(crate) next: Vec<Pixel>,
    /// The model at the final window's pixels, for the hit test.
    model: Vec<f64>,
    /// Pixel centres left out as hits (docs/method/centering.md#hit-pixels).
    pub(crate) hits: Vec<(f64, f64)>,
}

impl Scratch {
    /// Gathers the window about (xc, yc) into `next` (or `current`), without the pixels taken as hits.
    fn gather(
        &mut self,
        into_next: bool,
        image: &Image,
        xc: f64,
        yc: f64,
        radius_px: f64,
        weighting: Weighting,
    ) -> WindowInfo {
        let out = if into_next {
            &mut self.next
        } else {
            &mut self.current
        };
        let info = window::gather(image, xc, yc, radius_px, weighting, out);
        drop_hits(out, &self.hits);
        info
    }
}

/// A converged (or at least finished) fit with its final window.
#[derive(Debug, Clone, Copy)]
pub struct WindowFit<const N: usize> {
    pub solution: Solution<N>,
    /// LM iterations summed over all window rebuilds.
    pub iterations: usize,
    /// Number of times S was rebuilt (0 = the first window was final).
    pub rebuilds: usize,
    /// The final window did not settle within `max_rebuilds`.
    pub window_unsettled: bool,
    pub info: WindowInfo,
    pub npix: usize,
    /// Pixels left out of the final fit as hits.
    pub hits: usize,
}

/// Fits `model` starting from `p0` (whose first two entries are the centre), rebuilding the disc
/// of `radius_px` around each new centre at most `max_rebuilds` times. With `hits`, a converged
/// fit's hit pixels are left out and the star refitted. The final window is left in
/// `scratch.current`.
#[allow(clippy::too_many_arguments)]
pub fn fit_in_window<const N: usize, M: Model<N>>(
    model: &M,
    image: &Image,
    p0: [f64; N],
    radius_px: f64,
    weighting: Weighting,
    opts: &Options,
    max_rebuilds: usize,
    hits: Option<&HitTest>,
    scratch: &mut Scratch,
) -> Result<WindowFit<N>, LsqError> {
    scratch.hits.clear();
    let mut info = scratch.gather(false, image, p0[0], p0[1], radius_px, weighting);
    let mut p = p0;
    let mut iterations = 0;
    let mut rebuilds = 0;
    let mut passes = 0;
    // The fit before the last hit pass: what the star keeps if the refit without its hits
    // fails (a converged fit is not given up for a pixel test).
    let mut before_hits: Option<WindowFit<N>> = None;
    loop {
        let sol = match (solve(model, &scratch.current, p, opts), before_hits) {
            (Ok(sol), _) if sol.converged => sol,
            (_, Some(prev)) => return Ok(prev),
            (Ok(sol), None) => sol,
            (Err(e), None) => return Err(e),
        };
        iterations += sol.iterations;
        p = sol.params;
        if !(p[0].is_finite() && p[1].is_finite()) {
            return before_hits.ok_or(LsqError::NonFinite);
        }
        let next_info = scratch.gather(true, image, p[0], p[1], radius_px, weighting);
        let settled = window::same_pixels(&scratch.current, &scratch.next);
        if settled || rebuilds >= max_rebuilds || !sol.converged {
            let fit = WindowFit {
                solution: sol,
                iterations,
                rebuilds,
                window_unsettled: !settled,
                info,
                npix: scratch.current.len(),
                hits: hits_within(&scratch.hits, p[0], p[1], radius_px),
            };
            if let Some(test) = hits.filter(|_| sol.converged && passes < HIT_PASSES) {
                let mut grad = [0.0; N];
                scratch.model.clear();
                scratch.model.extend(
                    scratch
                        .current
                        .iter()
                        .map(|px| model.eval(&p, px.x, px.y, &mut grad)),
                );
                let before = scratch.hits.len();
                if test.find(&scratch.current, &scratch.model, &mut scratch.hits) > 0 {
                    passes += 1;
                    before_hits = Some(fit);
                    drop_hits(&mut scratch.current, &scratch.hits[before..]);
                    continue;
                }
            }
            return Ok(fit);
        }
        std::mem::swap(&mut scratch.current, &mut scratch.next);
        info = next_info;
        rebuilds += 1;
    }
}
