//! The ePSF builder of docs/method/epsf.md#builder (after Anderson & King 2000 and photutils' EPSFBuilder):
//! residual sampling to the nearest node, per-node clipped median, hole filling, smoothing,
//! recentring, normalisation and refits of the sampling stars, iterated to convergence.

use super::fit::{EpsfFit, FitParams, fit_star};
use super::grid::{EpsfGrid, GridError, Interpolation};
use super::kernel::{Kernel, KernelError, KernelKind, auto_kernel_size};
use super::stats::clipped_median_sorted;
use crate::image::Image;
use crate::psf::Epsf;
use crate::stats::median;
use std::sync::Arc;

/// How the table is recentred after each update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recentre {
    /// First moment over the nodes within 0.85 FWHM of the centre.
    #[default]
    Moment,
    /// Anderson & King: psi(+1/2, 0) = psi(-1/2, 0), likewise in y.
    Symmetry,
}

impl Recentre {
    pub fn name(&self) -> &'static str {
        match self {
            Recentre::Moment => "moment",
            Recentre::Symmetry => "symmetry",
        }
    }
}

/// What the kernel smooths in step 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Smoothing {
    /// psi <- K * (psi + R), as docs/method/epsf.md#builder and photutils.
    #[default]
    Table,
    /// psi <- psi + K * R.
    Update,
    /// psi <- (2K - K^2) * (psi + R).
    Twicing,
}

/// Weights of the residual samples in the per-node (weighted) median.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeWeights {
    /// Every sample counts once (times its star's fiducial weight): docs/method/epsf.md#builder.
    #[default]
    Equal,
    /// Samples weighted by f_s^2 / V, the inverse variance of the normalised residual.
    InverseVariance,
}

/// A star used to build the ePSF: initial centre (e.g. a G fit), local background, and
/// optionally an initial flux (otherwise the sum of M - B within R_E).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplingStar {
    pub x: f64,
    pub y: f64,
    pub background: f64,
    pub flux: Option<f64>,
}

/// Builder settings. `ovs` and `kernel_size` are resolved values (see `Params` for the rules).
#[derive(Debug, Clone)]
pub struct BuildParams {
    pub fwhm_px: f64,
    pub ovs: usize,
    /// Half-size R_E (px).
    pub half_size_px: usize,
    pub kernel: KernelKind,
    pub kernel_size: usize,
    pub smoothing: Smoothing,
    pub node_weights: NodeWeights,
    pub recentre: Recentre,
    pub interpolation: Interpolation,
    pub max_iter: usize,
    pub tol_px: f64,
    pub clip_sigma: f64,
    pub clip_passes: usize,
    /// Stars whose reduced chi2 exceeds this multiple of the median are dropped.
    pub chi2_drop_factor: f64,
    /// Below `min_stars_per_ovs * ovs` (effective) stars, warn and widen the kernel 1.5x.
    pub min_stars_per_ovs: f64,
    /// Fewer stars than this: refuse to build.
    pub min_stars: usize,
    /// The refits of step 8 (B held at each star's background unless `background_free`).
    pub fit: FitParams,
}

impl BuildParams {
    /// docs/method/epsf.md#builder defaults for a frame of FWHM `fwhm_px` fitted within `fit_radius_px`.
    pub fn new(fwhm_px: f64, fit_radius_px: f64) -> Self {
        let ovs = super::grid::auto_ovs(fwhm_px);
        BuildParams {
            fwhm_px,
            ovs,
            half_size_px: super::grid::half_size_px(fwhm_px, fit_radius_px),
            kernel: KernelKind::SeparableQuartic,
            kernel_size: auto_kernel_size(fwhm_px, ovs),
            smoothing: Smoothing::Table,
            node_weights: NodeWeights::Equal,
            recentre: Recentre::Moment,
            interpolation: Interpolation::Spline,
            max_iter: 10,
            tol_px: 1e-3,
            clip_sigma: 3.0,
            clip_passes: 10,
            chi2_drop_factor: 5.0,
            min_stars_per_ovs: 15.0,
            min_stars: 5,
            fit: FitParams::new(fit_radius_px),
        }
    }
}

/// Builder errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("{found} sampling stars survive, at least {needed} are needed to build an ePSF")]
    TooFewStars { found: usize, needed: usize },
    #[error("ePSF kernel: {0}")]
    Kernel(#[from] KernelError),
    #[error("ePSF table: {0}")]
    Grid(#[from] GridError),
    #[error("ePSF builder: {0}")]
    Invalid(String),
}

/// What became of a sampling star.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StarStatus {
    Used,
    /// Its refit failed after iteration 3 (or it never produced samples).
    DroppedFit,
    /// Reduced chi2 above `chi2_drop_factor` x the median.
    DroppedChi2,
}

