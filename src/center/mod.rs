//! Centering: least-squares fits of star images (docs/method/centering.md).
//!
//! Every method starts from the same detections and builds its own window S around its own
//! centre (docs/method/centering.md#fitting-window). `gauss` and `wgauss` fit a sampled circular Gaussian plus baseline
//! (unit and 1/max(M, 1) weights, docs/method/centering.md#gauss-and-wgauss); `moffat` fits a circular Moffat with free beta
//! plus baseline (1/M weights). `epsf` and `true_epsf` live in `center::epsf`; [`run`] measures
//! every method on a frame's detections, the ePSF ones included.

pub mod bound;
pub mod epsf;
mod frame;
mod neighbours;
pub mod predict;
mod truth;
mod window;

#[cfg(test)]
mod tests_hits;
#[cfg(test)]
mod tests_neighbours;
#[cfg(test)]
mod tests_profiles;
#[cfg(test)]
mod tests_real;
#[cfg(test)]
mod tests_set1;

pub use bound::{NoiseModel, cramer_rao, merline_howell_snr, predicted_snr};
pub use frame::{FrameCenters, FrameNoise, MethodReport, run};
pub use truth::SimulatedTruth;

use crate::detect::Detection;
use crate::flags;
use crate::image::Image;
use crate::lsq::models::{Gaussian, Moffat, VarianceModel, moffat_fwhm_su, moffat_total_su};
use crate::lsq::{
    self, HitTest, LsqError, Model, Options, Scratch, Weighting, WindowFit, WindowInfo,
};
use crate::params_check::{positive, positive_finite, require, within, within_count};
use crate::psf::{Epsf, FWHM_PER_SIGMA};
use bound::{SampledGaussian, SampledMoffat};

