//! Levenberg-Marquardt for the small fits of centering (3 to 6 parameters), written for this
//! problem: fixed-size arrays, no allocation per star, the stopping rule of docs/method/centering.md#fitting-window.
//!
//! Minimises chi2 = sum_k w_k (M_k - model_k(p))^2. The step solves
//! (A + lambda diag A) d = g with A = J^T W J and g = J^T W r, the Marquardt scaling that makes
//! the damping independent of the parameters' units (pixels, counts).

use super::linalg::{cholesky_solve, spd_inverse};

/// One pixel of a fitting window: its centre (0-based), measured value and weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pixel {
    pub x: f64,
    pub y: f64,
    pub value: f64,
    pub weight: f64,
}

/// A model with N parameters. By convention parameters 0 and 1 are the centre (x_c, y_c), which
/// the stopping rule watches.
pub trait Model<const N: usize> {
    /// The model at pixel (x, y) and its gradient with respect to the parameters.
    fn eval(&self, p: &[f64; N], x: f64, y: f64, grad: &mut [f64; N]) -> f64;

    /// The weight of a pixel given the current model value there. The default keeps the
    /// pixel's own weight; model-variance weighting (`weights = "model"`) overrides it, and the
    /// solver then refreshes the weights after every accepted step.
    fn weight(&self, pixel: &Pixel, _model: f64) -> f64 {
        pixel.weight
    }

    /// Whether the weights depend on the model (so must be refreshed).
    fn model_weights(&self) -> bool {
        false
    }

    /// Whether a trial parameter vector is admissible (e.g. a positive width).
    fn admissible(&self, _p: &[f64; N]) -> bool {
        true
    }

    /// Closed bounds [low, high] per parameter. Unlike `admissible`, which only refuses a trial,
    /// a bound holds a parameter whose optimum lies beyond it there while the others keep
    /// converging (docs/method/centering.md#solver): a refused step near a bound makes the
    /// solver creep towards it one damped step at a time.
    fn bounds(&self) -> [(f64, f64); N] {
        [(f64::NEG_INFINITY, f64::INFINITY); N]
    }
}

/// Stopping rule (docs/method/centering.md#solver).
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub max_iter: usize,
    /// |d x_c|, |d y_c| below this (px) ...
    pub tol_position_px: f64,
    /// ... and the relative change of chi2 below this.
    pub tol_chi2_rel: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            max_iter: 50,
            tol_position_px: 1e-6,
            tol_chi2_rel: 1e-10,
        }
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone, Copy)]
pub struct Solution<const N: usize> {
    pub params: [f64; N],
    /// (J^T W J)^-1 times the reduced chi2: the formal covariance of docs/method/centering.md#fitting-window.
    pub covariance: [[f64; N]; N],
    pub chi2: f64,
    /// Number of pixels minus N.
    pub dof: usize,
    pub iterations: usize,
    pub converged: bool,
}

impl<const N: usize> Solution<N> {
    /// Formal standard error of parameter k.
    pub fn error(&self, k: usize) -> f64 {
        self.covariance[k][k].max(0.0).sqrt()
    }

    /// chi2 / dof (NaN when dof is 0).
    pub fn reduced_chi2(&self) -> f64 {
        if self.dof == 0 {
            f64::NAN
        } else {
            self.chi2 / self.dof as f64
        }
    }
}

/// Why a fit could not even start or ended without a solution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LsqError {
    #[error("{pixels} pixels are too few for {params} parameters")]
    TooFewPixels { pixels: usize, params: usize },
    #[error("singular normal matrix")]
    Singular,
    #[error("non-finite model or residual")]
    NonFinite,
}

struct Normal<const N: usize> {
    a: [[f64; N]; N],
    g: [f64; N],
    chi2: f64,
}