/// A sampling star with its final state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledStar {
    pub x0: f64,
    pub y0: f64,
    pub x: f64,
    pub y: f64,
    pub flux: f64,
    pub background: f64,
    /// Weight of the star's samples (1, or its bilinear fiducial weight).
    pub weight: f64,
    pub status: StarStatus,
    pub fit: Option<EpsfFit>,
}

/// One line of the builder log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationLog {
    pub iteration: usize,
    pub stars_used: usize,
    pub samples: usize,
    pub empty_nodes: usize,
    /// Total recentring shift applied to the table (px).
    pub recentre_x_px: f64,
    pub recentre_y_px: f64,
    pub max_shift_px: f64,
    pub median_shift_px: f64,
    pub median_reduced_chi2: f64,
    pub dropped: usize,
}

/// A built ePSF and its provenance.
#[derive(Debug, Clone)]
pub struct BuiltEpsf {
    pub grid: Arc<EpsfGrid>,
    pub recentre: Recentre,
    pub kernel: KernelKind,
    pub kernel_size: usize,
    /// Samples per node of the last pass, N x N row-major.
    pub sample_counts: Vec<u32>,
    pub stars: Vec<SampledStar>,
    pub log: Vec<IterationLog>,
    pub warnings: Vec<String>,
    pub converged: bool,
    /// Sum of the sample weights of the stars used (the star count when unweighted).
    pub effective_stars: f64,
}

impl BuiltEpsf {
    pub fn ovs(&self) -> usize {
        self.grid.ovs()
    }
    pub fn half_size_px(&self) -> usize {
        self.grid.half_size_px()
    }
    /// The builder log as text (one line per iteration, warnings first).
    pub fn log_text(&self) -> String {
        let mut s = String::new();
        for w in &self.warnings {
            s.push_str(&format!("warning: {w}\n"));
        }
        s.push_str(&format!(
            "ovs {} R_E {} N {} kernel {:?} {} recentre {} effective_stars {:.1} converged {}\n",
            self.ovs(),
            self.half_size_px(),
            self.grid.size(),
            self.kernel,
            self.kernel_size,
            self.recentre.name(),
            self.effective_stars,
            self.converged
        ));
        s.push_str("iter stars samples empty_nodes recentre_x recentre_y max_shift median_shift median_chi2r dropped\n");
        for l in &self.log {
            s.push_str(&format!(
                "{} {} {} {} {:.3e} {:.3e} {:.3e} {:.3e} {:.4} {}\n",
                l.iteration,
                l.stars_used,
                l.samples,
                l.empty_nodes,
                l.recentre_x_px,
                l.recentre_y_px,
                l.max_shift_px,
                l.median_shift_px,
                l.median_reduced_chi2,
                l.dropped
            ));
        }
        s
    }
}

impl Epsf for BuiltEpsf {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.grid.value(dx, dy)
    }
    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        self.grid.value_grad(dx, dy)
    }
    fn support_radius(&self) -> f64 {
        self.grid.support_radius()
    }
}

/// Builds the ePSF from `stars` (all weight 1).
pub fn build(
    image: &Image,
    stars: &[SamplingStar],
    params: &BuildParams,
) -> Result<BuiltEpsf, BuildError> {
    let w = vec![1.0; stars.len()];
    build_weighted(image, stars, &w, params)
}

/// A non-converged build ends on the table of its best iteration when its last one fits the
/// sampling stars this much worse (median reduced chi2); below it the difference is noise.
const DIVERGED_CHI2_RATIO: f64 = 1.5;

/// The iteration whose refits had the lowest median reduced chi2, with what it left.
struct Best {
    iteration: usize,
    chi2: f64,
    grid: EpsfGrid,
    states: Vec<State>,
    counts: Vec<u32>,
}

#[derive(Clone, Copy)]
struct State {
    x: f64,
    y: f64,
    f: f64,
    b: f64,
    w: f64,
    status: StarStatus,
    /// Skipped in the current pass (its last refit failed).
    skip: bool,
    fit: Option<EpsfFit>,
}