/// A centering method (the `methods` key of the `center` stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Sampled Gaussian + baseline, unit weights (the paper's G).
    Gauss,
    /// Sampled Gaussian + baseline, w = 1/max(M, 1) (the paper's wG).
    Wgauss,
    /// Circular Moffat with free beta + baseline, w = 1/max(M, 1).
    Moffat,
    /// Fit of the ePSF built from the frame's stars (the paper's E).
    Epsf,
    /// Fit of the generating profile of a synthetic frame (the paper's T).
    TrueEpsf,
    /// The setting the frame's advice predicts best (docs/advise.md), chosen frame by frame
    /// by the pipeline: centering itself runs the chosen method.
    Auto,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Gauss => "gauss",
            Method::Wgauss => "wgauss",
            Method::Moffat => "moffat",
            Method::Epsf => "epsf",
            Method::TrueEpsf => "true_epsf",
            Method::Auto => "auto",
        }
    }

    /// Fits an ePSF (built, or the generating one), so needs the frame's detections and a
    /// Gaussian start: [`run`], not [`run_analytic`].
    pub fn is_epsf(self) -> bool {
        matches!(self, Method::Epsf | Method::TrueEpsf)
    }

    /// The method's own weighting when `Params::weights` does not override it.
    pub fn default_weighting(self) -> Weighting {
        match self {
            Method::Gauss => Weighting::Unit,
            _ => Weighting::Counts,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("centering method `{0}` needs the frame's detections and ePSF: use center::run")]
    MethodUnavailable(&'static str),
    #[error("center parameter `{key}`: {reason}")]
    InvalidParam { key: &'static str, reason: String },
    #[error("epsf: {0}")]
    Epsf(#[from] epsf::Error),
    #[error("true_epsf needs a simulated frame (SIMPSF header keyword)")]
    NoTrueProfile,
    #[error("method `auto` is a choice among the others, made per frame before centering")]
    AutoIsAChoice,
    #[error("no method measured a single centre of the {detections} detections ({methods})")]
    NothingMeasured { detections: usize, methods: String },
    #[error("{key}: {reason}")]
    SimulatedHeader { key: &'static str, reason: String },
}

crate::params_check::refusal_is_invalid_param!(Error);

/// Parameters of the `center` stage (docs/method/centering.md#solver).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub methods: Vec<Method>,
    /// R_f = fit_radius_sigma x the frame sigma (unrounded), px.
    pub fit_radius_sigma: f64,
    /// Gauss, wgauss and moffat fit a star that has its wider window to itself within this
    /// many sigma instead (docs/method/centering.md#window); 0 fits every star within
    /// `fit_radius_sigma`, as the paper does.
    pub isolated_radius_sigma: f64,
    /// Overrides every method's own weighting when set.
    pub weights: Option<Weighting>,
    pub max_iter: usize,
    pub tol_position_px: f64,
    pub tol_chi2_rel: f64,
    /// Rebuilds of S around the new centre.
    pub max_rebuilds: usize,
    /// A centre that moves further than this from its detection is a failure.
    pub max_shift_px: f64,
    /// Allowed fitted width, in units of the frame sigma.
    pub sigma_range: [f64; 2],
    /// Include the background as a nuisance parameter of the Cramer-Rao bound.
    pub crlb_background: bool,
    /// Leave pixels hit by a cosmic ray or hot pixel out of every method's fit
    /// (docs/method/centering.md#hit-pixels); `false` fits every pixel, as the paper does.
    pub clip_hits: bool,
    /// Fit a crowded star again with its neighbours' fitted models subtracted
    /// (docs/method/centering.md#neighbours; every method); `false` as the paper.
    pub subtract_neighbours: bool,
    /// The `epsf` and `true_epsf` methods' own parameters (`[stage.epsf]`).
    pub epsf: epsf::Params,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            methods: vec![Method::Gauss, Method::Wgauss],
            fit_radius_sigma: 2.5,
            isolated_radius_sigma: 3.5,
            weights: None,
            max_iter: 50,
            tol_position_px: 1e-6,
            tol_chi2_rel: 1e-10,
            max_rebuilds: 3,
            max_shift_px: 1.5,
            sigma_range: [0.3, 3.0],
            crlb_background: true,
            clip_hits: true,
            subtract_neighbours: true,
            epsf: epsf::Params::default(),
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        positive_finite(
            "fit_radius_sigma",
            self.fit_radius_sigma,
            "must be positive",
        )?;
        require(self.max_iter > 0, "max_iter", "must be at least 1")?;
        positive("max_shift_px", self.max_shift_px, "must be positive")?;
        let [low, high] = self.sigma_range;
        require(
            low < high && low >= 0.0,
            "sigma_range",
            "needs 0 <= low < high",
        )?;
        // Ranges against windows, allocations and loops sized from parameters (issue 15); the
        // epsf keys are checked here too, so `check` refuses them before any frame is read.
        within(
            "center",
            "fit_radius_sigma",
            self.fit_radius_sigma,
            self.fit_radius_sigma,
        )?;
        within(
            "center",
            "isolated_radius_sigma",
            self.isolated_radius_sigma,
            self.isolated_radius_sigma,
        )?;
        within_count("center", "max_iter", self.max_iter)?;
        within_count("center", "max_rebuilds", self.max_rebuilds)?;
        let e = &self.epsf;
        if let Some(n) = e.ovs {
            within_count("center", "epsf.ovs", n)?;
        }
        if let Some(n) = e.kernel_size {
            within_count("center", "epsf.kernel_size", n)?;
        }
        within_count("center", "epsf.max_iter", e.max_iter)?;
        within_count("center", "epsf.clip_passes", e.clip_passes)?;
        if let Some(r) = e.fit_radius_sigma {
            within("center", "epsf.fit_radius_sigma", r, r)?;
        }
        self.epsf.validate()?;
        Ok(())
    }

    fn options(&self) -> Options {
        Options {
            max_iter: self.max_iter,
            tol_position_px: self.tol_position_px,
            tol_chi2_rel: self.tol_chi2_rel,
        }
    }
}

/// One star's centre by one method. Positions are 0-based pixels (FITS adds 1 at I/O); a failed
/// fit (any of `flags::FIT_FAILED`) has NaN position and errors.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Center {
    /// The detection id within the frame.
    pub star: usize,
    pub x: f64,
    pub y: f64,
    /// Formal errors: diagonal of (J^T W J)^-1 times the reduced chi2 (px).
    pub x_err: f64,
    pub y_err: f64,
    /// Total flux of the fitted profile (ADU).
    pub flux: f64,
    /// Fitted baseline (ADU).
    pub background: f64,
    /// Fitted Gaussian sigma (gauss, wgauss).
    pub sigma_px: Option<f64>,
    /// Fitted Moffat beta (moffat).
    pub beta: Option<f64>,
    /// FWHM of the fitted profile (px).
    pub fwhm_px: f64,
    pub chi2_reduced: f64,
    /// LM iterations over all window rebuilds.
    pub iterations: usize,
    /// Pixels in the final window.
    pub npix: usize,
    /// Detection flags | fit flags (`crate::flags`).
    pub flags: u32,
    /// Predicted S/N of the fitted flux inside R_f (Merline & Howell, n_B -> infinity).
    pub snr: f64,
    /// Cramer-Rao bound per axis for this star's fitted profile, sqrt((var_x + var_y) / 2) (px).
    pub crlb_px: f64,
}

impl Center {
    /// A star not (yet) measured: every figure NaN, only the flags known.
    pub fn unmeasured(star: usize, flags: u32) -> Self {
        Center {
            star,
            x: f64::NAN,
            y: f64::NAN,
            x_err: f64::NAN,
            y_err: f64::NAN,
            flux: f64::NAN,
            background: f64::NAN,
            sigma_px: None,
            beta: None,
            fwhm_px: f64::NAN,
            chi2_reduced: f64::NAN,
            iterations: 0,
            npix: 0,
            flags,
            snr: f64::NAN,
            crlb_px: f64::NAN,
        }
    }

    /// -2.5 log10(flux) of the fitted flux (NaN for a non-positive flux).
    pub fn instrumental_mag(&self) -> f64 {
        instrumental_mag(self.flux)
    }
}

/// Instrumental magnitude -2.5 log10(flux); NaN for a non-positive flux.
pub fn instrumental_mag(flux: f64) -> f64 {
    if flux > 0.0 {
        -2.5 * flux.log10()
    } else {
        f64::NAN
    }
}

/// A frame's centres by method: per method one Vec aligned with the detections (index = the
/// detection id), so a star's centre is an index, not a search.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Centers {
    sets: Vec<(Method, Vec<Center>)>,
}