/// Evaluates the model at `p` on every pixel into `out` (value, then the N gradient
/// components, per pixel): the one pass of model evaluations a parameter vector costs, kept so
/// that an accepted trial's values serve its weights and normal equations without evaluating
/// the model again. False when a residual is not finite.
fn evaluate<const N: usize, M: Model<N>>(
    model: &M,
    pixels: &[Pixel],
    p: &[f64; N],
    out: &mut [f64],
) -> bool {
    let mut grad = [0.0; N];
    for (px, slot) in pixels.iter().zip(out.chunks_exact_mut(N + 1)) {
        let m = model.eval(p, px.x, px.y, &mut grad);
        if !(px.value - m).is_finite() {
            return false;
        }
        slot[0] = m;
        slot[1..].copy_from_slice(&grad);
    }
    true
}

fn chi2_of<const N: usize>(pixels: &[Pixel], evaluated: &[f64], weights: &[f64]) -> f64 {
    let mut chi2 = 0.0;
    for ((px, e), &w) in pixels
        .iter()
        .zip(evaluated.chunks_exact(N + 1))
        .zip(weights)
    {
        let r = px.value - e[0];
        chi2 += w * r * r;
    }
    chi2
}

fn normal_of<const N: usize>(pixels: &[Pixel], evaluated: &[f64], weights: &[f64]) -> Normal<N> {
    let mut a = [[0.0; N]; N];
    let mut g = [0.0; N];
    for ((px, e), &w) in pixels
        .iter()
        .zip(evaluated.chunks_exact(N + 1))
        .zip(weights)
    {
        let r = px.value - e[0];
        let grad = &e[1..];
        for k in 0..N {
            let wk = w * grad[k];
            g[k] += wk * r;
            for l in 0..=k {
                a[k][l] += wk * grad[l];
            }
        }
    }
    for k in 0..N {
        for l in 0..k {
            a[l][k] = a[k][l];
        }
    }
    Normal {
        a,
        g,
        chi2: chi2_of::<N>(pixels, evaluated, weights),
    }
}

/// The pixels' weights at the evaluated model: their own, or the model's variance.
fn reweigh<const N: usize, M: Model<N>>(
    model: &M,
    pixels: &[Pixel],
    evaluated: &[f64],
    weights: &mut [f64],
) {
    for ((px, e), w) in pixels
        .iter()
        .zip(evaluated.chunks_exact(N + 1))
        .zip(weights)
    {
        *w = if model.model_weights() {
            model.weight(px, e[0])
        } else {
            px.weight
        };
    }
}

thread_local! {
    /// The evaluation buffers of `solve`, kept per thread so that a fit allocates only when its
    /// window is larger than any before on that thread.
    static EVALUATED: std::cell::Cell<Vec<f64>> = const { std::cell::Cell::new(Vec::new()) };
}

/// Weight buffer size that fits a window of radius 3.5 sigma for sigma up to ~7 px on the stack;
/// larger windows fall back to the heap.
const STACK_WEIGHTS: usize = 2048;

/// A damped step that respects the bounds, with the chi2 decrease the linearised model predicts.
struct Step<const N: usize> {
    trial: [f64; N],
    /// trial - p.
    delta: [f64; N],
    /// 2 delta.g - delta.A.delta: the decrease of chi2 if the model were linear.
    predicted: f64,
}