/// Builds the ePSF with per-star sample weights (the fiducial builds of docs/method/epsf.md#spatially-variable-epsf: the
/// node statistic becomes the weighted median; weight 0 excludes a star).
pub fn build_weighted(
    image: &Image,
    stars: &[SamplingStar],
    weights: &[f64],
    params: &BuildParams,
) -> Result<BuiltEpsf, BuildError> {
    check_inputs(stars, weights, params)?;
    let geo = Geometry::of(params);
    let mut warnings = Vec::new();
    let mut st = initial_states(image, stars, weights, geo.r_e);
    let n_used = st.iter().filter(|s| s.status == StarStatus::Used).count();
    if n_used < params.min_stars {
        return Err(BuildError::TooFewStars {
            found: n_used,
            needed: params.min_stars,
        });
    }
    let (kernel_size, kernel) = choose_kernel(&st, geo.n, params, &mut warnings)?;
    let mut it = Iteration::new(geo.n);
    let mut converged = false;
    let mut best: Option<Best> = None;
    for iteration in 1..=params.max_iter {
        let done = it.step(image, &mut st, &kernel, geo, params, iteration)?;
        let chi2 = it.log.last().map_or(f64::NAN, |l| l.median_reduced_chi2);
        if let Some(grid) = &it.grid
            && chi2.is_finite()
            && best.as_ref().is_none_or(|b| chi2 < b.chi2)
        {
            best = Some(Best {
                iteration,
                chi2,
                grid: grid.clone(),
                states: st.clone(),
                counts: it.counts.clone(),
            });
        }
        if done {
            converged = true;
            break;
        }
    }
    if !converged {
        warnings.push(format!(
            "not converged after {} iterations (last max shift {:.2e} px, tol {:.1e})",
            params.max_iter,
            it.log.last().map_or(f64::NAN, |l| l.max_shift_px),
            params.tol_px
        ));
        let last = it.log.last().map_or(f64::NAN, |l| l.median_reduced_chi2);
        // A build that wandered off (sparse nodes, one mis-centred star pulling the table)
        // fits its own stars worse than an earlier table did: that table is kept, as a damped
        // solver keeps its best step (a 1-m frame at R_f 3.5 sigma, 36 stars: median reduced
        // chi2 4.4 at pass 1 and 24-35 after; bright stars 0.27 -> 0.062 px, docs/epsf.md).
        if let Some(b) = best.take_if(|b| last.is_nan() || last > DIVERGED_CHI2_RATIO * b.chi2) {
            warnings.push(format!(
                "median reduced chi2 {last:.2} at the last iteration against {:.2} at iteration {}: that iteration's table kept",
                b.chi2, b.iteration
            ));
            it.grid = Some(b.grid);
            it.counts = b.counts;
            st = b.states;
        }
    }
    let Some(grid) = it.grid else {
        return Err(BuildError::Invalid("no iteration ran".into()));
    };
    let effective_stars = effective(&st);
    let out_stars = stars
        .iter()
        .zip(&st)
        .map(|(s0, s)| SampledStar {
            x0: s0.x,
            y0: s0.y,
            x: s.x,
            y: s.y,
            flux: s.f,
            background: s.b,
            weight: s.w,
            status: s.status,
            fit: s.fit,
        })
        .collect();
    Ok(BuiltEpsf {
        grid: Arc::new(grid),
        recentre: params.recentre,
        kernel: params.kernel,
        kernel_size,
        sample_counts: it.counts,
        stars: out_stars,
        log: it.log,
        warnings,
        converged,
        effective_stars,
    })
}

/// Refuses inputs the builder cannot index before any pixel is read, so the loops below need
/// no guards against an empty table or mismatched weights.
fn check_inputs(
    stars: &[SamplingStar],
    weights: &[f64],
    params: &BuildParams,
) -> Result<(), BuildError> {
    if weights.len() != stars.len() {
        return Err(BuildError::Invalid(format!(
            "{} weights for {} stars",
            weights.len(),
            stars.len()
        )));
    }
    if params.ovs == 0 || params.half_size_px == 0 || params.max_iter == 0 {
        return Err(BuildError::Invalid(format!(
            "ovs {}, R_E {} and max_iter {} must be positive",
            params.ovs, params.half_size_px, params.max_iter
        )));
    }
    check_cost(params)
}

/// Node-kernel products one smoothing pass may take: about half a second here. The defaults
/// take 1e6 on a 9-px FWHM; in-range corners (ovs 16, a 255-node kernel, a 20-sigma window) would
/// take 1e10 and more every pass, minutes to hours a frame, so they are refused up front.
const MAX_SMOOTHING_PRODUCTS: f64 = 5e8;
/// Nodes of one table (a 1449 x 1449 grid); each build holds a few tables of f64 beside it.
const MAX_NODES: f64 = 2.1e6;

