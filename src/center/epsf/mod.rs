//! The effective PSF (docs/method/epsf.md) and the E / T fits (docs/method/centering.md#epsf-model).
//!
//! * `grid`: the N x N table with ovs nodes per pixel, tensor-product not-a-knot cubic spline
//!   (Keys cubic convolution as a fallback); implements `crate::psf::Epsf`.
//! * `kernel`: Savitzky-Golay / Kuo separable and total-degree least-squares smoothing kernels.
//! * `build`: the iterative builder of 5.2; `field`: the 3 x 3 fiducial variant of 5.4.
//! * `fit`: `fit_star` / `fit_all`, shared by `epsf` (built table) and `true_epsf` (generating
//!   profile).
//! * `products`: FITS table, PNG contour plot, sample counts and builder log of a frame.
//!
//! `run_frame` is the per-frame entry point of the `epsf` centering method.

pub mod build;
pub mod field;
pub mod fit;
pub mod grid;
pub mod kernel;
pub mod products;
pub mod stats;

#[cfg(test)]
mod tests_accept;
#[cfg(test)]
mod tests_api;
#[cfg(test)]
mod tests_build;
#[cfg(test)]
mod tests_diverge;
#[cfg(test)]
mod tests_real;
#[cfg(test)]
mod testutil;

pub use build::{
    BuildError, BuildParams, BuiltEpsf, IterationLog, NodeWeights, Recentre, SampledStar,
    SamplingStar, Smoothing, StarStatus, build, build_weighted,
};
pub use field::{BuiltField, FrameEpsf, build_field};
pub use fit::{EpsfFit, FitError, FitParams, FitStar, fit_all, fit_star, local_background};
pub use grid::{EpsfGrid, Interpolation};
pub use kernel::{Kernel, KernelKind};

use crate::center::bound::NoiseModel;
use crate::flags;
use crate::image::Image;
use crate::lsq::Weighting;
use crate::params_check::positive_finite;