/// Solves (A + lambda diag A) d = g with the parameters on a bound held there
/// (docs/method/centering.md#solver): a parameter on a bound is held when the step would take it
/// out of the box, and the step is solved again without it; a free parameter that the step would
/// carry across its bound shortens the whole step so that it lands on the bound, where the next
/// iteration holds it. Clamping each parameter alone instead would leave the others with a step
/// computed for a move the bound refuses, which is refused in turn, and the fit creeps.
fn bounded_step<const N: usize>(
    cur: &Normal<N>,
    p: &[f64; N],
    bounds: &[(f64, f64); N],
    lambda: f64,
) -> Option<Step<N>> {
    let mut held = [false; N];
    let d = loop {
        let mut damped = cur.a;
        let mut rhs = cur.g;
        for k in 0..N {
            damped[k][k] += lambda * cur.a[k][k].max(1e-300);
        }
        for k in (0..N).filter(|&k| held[k]) {
            for l in 0..N {
                damped[k][l] = 0.0;
                damped[l][k] = 0.0;
            }
            damped[k][k] = 1.0;
            rhs[k] = 0.0;
        }
        let d = cholesky_solve(&damped, &rhs)?;
        let mut again = false;
        for (k, &(lo, hi)) in bounds.iter().enumerate() {
            if !held[k] && ((p[k] <= lo && d[k] < 0.0) || (p[k] >= hi && d[k] > 0.0)) {
                held[k] = true;
                again = true;
            }
        }
        if !again {
            break d;
        }
    };
    let mut alpha = 1.0;
    let mut lands = None;
    for (k, &(lo, hi)) in bounds.iter().enumerate() {
        let end = p[k] + d[k];
        let limit = if end < lo {
            lo
        } else if end > hi {
            hi
        } else {
            continue;
        };
        let a = (limit - p[k]) / d[k];
        if a < alpha {
            alpha = a;
            lands = Some((k, limit));
        }
    }
    let mut trial = *p;
    for k in 0..N {
        trial[k] = (p[k] + alpha * d[k]).clamp(bounds[k].0, bounds[k].1);
    }
    if let Some((k, limit)) = lands {
        trial[k] = limit;
    }
    let mut delta = [0.0; N];
    for k in 0..N {
        delta[k] = trial[k] - p[k];
    }
    let mut predicted = 0.0;
    for k in 0..N {
        let ad: f64 = (0..N).map(|l| cur.a[k][l] * delta[l]).sum();
        predicted += delta[k] * (2.0 * cur.g[k] - ad);
    }
    Some(Step {
        trial,
        delta,
        predicted,
    })
}