impl Centers {
    /// Adds (or replaces) one method's centres.
    pub fn insert(&mut self, method: Method, centers: Vec<Center>) {
        match self.sets.iter_mut().find(|(m, _)| *m == method) {
            Some((_, c)) => *c = centers,
            None => self.sets.push((method, centers)),
        }
    }

    pub fn get(&self, method: Method) -> Option<&[Center]> {
        self.sets
            .iter()
            .find(|(m, _)| *m == method)
            .map(|(_, c)| c.as_slice())
    }

    /// (method, centres) in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (Method, &[Center])> {
        self.sets.iter().map(|(m, c)| (*m, c.as_slice()))
    }

    pub fn methods(&self) -> impl Iterator<Item = Method> + '_ {
        self.sets.iter().map(|(m, _)| *m)
    }
}

/// Centres every detection by every method of `params`. `frame_sigma_px` is the frame's PSF sigma
/// (FWHM / 2.35482 from detection, or sigma_P on synthetic sets). Deterministic and free of
/// shared state, so frames can run in parallel; one pair of pixel buffers serves all stars.
pub fn run_analytic(
    image: &Image,
    detections: &[Detection],
    frame_sigma_px: f64,
    noise: &NoiseModel,
    params: &Params,
) -> Result<Vec<Center>, Error> {
    params.validate()?;
    positive_finite(
        "frame_sigma_px",
        frame_sigma_px,
        format!("must be positive, got {frame_sigma_px}"),
    )?;
    for &m in &params.methods {
        match m {
            Method::Gauss | Method::Wgauss | Method::Moffat => {}
            // The ePSF methods need the frame's built ePSF or its generating profile.
            Method::Epsf | Method::TrueEpsf => {
                return Err(Error::MethodUnavailable(m.name()));
            }
            Method::Auto => return Err(Error::AutoIsAChoice),
        }
    }
    let mut scratch = Scratch::default();
    // A "wider" window no wider than R_f is no wider.
    let wide_sigma = match params.isolated_radius_sigma > params.fit_radius_sigma {
        true => params.isolated_radius_sigma,
        false => 0.0,
    };
    let wide = window::isolated(
        image,
        detections,
        wide_sigma * frame_sigma_px,
        frame_sigma_px,
    );
    let mut out = Vec::with_capacity(detections.len() * params.methods.len());
    for &m in &params.methods {
        for (d, &wide) in detections.iter().zip(&wide) {
            let mut within = |radius_sigma: f64| {
                center_one(
                    image,
                    d,
                    m,
                    frame_sigma_px,
                    noise,
                    params,
                    radius_sigma,
                    &mut scratch,
                )
            };
            let c = match wide {
                true => match within(params.isolated_radius_sigma) {
                    c if c.flags & flags::FIT_FAILED == 0 => Center {
                        flags: c.flags | flags::WIDE_WINDOW,
                        ..c
                    },
                    // What the wider window took in (a hit, a faint neighbour) must not cost
                    // the star its position: it gets the ordinary window.
                    _ => within(params.fit_radius_sigma),
                },
                false => within(params.fit_radius_sigma),
            };
            out.push(c);
        }
    }
    Ok(out)
}