/// Errors of the ePSF method.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("epsf parameter `{key}`: {reason}")]
    InvalidParam { key: &'static str, reason: String },
    #[error("epsf build: {0}")]
    Build(#[from] BuildError),
    #[error("epsf products: {}", path.display())]
    ProductFile {
        path: std::path::PathBuf,
        #[source]
        source: crate::image::Error,
    },
    #[error("epsf products: {}", path.display())]
    ProductLog {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("epsf products")]
    ProductPlot(#[from] crate::report::Error),
}

crate::params_check::refusal_is_invalid_param!(Error);

/// The fiducial grid, written "NXxNY" in the pipeline file ("1x1": one ePSF per frame; "3x3").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct FiducialGrid {
    pub fiducials_x: usize,
    pub fiducials_y: usize,
}

/// A `grid` value that is not NXxNY with positive integers.
#[derive(Debug, thiserror::Error)]
#[error("grid `{0}`: expected NXxNY with positive integers, e.g. \"1x1\" or \"3x3\"")]
pub struct GridSpecError(String);

impl TryFrom<String> for FiducialGrid {
    type Error = GridSpecError;
    fn try_from(s: String) -> Result<Self, GridSpecError> {
        let bad = || GridSpecError(s.clone());
        let (a, b) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let nx: usize = a.trim().parse().map_err(|_| bad())?;
        let ny: usize = b.trim().parse().map_err(|_| bad())?;
        if nx == 0 || ny == 0 {
            return Err(bad());
        }
        Ok(FiducialGrid {
            fiducials_x: nx,
            fiducials_y: ny,
        })
    }
}

impl From<FiducialGrid> for String {
    fn from(g: FiducialGrid) -> String {
        format!("{}x{}", g.fiducials_x, g.fiducials_y)
    }
}

/// Parameters of the `epsf` method (docs/method/epsf.md defaults; see docs/epsf.md).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Nodes per pixel; None: 4, or 6 when FWHM < 2.5 px.
    pub ovs: Option<usize>,
    pub kernel: KernelKind,
    /// Kernel size (odd); None: smallest odd >= 1.2 FWHM ovs, clipped to [5, 31].
    pub kernel_size: Option<usize>,
    pub smoothing: Smoothing,
    /// Weights of the residual samples in the per-node median.
    pub node_weights: NodeWeights,
    pub recentre: Recentre,
    pub interpolation: Interpolation,
    pub max_iter: usize,
    pub tol_px: f64,
    pub grid: FiducialGrid,
    /// Weights of the E fits (builder refits and final fits).
    pub weights: Weighting,
    pub background_free: bool,
    /// R_f = fit_radius_sigma x the frame sigma; None: 2.5, or 3.5 when FWHM < 2.5 px
    /// ([`Params::radius_sigma`]).
    pub fit_radius_sigma: Option<f64>,
    /// Refuse to build from fewer sampling stars.
    pub min_stars: usize,
    /// Warn and widen the kernel 1.5x below this many (effective) stars per ovs.
    pub min_stars_per_ovs: f64,
    /// Fiducial grids fall back to one ePSF below this many effective stars per ovs.
    pub fallback_stars_per_ovs: f64,
    /// Sampling stars need a peak above this many sigma_bg.
    pub min_peak_sigma: f64,
    /// Sampling stars lie at least R_E + this from every edge (px).
    pub edge_margin_px: f64,
    pub clip_sigma: f64,
    pub clip_passes: usize,
    pub chi2_drop_factor: f64,
    /// A fitted centre further than this from its start is a failure (px).
    pub max_shift_px: f64,
    /// Set from `[center] clip_hits`, which serves every method.
    #[serde(skip)]
    pub clip_hits: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            ovs: None,
            kernel: KernelKind::SeparableQuartic,
            kernel_size: None,
            smoothing: Smoothing::Table,
            node_weights: NodeWeights::Equal,
            recentre: Recentre::Moment,
            interpolation: Interpolation::Spline,
            max_iter: 10,
            tol_px: 1e-3,
            grid: FiducialGrid {
                fiducials_x: 1,
                fiducials_y: 1,
            },
            weights: Weighting::Counts,
            background_free: false,
            fit_radius_sigma: None,
            min_stars: 5,
            min_stars_per_ovs: 15.0,
            fallback_stars_per_ovs: 5.0,
            min_peak_sigma: 20.0,
            edge_margin_px: 2.0,
            clip_sigma: 3.0,
            clip_passes: 10,
            chi2_drop_factor: 5.0,
            max_shift_px: 1.5,
            clip_hits: true,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |key, reason: String| Err(Error::InvalidParam { key, reason });
        if self.ovs == Some(0) {
            return bad("ovs", "must be at least 1".into());
        }
        if let Some(n) = self.kernel_size {
            if n < 3 || n % 2 == 0 {
                return bad("kernel_size", format!("must be odd and >= 3, got {n}"));
            }
            if self.kernel == KernelKind::SeparableQuartic && n < 7 {
                return bad(
                    "kernel_size",
                    format!("a separable quartic kernel needs >= 7, got {n}"),
                );
            }
        }
        if self.max_iter == 0 {
            return bad("max_iter", "must be at least 1".into());
        }
        let set_radius = self.fit_radius_sigma.map(|v| ("fit_radius_sigma", v));
        for (key, v) in [
            ("tol_px", self.tol_px),
            ("clip_sigma", self.clip_sigma),
            ("chi2_drop_factor", self.chi2_drop_factor),
            ("max_shift_px", self.max_shift_px),
        ]
        .into_iter()
        .chain(set_radius)
        {
            positive_finite(key, v, format!("must be positive and finite, got {v}"))?;
        }
        if self.min_stars < 3 {
            return bad(
                "min_stars",
                format!("must be at least 3, got {}", self.min_stars),
            );
        }
        Ok(())
    }

    /// R_f in sigma for a frame of FWHM `fwhm_px`: the set value, else the paper's 2.5, or 3.5
    /// on undersampled frames, where the wider window brings E from 1.16 to 1.01-1.02 times the
    /// bound at S/N > 150 while on well-sampled frames it makes E worse (docs/center.md).
    pub fn radius_sigma(&self, fwhm_px: f64) -> f64 {
        self.fit_radius_sigma
            .unwrap_or(if fwhm_px < grid::UNDERSAMPLED_FWHM_PX {
                3.5
            } else {
                2.5
            })
    }

    /// The fit settings for a frame of FWHM `fwhm_px` and PSF sigma `sigma_px`.
    pub fn fit_params(&self, fwhm_px: f64, sigma_px: f64, noise: &NoiseModel) -> FitParams {
        let mut f = FitParams::new(self.radius_sigma(fwhm_px) * sigma_px);
        f.weighting = self.weights;
        f.noise = *noise;
        f.background_free = self.background_free;
        f.max_shift_px = self.max_shift_px;
        f.clip_hits = self.clip_hits;
        f
    }

    /// The resolved builder settings for a frame of FWHM `fwhm_px` and sigma `sigma_px`.
    pub fn build_params(&self, fwhm_px: f64, sigma_px: f64, noise: &NoiseModel) -> BuildParams {
        let fit = self.fit_params(fwhm_px, sigma_px, noise);
        let mut b = BuildParams::new(fwhm_px, fit.fit_radius_px);
        b.ovs = self.ovs.unwrap_or(b.ovs);
        b.kernel = self.kernel;
        b.kernel_size = self
            .kernel_size
            .unwrap_or(kernel::auto_kernel_size(fwhm_px, b.ovs));
        b.smoothing = self.smoothing;
        b.node_weights = self.node_weights;
        b.recentre = self.recentre;
        b.interpolation = self.interpolation;
        b.max_iter = self.max_iter;
        b.tol_px = self.tol_px;
        b.clip_sigma = self.clip_sigma;
        b.clip_passes = self.clip_passes;
        b.chi2_drop_factor = self.chi2_drop_factor;
        b.min_stars_per_ovs = self.min_stars_per_ovs;
        b.min_stars = self.min_stars;
        // The build's refits of its sampling stars never clip hits: its per-node clipping deals
        // with them, and an early, rough ePSF would take its own misfit of bright cores for hits
        // (measured: 1-m frames at R_f = 3.5 sigma, z 1.05 -> 5.6).
        b.fit = FitParams {
            clip_hits: false,
            ..fit
        };
        b
    }
}