/// Refuses a table or a smoothing pass too large to build in reasonable time and memory, naming
/// the keys that size it. The kernel is counted as it may be widened (1.5 x) for few stars.
fn check_cost(params: &BuildParams) -> Result<(), BuildError> {
    let n = 2.0 * params.half_size_px as f64 * params.ovs as f64 + 1.0;
    let k = (1.5 * params.kernel_size as f64).ceil().min(n);
    let products = n
        * n
        * match params.kernel {
            KernelKind::None => 0.0,
            KernelKind::SeparableQuadratic | KernelKind::SeparableQuartic => 2.0 * k,
            KernelKind::Quadratic | KernelKind::Quartic => k * k,
        };
    if n * n > MAX_NODES || products > MAX_SMOOTHING_PRODUCTS {
        return Err(BuildError::Invalid(format!(
            "a {n} x {n} table (ovs {}, R_E {} px) smoothed by a {}-node kernel is {:.1e} nodes \
             and {products:.1e} products a pass, over the {MAX_NODES:.1e} and \
             {MAX_SMOOTHING_PRODUCTS:.0e} a build allows: lower epsf.ovs, epsf.kernel_size or \
             epsf.fit_radius_sigma",
            params.ovs,
            params.half_size_px,
            params.kernel_size,
            n * n,
        )));
    }
    Ok(())
}

/// The table's shape, fixed for the whole build: every step maps pixel offsets to the same
/// N x N nodes around centre node `c`.
#[derive(Clone, Copy)]
struct Geometry {
    ovs: usize,
    r_e: usize,
    /// Nodes per side, 2 R_E ovs + 1.
    n: usize,
    /// Index of the centre node along each axis.
    c: f64,
}

impl Geometry {
    fn of(params: &BuildParams) -> Self {
        let (ovs, r_e) = (params.ovs, params.half_size_px);
        Geometry {
            ovs,
            r_e,
            n: 2 * r_e * ovs + 1,
            c: (r_e * ovs) as f64,
        }
    }
}

/// Sum of the sample weights of the stars still used: the star count the kernel-size rule and
/// `effective_stars` are about (docs/method/epsf.md#spatially-variable-epsf).
fn effective(st: &[State]) -> f64 {
    st.iter()
        .filter(|s| s.status == StarStatus::Used)
        .map(|s| s.w)
        .sum()
}

/// Step 1 of docs/method/epsf.md#builder: the first pass divides residuals by a flux, so a star
/// without one gets the sum of (M - B) within R_E of its initial centre; a star with no
/// positive flux or no weight could only add noise and is dropped before it samples.
fn initial_states(
    image: &Image,
    stars: &[SamplingStar],
    weights: &[f64],
    r_e: usize,
) -> Vec<State> {
    let mut st: Vec<State> = stars
        .iter()
        .zip(weights)
        .map(|(s, &w)| State {
            x: s.x,
            y: s.y,
            f: s.flux.unwrap_or(f64::NAN),
            b: s.background,
            w,
            status: StarStatus::Used,
            skip: false,
            fit: None,
        })
        .collect();
    let re2 = (r_e * r_e) as f64;
    for s in st.iter_mut() {
        if s.f.is_finite() && s.f > 0.0 {
            continue;
        }
        let mut sum = 0.0;
        for j in (s.y - r_e as f64).ceil() as i64..=(s.y + r_e as f64).floor() as i64 {
            for i in (s.x - r_e as f64).ceil() as i64..=(s.x + r_e as f64).floor() as i64 {
                if i < 0 || j < 0 || i >= image.width as i64 || j >= image.height as i64 {
                    continue;
                }
                if (i as f64 - s.x).powi(2) + (j as f64 - s.y).powi(2) > re2 {
                    continue;
                }
                if !image.is_masked(i as usize, j as usize) {
                    sum += image.get(i as usize, j as usize) - s.b;
                }
            }
        }
        s.f = sum;
        if sum.is_nan() || sum <= 0.0 || s.w <= 0.0 {
            s.status = StarStatus::DroppedFit;
        }
    }
    st
}