/// Centres one detection by one analytic method (gauss, wgauss, moffat) within `radius_sigma` x
/// the frame sigma (`params.fit_radius_sigma`, or `isolated_radius_sigma` for a star alone).
#[allow(clippy::too_many_arguments)]
pub fn center_one(
    image: &Image,
    det: &Detection,
    method: Method,
    frame_sigma_px: f64,
    noise: &NoiseModel,
    params: &Params,
    radius_sigma: f64,
    scratch: &mut Scratch,
) -> Center {
    let weighting = params.weights.unwrap_or(method.default_weighting());
    let sky = noise.sky_at(det.background);
    let variance = VarianceModel {
        gain_e_per_adu: noise.gain_e_per_adu,
        background_adu: det.background,
        floor_adu2: noise.floor_adu2(sky),
    };
    let setup = FitSetup {
        image,
        det,
        frame_sigma_px,
        radius: radius_sigma * frame_sigma_px,
        weighting,
        opts: params.options(),
        max_rebuilds: params.max_rebuilds,
        variance: (weighting == Weighting::Model).then_some(variance),
        // A cosmic-ray detection is the hit itself: nothing to save by leaving it out.
        hits: (params.clip_hits && det.flags & flags::COSMIC == 0).then(|| HitTest::new(variance)),
    };
    let mut c = Center::unmeasured(det.id, det.flags);
    let summary = match method {
        Method::Gauss | Method::Wgauss => fit_gaussian(&setup, &mut c, scratch),
        Method::Moffat => fit_moffat(&setup, &mut c, scratch),
        Method::Epsf | Method::TrueEpsf | Method::Auto => {
            c.flags |= flags::FIT_NO_CONVERGENCE;
            return c;
        }
    };
    let s = match summary {
        Ok(r) => r,
        Err(LsqError::TooFewPixels { .. }) => {
            c.flags |= flags::FIT_TOO_FEW_PIXELS;
            return c;
        }
        Err(_) => {
            c.flags |= flags::FIT_NO_CONVERGENCE;
            return c;
        }
    };
    if !record_fit(&mut c, det, &s, params, frame_sigma_px) {
        return c;
    }
    c.x = s.xy[0];
    c.y = s.xy[1];
    c.x_err = s.err[0];
    c.y_err = s.err[1];
    // Flux inside R_f of the fitted profile, for the predicted S/N of
    // docs/method/simulation.md#noise-model.
    let in_window: f64 = scratch
        .current
        .iter()
        .map(|px| s.shape.profile.value(px.x - s.xy[0], px.y - s.xy[1]))
        .sum::<f64>()
        * s.shape.total;
    c.snr = predicted_snr(noise, in_window, s.npix, sky);
    c.crlb_px = cramer_rao(
        &s.shape.profile,
        s.xy[0],
        s.xy[1],
        s.shape.total,
        sky,
        noise,
        setup.radius,
        params.crlb_background,
    )
    .map_or(f64::NAN, |(sx, sy)| ((sx * sx + sy * sy) / 2.0).sqrt());
    c
}

