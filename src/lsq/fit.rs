//! The window loop of docs/method/centering.md#fitting-window shared by every analytic model: gather S around the current
//! centre, fit, rebuild S around the new centre and refit until S no longer changes.

use super::window::{self, Weighting, WindowInfo};
use super::{LsqError, Model, Options, Pixel, Solution, solve};
use crate::image::Image;

/// Reusable buffers of one caller (one frame or one thread): no allocation per star.
#[derive(Debug, Default)]
pub struct Scratch {
    pub(crate) current: Vec<Pixel>,
    pub(crate) next: Vec<Pixel>,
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
}

/// Fits `model` starting from `p0` (whose first two entries are the centre), rebuilding the disc
/// of `radius_px` around each new centre at most `max_rebuilds` times. The final window is left in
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
    scratch: &mut Scratch,
) -> Result<WindowFit<N>, LsqError> {
    let mut info = window::gather(
        image,
        p0[0],
        p0[1],
        radius_px,
        weighting,
        &mut scratch.current,
    );
    let mut p = p0;
    let mut iterations = 0;
    let mut rebuilds = 0;
    loop {
        let sol = solve(model, &scratch.current, p, opts)?;
        iterations += sol.iterations;
        p = sol.params;
        if !(p[0].is_finite() && p[1].is_finite()) {
            return Err(LsqError::NonFinite);
        }
        let next_info = window::gather(image, p[0], p[1], radius_px, weighting, &mut scratch.next);
        let settled = window::same_pixels(&scratch.current, &scratch.next);
        if settled || rebuilds >= max_rebuilds || !sol.converged {
            return Ok(WindowFit {
                solution: sol,
                iterations,
                rebuilds,
                window_unsettled: !settled,
                info,
                npix: scratch.current.len(),
            });
        }
        std::mem::swap(&mut scratch.current, &mut scratch.next);
        info = next_info;
        rebuilds += 1;
    }
}