/// Fits `model` to `pixels` starting from `p0`.
pub fn solve<const N: usize, M: Model<N>>(
    model: &M,
    pixels: &[Pixel],
    p0: [f64; N],
    opts: &Options,
) -> Result<Solution<N>, LsqError> {
    if pixels.len() <= N {
        return Err(LsqError::TooFewPixels {
            pixels: pixels.len(),
            params: N,
        });
    }
    let mut stack = [0.0f64; STACK_WEIGHTS];
    let mut heap = Vec::new();
    let weights: &mut [f64] = if pixels.len() <= STACK_WEIGHTS {
        &mut stack[..pixels.len()]
    } else {
        heap.resize(pixels.len(), 0.0);
        &mut heap[..]
    };
    // Two evaluations, the current point's and the trial's, swapped when a trial is accepted.
    let mut buffer = EVALUATED.take();
    buffer.resize(2 * pixels.len() * (N + 1), 0.0);
    let (mut here, mut there) = buffer.split_at_mut(pixels.len() * (N + 1));

    let bounds = model.bounds();
    let mut p = p0;
    for (v, &(lo, hi)) in p.iter_mut().zip(&bounds) {
        *v = v.clamp(lo, hi);
    }
    if !evaluate(model, pixels, &p, here) {
        EVALUATED.set(buffer);
        return Err(LsqError::NonFinite);
    }
    reweigh(model, pixels, here, weights);
    let mut cur = normal_of::<N>(pixels, here, weights);
    let mut lambda = 1e-3;
    // Nielsen's (1999) damping update: lambda follows the gain ratio of an accepted step, and a
    // refused step raises it by a factor that doubles while steps keep failing. The former
    // divide-by-10 / times-10 rule alternated between an overshooting and a crawling step.
    let mut nu = 2.0;
    let mut converged = false;
    let mut iterations = 0;
    while iterations < opts.max_iter {
        iterations += 1;
        let Some(step) = bounded_step(&cur, &p, &bounds, lambda) else {
            (lambda, nu) = (lambda * nu, nu * 2.0);
            if lambda > 1e12 {
                break;
            }
            continue;
        };
        let trial = step.trial;
        let trial_chi2 = (model.admissible(&trial) && evaluate(model, pixels, &trial, there))
            .then(|| chi2_of::<N>(pixels, there, weights));
        match trial_chi2 {
            Some(c) if c <= cur.chi2 => {
                let rel = (cur.chi2 - c) / cur.chi2.max(f64::MIN_POSITIVE);
                let gain = if step.predicted > 0.0 {
                    (cur.chi2 - c) / step.predicted
                } else {
                    1.0
                };
                lambda = (lambda * (1.0f64 / 3.0).max(1.0 - (2.0 * gain - 1.0).powi(3))).max(1e-12);
                nu = 2.0;
                p = trial;
                std::mem::swap(&mut here, &mut there);
                if model.model_weights() {
                    reweigh(model, pixels, here, weights);
                }
                cur = normal_of::<N>(pixels, here, weights);
                let d = step.delta;
                let small_step = d[0].abs() < opts.tol_position_px
                    && (N < 2 || d[1].abs() < opts.tol_position_px);
                if small_step && rel < opts.tol_chi2_rel.max(1e-15) {
                    converged = true;
                    break;
                }
                if small_step && rel < 1e-8 && c == 0.0 {
                    converged = true;
                    break;
                }
            }
            _ => {
                (lambda, nu) = (lambda * nu, nu * 2.0);
                // No downhill step exists at machine precision: this is the minimum.
                if lambda > 1e12 {
                    converged = true;
                    break;
                }
            }
        }
    }
    EVALUATED.set(buffer);
    let inv = spd_inverse(&cur.a).ok_or(LsqError::Singular)?;
    let dof = pixels.len() - N;
    let scale = cur.chi2 / dof as f64;
    let mut covariance = inv;
    for row in covariance.iter_mut() {
        for v in row.iter_mut() {
            *v *= scale;
        }
    }
    Ok(Solution {
        params: p,
        covariance,
        chi2: cur.chi2,
        dof,
        iterations,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sampled Gaussian plus baseline, to check the solver on exact data.
    struct Gauss;
    impl Model<5> for Gauss {
        fn eval(&self, p: &[f64; 5], x: f64, y: f64, g: &mut [f64; 5]) -> f64 {
            let (dx, dy) = (x - p[0], y - p[1]);
            let s2 = p[3] * p[3];
            let e = (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
            g[0] = p[2] * e * dx / s2;
            g[1] = p[2] * e * dy / s2;
            g[2] = e;
            g[3] = p[2] * e * (dx * dx + dy * dy) / (s2 * p[3]);
            g[4] = 1.0;
            p[2] * e + p[4]
        }
        fn admissible(&self, p: &[f64; 5]) -> bool {
            p[3] > 0.0
        }
    }

    #[test]
    fn recovers_exact_gaussian() {
        let truth = [10.3, 9.8, 500.0, 2.0, 100.0];
        let mut px = Vec::new();
        let mut g = [0.0; 5];
        for j in 0..21 {
            for i in 0..21 {
                let (x, y) = (i as f64, j as f64);
                px.push(Pixel {
                    x,
                    y,
                    value: Gauss.eval(&truth, x, y, &mut g),
                    weight: 1.0,
                });
            }
        }
        let sol = solve(
            &Gauss,
            &px,
            [10.0, 10.0, 400.0, 2.5, 90.0],
            &Options::default(),
        )
        .unwrap();
        assert!(sol.converged);
        for k in 0..5 {
            assert!(
                (sol.params[k] - truth[k]).abs() < 1e-8,
                "param {k}: {:?}",
                sol.params
            );
        }
    }

    #[test]
    fn too_few_pixels_is_an_error() {
        let px = vec![
            Pixel {
                x: 0.0,
                y: 0.0,
                value: 1.0,
                weight: 1.0
            };
            3
        ];
        assert!(matches!(
            solve(&Gauss, &px, [0.0, 0.0, 1.0, 1.0, 0.0], &Options::default()),
            Err(LsqError::TooFewPixels { .. })
        ));
    }
}