/// What every analytic fit of one detection shares: the start, the window, the weights and the
/// solver settings, gathered once so the per-model fits take them together.
struct FitSetup<'a> {
    image: &'a Image,
    det: &'a Detection,
    frame_sigma_px: f64,
    /// Fitting radius R_f (px).
    radius: f64,
    weighting: Weighting,
    opts: Options,
    max_rebuilds: usize,
    /// The model-variance weights, when `weighting` asks for them.
    variance: Option<VarianceModel>,
    hits: Option<HitTest>,
}

impl FitSetup<'_> {
    /// Starting amplitude: the detection's peak, floored so a faint start cannot be non-positive.
    fn amp0(&self) -> f64 {
        self.det.peak.max(1.0)
    }

    fn fit<const N: usize, M: Model<N>>(
        &self,
        model: &M,
        p0: [f64; N],
        scratch: &mut Scratch,
    ) -> Result<WindowFit<N>, LsqError> {
        lsq::fit_in_window(
            model,
            self.image,
            p0,
            self.radius,
            self.weighting,
            &self.opts,
            self.max_rebuilds,
            self.hits.as_ref(),
            scratch,
        )
    }
}

/// Fits the sampled circular Gaussian plus baseline (docs/method/centering.md#gauss-and-wgauss)
/// from the detection's centroid, peak and background and the frame sigma; records the fitted
/// sigma on `c`, which the width flags and the output report.
fn fit_gaussian(
    setup: &FitSetup,
    c: &mut Center,
    scratch: &mut Scratch,
) -> Result<Summary, LsqError> {
    let det = setup.det;
    let model = Gaussian {
        variance: setup.variance,
    };
    let p0 = [
        det.x,
        det.y,
        setup.amp0(),
        setup.frame_sigma_px,
        det.background,
    ];
    setup.fit(&model, p0, scratch).map(|f| {
        let p = f.solution.params;
        let s = p[3].abs();
        c.sigma_px = Some(s);
        let shape = Shape {
            total: 2.0 * std::f64::consts::PI * p[2] * s * s,
            baseline: p[4],
            amplitude: p[2],
            fwhm: FWHM_PER_SIGMA * s,
            profile: Profile::Gauss(SampledGaussian { sigma: s }),
        };
        Summary::new(f, shape)
    })
}

/// Fits the circular Moffat with free beta plus baseline (docs/method/centering.md#moffat) in
/// its (s, u = 1/beta) form, started at beta 2.5 with s giving the frame FWHM; records the
/// fitted beta on `c` (infinite where the fit ends at the Gaussian limit u = 0).
fn fit_moffat(
    setup: &FitSetup,
    c: &mut Center,
    scratch: &mut Scratch,
) -> Result<Summary, LsqError> {
    let det = setup.det;
    let model = Moffat {
        variance: setup.variance,
    };
    let u0 = 1.0 / 2.5;
    let s0 = setup.frame_sigma_px * moffat_fwhm_su(1.0, 0.0) / moffat_fwhm_su(1.0, u0);
    let p0 = [det.x, det.y, setup.amp0(), s0, u0, det.background];
    setup.fit(&model, p0, scratch).map(|f| {
        let p = f.solution.params;
        let (s, u) = (p[3].abs(), p[4]);
        c.beta = Some(1.0 / u);
        // Below u = 1e-3 (beta > 1000) the profile differs from the Gaussian of sigma s by less
        // than 1e-3 q^2 / 2 relative, and its r0 = s sqrt(2 beta) runs away.
        let profile = if u < 1e-3 {
            Profile::Gauss(SampledGaussian { sigma: s })
        } else {
            Profile::Moffat(SampledMoffat {
                r0: s * (2.0 / u).sqrt(),
                beta: (1.0 / u).max(1.0 + 1e-6),
            })
        };
        let shape = Shape {
            total: moffat_total_su(p[2], s, u),
            baseline: p[5],
            amplitude: p[2],
            fwhm: moffat_fwhm_su(s, u),
            profile,
        };
        Summary::new(f, shape)
    })
}