/// Too few (effective) stars per oversampling step leave nodes noisy, so the kernel widens 1.5x
/// and the build says so (docs/method/epsf.md#kernel-size). Returns the size used and its kernel.
fn choose_kernel(
    st: &[State],
    n: usize,
    params: &BuildParams,
    warnings: &mut Vec<String>,
) -> Result<(usize, Kernel), BuildError> {
    let eff0 = effective(st);
    let mut kernel_size = params.kernel_size;
    let wanted = params.min_stars_per_ovs * params.ovs as f64;
    if eff0 < wanted && params.kernel != KernelKind::None {
        let widened = ((kernel_size as f64 * 1.5).ceil() as usize) | 1;
        let widened = widened.min(if n % 2 == 1 { n } else { n - 1 });
        warnings.push(format!(
            "{eff0:.1} effective sampling stars, fewer than {wanted:.0} (= {} x ovs): kernel widened from {kernel_size} to {widened}",
            params.min_stars_per_ovs
        ));
        kernel_size = widened;
    }
    Ok((kernel_size, Kernel::new(params.kernel, kernel_size)?))
}

/// What the builder carries from one iteration to the next: the table, its interpolating grid
/// (the model residuals are taken against), the per-node sample counts and the log, plus the
/// sample buffer, reused so a pass allocates no per-star storage.
struct Iteration {
    values: Vec<f64>,
    grid: Option<EpsfGrid>,
    counts: Vec<u32>,
    log: Vec<IterationLog>,
    /// (node, residual, weight) of every sample of the current pass.
    samples: Vec<(u32, f64, f64)>,
}