/// A detected star handed to the `epsf` method: its G-fit centre, detection/G flags and,
/// optionally, a known local background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub x: f64,
    pub y: f64,
    pub flags: u32,
    pub background: Option<f64>,
}

/// Chooses the sampling stars of docs/method/epsf.md#builder among `candidates`: unflagged (no
/// `flags::UNUSABLE` bit), peak above `min_peak_sigma` sigma_bg, R_E + margin from every edge,
/// and no other candidate with a peak above 1 % of theirs within R_E. Returns the stars and
/// the candidates' local backgrounds (index-aligned, None where the annulus is empty).
pub fn select_sampling_stars(
    image: &Image,
    candidates: &[Candidate],
    half_size_px: usize,
    fit_radius_px: f64,
    sigma_bg_adu: f64,
    params: &Params,
) -> (Vec<SamplingStar>, Vec<Option<f64>>) {
    let backgrounds: Vec<Option<f64>> = candidates
        .iter()
        .map(|c| {
            c.background.or_else(|| {
                local_background(image, c.x, c.y, fit_radius_px + 3.0, fit_radius_px + 8.0)
                    .map(|b| b.0)
            })
        })
        .collect();
    let peak = |c: &Candidate, b: f64| -> f64 {
        let (ic, jc) = (c.x.round() as i64, c.y.round() as i64);
        let mut m = f64::NEG_INFINITY;
        for j in jc - 1..=jc + 1 {
            for i in ic - 1..=ic + 1 {
                if i >= 0 && j >= 0 && (i as usize) < image.width && (j as usize) < image.height {
                    m = m.max(image.get(i as usize, j as usize));
                }
            }
        }
        m - b
    };
    let peaks: Vec<f64> = candidates
        .iter()
        .zip(&backgrounds)
        .map(|(c, b)| b.map_or(f64::NAN, |b| peak(c, b)))
        .collect();
    let margin = half_size_px as f64 + params.edge_margin_px;
    let (w, h) = (image.width as f64 - 1.0, image.height as f64 - 1.0);
    let r2 = (half_size_px * half_size_px) as f64;
    let mut by_x: Vec<usize> = (0..candidates.len())
        .filter(|&l| candidates[l].x.is_finite())
        .collect();
    by_x.sort_by(|&a, &b| candidates[a].x.total_cmp(&candidates[b].x));
    let mut out = Vec::new();
    for (k, c) in candidates.iter().enumerate() {
        let Some(b) = backgrounds[k] else { continue };
        let ok = c.flags & flags::UNUSABLE == 0
            && peaks[k] > params.min_peak_sigma * sigma_bg_adu
            && c.x >= margin
            && c.y >= margin
            && c.x <= w - margin
            && c.y <= h - margin;
        if !ok {
            continue;
        }
        // Candidates sorted by x: only those within R_E in x need the distance test.
        let lo = by_x.partition_point(|&l| candidates[l].x < c.x - half_size_px as f64);
        let crowded = by_x[lo..]
            .iter()
            .take_while(|&&l| candidates[l].x <= c.x + half_size_px as f64)
            .any(|&l| {
                let o = &candidates[l];
                l != k
                    && (o.x - c.x).powi(2) + (o.y - c.y).powi(2) <= r2
                    && (peaks[l].is_nan() || peaks[l] > 0.01 * peaks[k])
            });
        if !crowded {
            out.push(SamplingStar {
                x: c.x,
                y: c.y,
                background: b,
                flux: None,
            });
        }
    }
    (out, backgrounds)
}