/// Applies the failure rules of docs/method/centering.md#failure-rules to a finished fit and
/// records its diagnostics on `c` either way, so a rejected star still reports what the fit
/// found. Returns whether the fit is accepted (its position may be used).
fn record_fit(
    c: &mut Center,
    det: &Detection,
    s: &Summary,
    params: &Params,
    frame_sigma_px: f64,
) -> bool {
    if s.info.leaves_frame {
        c.flags |= flags::EDGE;
    }
    if s.info.masked > 0 {
        c.flags |= flags::MASKED;
    }
    if s.hits > 0 {
        c.flags |= flags::HITS_CLIPPED;
    }
    let mut fail = 0;
    if !s.converged {
        fail |= flags::FIT_NO_CONVERGENCE;
    }
    if (s.xy[0] - det.x).hypot(s.xy[1] - det.y) > params.max_shift_px {
        fail |= flags::FIT_MOVED;
    }
    if not_positive(s.shape.amplitude) || not_positive(s.shape.total) {
        fail |= flags::FIT_BAD_FLUX;
    }
    let width_sigma = s.shape.fwhm / FWHM_PER_SIGMA;
    if !(width_sigma >= params.sigma_range[0] * frame_sigma_px
        && width_sigma <= params.sigma_range[1] * frame_sigma_px)
    {
        fail |= flags::FIT_BAD_WIDTH;
    }
    c.iterations = s.iterations;
    c.npix = s.npix;
    c.chi2_reduced = s.chi2_reduced;
    c.flux = s.shape.total;
    c.background = s.shape.baseline;
    c.fwhm_px = s.shape.fwhm;
    c.flags |= fail;
    fail == 0
}

/// What a finished analytic fit reports, whichever model it was.
struct Summary {
    converged: bool,
    xy: [f64; 2],
    err: [f64; 2],
    chi2_reduced: f64,
    iterations: usize,
    npix: usize,
    hits: usize,
    info: WindowInfo,
    shape: Shape,
}

/// What a model's fitted parameters say about the star; the rest of a `Summary` is the solver's
/// and the same for every model.
struct Shape {
    total: f64,
    baseline: f64,
    amplitude: f64,
    fwhm: f64,
    profile: Profile,
}

impl Summary {
    fn new<const N: usize>(f: WindowFit<N>, shape: Shape) -> Self {
        let p = f.solution.params;
        Summary {
            converged: f.solution.converged,
            xy: [p[0], p[1]],
            err: [f.solution.error(0), f.solution.error(1)],
            chi2_reduced: f.solution.reduced_chi2(),
            iterations: f.iterations,
            npix: f.npix,
            hits: f.hits,
            info: f.info,
            shape,
        }
    }
}

/// The fitted profile as a unit-flux ePSF, for the in-aperture flux and the Cramer-Rao bound.
enum Profile {
    Gauss(SampledGaussian),
    Moffat(SampledMoffat),
}

impl crate::psf::Epsf for Profile {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        match self {
            Profile::Gauss(g) => g.value(dx, dy),
            Profile::Moffat(m) => m.value(dx, dy),
        }
    }
    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        match self {
            Profile::Gauss(g) => g.value_grad(dx, dy),
            Profile::Moffat(m) => m.value_grad(dx, dy),
        }
    }
    fn support_radius(&self) -> f64 {
        match self {
            Profile::Gauss(g) => g.support_radius(),
            Profile::Moffat(m) => m.support_radius(),
        }
    }
}

/// True for zero, negative and NaN values.
fn not_positive(v: f64) -> bool {
    v.is_nan() || v <= 0.0
}