impl Iteration {
    fn new(n: usize) -> Self {
        Iteration {
            values: vec![0.0; n * n],
            grid: None,
            counts: vec![0u32; n * n],
            log: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// One pass of steps 2-9 of docs/method/epsf.md#builder. Returns whether the build has
    /// converged (every surviving star moved by less than `tol_px`).
    fn step(
        &mut self,
        image: &Image,
        st: &mut [State],
        kernel: &Kernel,
        geo: Geometry,
        params: &BuildParams,
        iteration: usize,
    ) -> Result<bool, BuildError> {
        let n = geo.n;
        sample_residuals(
            image,
            st,
            self.grid.as_ref(),
            geo,
            params,
            &mut self.samples,
        );
        let mut update = node_statistic(&self.samples, &mut self.counts, n, params);
        let empty_nodes = fill_empty(&mut update, n);
        self.apply_update(&update, kernel, n, params);
        let (cx, cy) = recentre(&mut self.values, geo.ovs, geo.r_e, params)?;
        normalise(&mut self.values, geo.ovs, iteration)?;
        let g = EpsfGrid::new(self.values.clone(), geo.ovs, geo.r_e, params.interpolation)?;
        let refit = refit_stars(image, &g, st, params, iteration);
        // Convergence looks at the survivors only.
        let shifts: Vec<f64> = st
            .iter()
            .zip(&refit.moved)
            .filter(|(s, m)| s.status == StarStatus::Used && m.is_finite())
            .map(|(_, m)| *m)
            .collect();
        let max_shift = shifts.iter().copied().fold(0.0, f64::max);
        let med_shift = median(&shifts);
        let used = st
            .iter()
            .filter(|s| s.status == StarStatus::Used && !s.skip)
            .count();
        self.log.push(IterationLog {
            iteration,
            stars_used: used,
            samples: self.samples.len(),
            empty_nodes,
            recentre_x_px: cx,
            recentre_y_px: cy,
            max_shift_px: max_shift,
            median_shift_px: med_shift,
            median_reduced_chi2: refit.median_chi2,
            dropped: refit.dropped,
        });
        self.grid = Some(g);
        if used < params.min_stars {
            return Err(BuildError::TooFewStars {
                found: used,
                needed: params.min_stars,
            });
        }
        Ok(max_shift < params.tol_px)
    }

    /// Steps 4 and 5: adds the node update to the table and smooths, either the update alone or
    /// the whole table (optionally twiced), as `params.smoothing` chooses.
    fn apply_update(&mut self, update: &[f64], kernel: &Kernel, n: usize, params: &BuildParams) {
        let values = &mut self.values;
        if params.smoothing == Smoothing::Update && params.kernel != KernelKind::None {
            let su = kernel.smooth(update, n);
            for k in 0..n * n {
                values[k] += su[k];
            }
        } else {
            for k in 0..n * n {
                values[k] += update[k];
            }
            if params.kernel != KernelKind::None {
                let sm = kernel.smooth(values, n);
                if params.smoothing == Smoothing::Twicing {
                    // Tukey's twicing: K x + K (x - K x) = (2K - K^2) x cancels the leading
                    // smoothing bias (the kernel's fourth-moment term) at the cost of a
                    // slightly larger noise gain.
                    let rest: Vec<f64> = values.iter().zip(&sm).map(|(a, b)| a - b).collect();
                    let sr = kernel.smooth(&rest, n);
                    *values = sm.iter().zip(&sr).map(|(a, b)| a + b).collect();
                } else {
                    *values = sm;
                }
            }
        }
    }
}

/// Step 2: each pixel within R_E of a used star, scaled by the star's flux, minus the current
/// model, becomes a sample of its nearest node. The weight is the star's, or with
/// inverse-variance node weights the star's over the residual's variance.
fn sample_residuals(
    image: &Image,
    st: &[State],
    grid: Option<&EpsfGrid>,
    geo: Geometry,
    params: &BuildParams,
    samples: &mut Vec<(u32, f64, f64)>,
) {
    let Geometry { ovs, r_e, n, c } = geo;
    samples.clear();
    for s in st
        .iter()
        .filter(|s| s.status == StarStatus::Used && !s.skip)
    {
        let (ic, jc) = (s.x.round() as i64, s.y.round() as i64);
        for j in jc - r_e as i64..=jc + r_e as i64 {
            if j < 0 || j >= image.height as i64 {
                continue;
            }
            let dy = j as f64 - s.y;
            let v = (c + ovs as f64 * dy).round();
            if v < 0.0 || v >= n as f64 {
                continue;
            }
            for i in ic - r_e as i64..=ic + r_e as i64 {
                if i < 0 || i >= image.width as i64 || image.is_masked(i as usize, j as usize) {
                    continue;
                }
                let dx = i as f64 - s.x;
                let u = (c + ovs as f64 * dx).round();
                if u < 0.0 || u >= n as f64 {
                    continue;
                }
                let model = grid.map_or(0.0, |g| g.value(dx, dy));
                let m = image.get(i as usize, j as usize);
                let r = (m - s.b) / s.f - model;
                let w = match params.node_weights {
                    NodeWeights::Equal => s.w,
                    // Variance of r: V / f^2 with V from the frame's noise model at the
                    // measured level (the pixel's own count stands in for the model).
                    NodeWeights::InverseVariance => {
                        let nm = &params.fit.noise;
                        let v =
                            (m - s.b).max(0.0) / nm.gain_e_per_adu + nm.floor_adu2(nm.sky_at(s.b));
                        s.w * s.f * s.f / v.max(1e-12)
                    }
                };
                samples.push(((v as usize * n + u as usize) as u32, r, w));
            }
        }
    }
}

/// Step 3: the per-node clipped (weighted) median of the samples, NaN where a node got none;
/// `counts` keeps the samples per node for the build's provenance. A counting sort by node
/// groups the samples, then each node's residuals are sorted for the median.
fn node_statistic(
    samples: &[(u32, f64, f64)],
    counts: &mut [u32],
    n: usize,
    params: &BuildParams,
) -> Vec<f64> {
    counts.iter_mut().for_each(|k| *k = 0);
    for s in samples {
        counts[s.0 as usize] += 1;
    }
    let mut start = vec![0usize; n * n + 1];
    for k in 0..n * n {
        start[k + 1] = start[k] + counts[k] as usize;
    }
    let mut fill = start.clone();
    let mut sv = vec![0.0; samples.len()];
    let mut sw = vec![0.0; samples.len()];
    let mut order: Vec<(f64, f64)> = Vec::new();
    for s in samples {
        let k = s.0 as usize;
        sv[fill[k]] = s.1;
        sw[fill[k]] = s.2;
        fill[k] += 1;
    }
    let mut update = vec![f64::NAN; n * n];
    for k in 0..n * n {
        let (a, b) = (start[k], start[k + 1]);
        if a == b {
            continue;
        }
        order.clear();
        order.extend(sv[a..b].iter().copied().zip(sw[a..b].iter().copied()));
        order.sort_by(|p, q| p.0.total_cmp(&q.0));
        for (t, (v, w)) in order.iter().enumerate() {
            sv[a + t] = *v;
            sw[a + t] = *w;
        }
        update[k] =
            clipped_median_sorted(&sv[a..b], &sw[a..b], params.clip_sigma, params.clip_passes);
    }
    update
}

/// Step 7: scales the table to unit total flux (the node sum over ovs^2), which the refits'
/// fluxes are measured against; a table that sums to nothing positive cannot be a PSF.
fn normalise(values: &mut [f64], ovs: usize, iteration: usize) -> Result<(), BuildError> {
    let norm: f64 = values.iter().sum::<f64>() / (ovs * ovs) as f64;
    if !norm.is_finite() || norm <= 0.0 {
        return Err(BuildError::Invalid(format!(
            "iteration {iteration}: the table sums to {norm}, not a positive flux"
        )));
    }
    values.iter_mut().for_each(|v| *v /= norm);
    Ok(())
}

/// What the refits of one pass report to the log and the convergence test.
struct Refit {
    /// Shift of each star's centre in this pass (px), NaN where it was not refitted.
    moved: Vec<f64>,
    median_chi2: f64,
    /// Stars that left the used set in this pass.
    dropped: usize,
}

/// Step 8: refits the used stars with the new table, moving their centres, fluxes (and
/// backgrounds when free). A failed refit skips the star for one pass and drops it from
/// iteration 3 on, when the table no longer explains the failure; stars far above the median
/// reduced chi2 are dropped as blends or defects.
fn refit_stars(
    image: &Image,
    g: &EpsfGrid,
    st: &mut [State],
    params: &BuildParams,
    iteration: usize,
) -> Refit {
    let used_before = st.iter().filter(|s| s.status == StarStatus::Used).count();
    let mut chi2s = Vec::with_capacity(st.len());
    let mut moved = vec![f64::NAN; st.len()];
    for (k, s) in st.iter_mut().enumerate() {
        if s.status != StarStatus::Used {
            continue;
        }
        match fit_star(image, g, s.x, s.y, s.b, &params.fit).ok() {
            Some(f) if f.ok() => {
                moved[k] = (f.x - s.x).hypot(f.y - s.y);
                chi2s.push(f.reduced_chi2);
                s.x = f.x;
                s.y = f.y;
                s.f = f.flux;
                if params.fit.background_free {
                    s.b = f.background;
                }
                s.fit = Some(f);
                s.skip = false;
            }
            _ => {
                s.skip = true;
                if iteration >= 3 {
                    s.status = StarStatus::DroppedFit;
                }
            }
        }
    }
    let median_chi2 = median(&chi2s);
    if median_chi2.is_finite() {
        for s in st
            .iter_mut()
            .filter(|s| s.status == StarStatus::Used && !s.skip)
        {
            if s.fit
                .is_some_and(|f| f.reduced_chi2 > params.chi2_drop_factor * median_chi2)
            {
                s.status = StarStatus::DroppedChi2;
            }
        }
    }
    let dropped = used_before - st.iter().filter(|s| s.status == StarStatus::Used).count();
    Refit {
        moved,
        median_chi2,
        dropped,
    }
}

/// Fills NaN nodes with the mean of their non-empty 8-neighbours, repeatedly; boundary nodes
/// that stay empty get 0. Returns the number of nodes that were empty.
fn fill_empty(update: &mut [f64], n: usize) -> usize {
    let empty = update.iter().filter(|v| v.is_nan()).count();
    let mut remaining = empty;
    while remaining > 0 {
        let prev = update.to_vec();
        let mut changed = 0;
        for j in 0..n {
            for i in 0..n {
                if !prev[j * n + i].is_nan() {
                    continue;
                }
                let (mut s, mut k) = (0.0, 0);
                for b in j.saturating_sub(1)..=(j + 1).min(n - 1) {
                    for a in i.saturating_sub(1)..=(i + 1).min(n - 1) {
                        let v = prev[b * n + a];
                        if !v.is_nan() {
                            s += v;
                            k += 1;
                        }
                    }
                }
                if k > 0 {
                    update[j * n + i] = s / k as f64;
                    changed += 1;
                }
            }
        }
        remaining -= changed;
        if changed == 0 {
            break;
        }
    }
    // Nothing left to propagate from (an all-empty table): zero.
    update
        .iter_mut()
        .filter(|v| v.is_nan())
        .for_each(|v| *v = 0.0);
    empty
}

/// Step 6: shifts the table so its centre (first moment within 0.85 FWHM, or the Anderson &
/// King symmetry point) sits at the origin; returns the total shift applied (px).
fn recentre(
    values: &mut [f64],
    ovs: usize,
    r_e: usize,
    params: &BuildParams,
) -> Result<(f64, f64), BuildError> {
    let n = 2 * r_e * ovs + 1;
    let c = r_e * ovs;
    let (mut tx, mut ty) = (0.0, 0.0);
    for _ in 0..5 {
        let (cx, cy) = match params.recentre {
            Recentre::Moment => {
                let rmax = 0.85 * params.fwhm_px;
                let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
                for j in 0..n {
                    let dy = (j as f64 - c as f64) / ovs as f64;
                    for i in 0..n {
                        let dx = (i as f64 - c as f64) / ovs as f64;
                        if dx * dx + dy * dy > rmax * rmax {
                            continue;
                        }
                        let v = values[j * n + i];
                        s += v;
                        sx += v * dx;
                        sy += v * dy;
                    }
                }
                if s.is_nan() || s <= 0.0 {
                    return Ok((tx, ty));
                }
                (sx / s, sy / s)
            }
            Recentre::Symmetry => {
                // Nodes at +-1/2 px need an even ovs; for odd ovs use the nearest nodes.
                let h = (ovs as f64 / 2.0).round() as usize;
                if h == 0 || c < h + 1 {
                    return Ok((tx, ty));
                }
                let at = |i: usize, j: usize| values[j * n + i];
                // Derivatives by central differences across neighbouring nodes (per px).
                let d = ovs as f64 / 2.0;
                let (p, m) = (c + h, c - h);
                let ratio = |vp: f64, vm: f64, gp: f64, gm: f64| {
                    let den = gp.abs() + gm.abs();
                    if den > 0.0 { (vp - vm) / den } else { 0.0 }
                };
                let cx = ratio(
                    at(p, c),
                    at(m, c),
                    (at(p + 1, c) - at(p - 1, c)) * d,
                    (at(m + 1, c) - at(m - 1, c)) * d,
                );
                let cy = ratio(
                    at(c, p),
                    at(c, m),
                    (at(c, p + 1) - at(c, p - 1)) * d,
                    (at(c, m + 1) - at(c, m - 1)) * d,
                );
                (cx, cy)
            }
        };
        if cx.hypot(cy) < 1e-5 {
            break;
        }
        let g = EpsfGrid::new(values.to_vec(), ovs, r_e, params.interpolation)?;
        // The edge nodes that the shift would read from beyond the table keep the edge's value:
        // reading zero there left one column and one row of every built table empty.
        let edge = r_e as f64;
        for j in 0..n {
            let dy = ((j as f64 - c as f64) / ovs as f64 + cy).clamp(-edge, edge);
            for i in 0..n {
                let dx = ((i as f64 - c as f64) / ovs as f64 + cx).clamp(-edge, edge);
                values[j * n + i] = g.value(dx, dy);
            }
        }
        tx += cx;
        ty += cy;
    }
    Ok((tx, ty))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_too_large_to_build_are_refused_naming_the_keys() {
        let mut p = BuildParams::new(9.0, 9.5);
        assert!(check_cost(&p).is_ok(), "the defaults of a 9-px FWHM");
        p.ovs = 16;
        p.kernel_size = 255;
        p.kernel = KernelKind::Quartic;
        let m = check_cost(&p).unwrap_err().to_string();
        assert!(m.contains("epsf.ovs, epsf.kernel_size"), "{m}");
        p.kernel = KernelKind::SeparableQuartic;
        assert!(check_cost(&p).is_ok(), "449^2 nodes, 1.5e8 products");
        p.half_size_px = 79;
        assert!(check_cost(&p).is_err(), "2529^2 nodes");
    }

    /// A 2-px Gaussian 0.2 px off the table's centre: recentring moves it home and the edge it
    /// moves towards keeps the profile's value instead of a row and a column of zeros.
    #[test]
    fn recentring_keeps_the_edges_it_shifts_towards() {
        let (ovs, r_e, sigma) = (2, 6, 2.0);
        let n = 2 * r_e * ovs + 1;
        let c = (r_e * ovs) as f64;
        let gauss = |x: f64, y: f64| (-(x * x + y * y) / (2.0 * sigma * sigma)).exp();
        let mut values = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                let (x, y) = ((i as f64 - c) / ovs as f64, (j as f64 - c) / ovs as f64);
                values[j * n + i] = gauss(x - 0.2, y - 0.2);
            }
        }
        let mut params = BuildParams::new(2.355 * sigma, 3.0);
        params.ovs = ovs;
        params.half_size_px = r_e;
        let (tx, ty) = recentre(&mut values, ovs, r_e, &params).unwrap();
        assert!(
            (tx - 0.2).abs() < 0.02 && (ty - 0.2).abs() < 0.02,
            "{tx} {ty}"
        );
        // Edge node (+R_E, 0): the centred profile there is exp(-4.5) = 0.011; the nearest
        // value the table holds is that at R_E - 0.2 px, 0.014.
        let edge = values[(r_e * ovs) * n + n - 1];
        assert!((0.008..0.016).contains(&edge), "right edge {edge}");
        let top = values[(n - 1) * n + r_e * ovs];
        assert!((0.008..0.016).contains(&top), "top edge {top}");
    }
}