/// The `epsf` method on one frame: selects the sampling stars, builds the ePSF (or the
/// fiducial field), and fits every candidate with it. `fwhm_px` sets ovs, R_E and the kernel;
/// `sigma_px` sets R_f (the frame sigma, or sigma_P on synthetic sets). Fits are index-aligned
/// with `candidates`; the candidates' own flags are carried into each fit's flags.
pub fn run_frame(
    image: &Image,
    candidates: &[Candidate],
    fwhm_px: f64,
    sigma_px: f64,
    sigma_bg_adu: f64,
    noise: &NoiseModel,
    params: &Params,
) -> Result<(Vec<EpsfFit>, FrameEpsf), Error> {
    params.validate()?;
    for (key, v) in [("fwhm_px", fwhm_px), ("sigma_px", sigma_px)] {
        if v.is_nan() || v <= 0.0 || v.is_infinite() {
            return Err(Error::InvalidParam {
                key,
                reason: format!("must be positive, got {v}"),
            });
        }
    }
    let bp = params.build_params(fwhm_px, sigma_px, noise);
    let (stars, backgrounds) = select_sampling_stars(
        image,
        candidates,
        bp.half_size_px,
        bp.fit.fit_radius_px,
        sigma_bg_adu,
        params,
    );
    let timed = crate::timing::span("center: epsf build");
    let field = build_field(
        image,
        &stars,
        &bp,
        params.grid.fiducials_x,
        params.grid.fiducials_y,
        params.fallback_stars_per_ovs,
    )?;
    drop(timed);
    let fit_stars: Vec<FitStar> = candidates
        .iter()
        .zip(&backgrounds)
        .map(|(c, b)| FitStar {
            background: *b,
            ..c.into()
        })
        .collect();
    let final_fit = FitParams {
        clip_hits: params.clip_hits,
        ..bp.fit
    };
    let mut fits = fit_all(image, &fit_stars, &field, &final_fit);
    for (f, c) in fits.iter_mut().zip(candidates) {
        f.flags |= c.flags;
    }
    Ok((fits, field))
}
