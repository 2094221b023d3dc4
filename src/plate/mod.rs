//! Polynomial plate models (docs/method/plate.md#polynomial-orders): pixel (x, y) -> standard coordinates (xi, eta),
//! orders 1-4 (6, 12, 20, 30 constants) with an optional magnitude term, solved by Householder
//! QR on the matched stars with iterative sigma clipping and an order fall-back when stars are few.
//!
//! Angles: standard coordinates go in and out in radians (`xi_rad`); residuals and rms are in
//! mas. Pixels are 0-based. See docs/plate.md.

mod fit;
mod terms;
mod wcs;

pub use fit::{Fallback, PlateErrors, PlateInput, PlateSolution, StarResidual, fit, fit_model};
pub use terms::{MAX_ORDER, Normalisation, eval_terms, exponents, n_terms, term_name};
pub use wcs::{SipWcs, to_wcs};

use serde::{Deserialize, Serialize};

/// Milliarcseconds per radian.
pub const MAS_PER_RAD: f64 = 180.0 / std::f64::consts::PI * 3600.0 * 1000.0;

/// Which magnitude the optional magnitude term uses. The fit itself takes whatever value the
/// caller puts in [`PlateInput::mag`]; this tells the caller which one to put there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MagnitudeSource {
    /// -2.5 log10(flux) of the centering fit (the default of docs/method/plate.md#magnitude-term).
    #[default]
    Instrumental,
    /// The catalogue's G magnitude.
    GaiaG,
}

/// How the stars of a plate fit are weighted (docs/method/plate.md#weights).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Weights {
    /// 1 / (centering^2 + catalogue(t)^2 + sigma_extra^2) per star and axis, sigma_extra
    /// fitted so that the normalised residuals have unit variance; clipping on normalised
    /// residuals.
    #[default]
    InverseVariance,
    /// Every star 1, clipping on each axis's rms: the founding paper's reduction.
    Unit,
}

/// Parameters of the `plate` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Polynomial order 1..=4 (6, 12, 20 or 30 constants).
    pub order: u8,
    /// Add a term linear in magnitude to each axis (+2 constants).
    pub magnitude_term: bool,
    /// Reject stars whose residual on either axis exceeds this many times that axis's rms.
    pub clip_sigma: f64,
    /// Maximum number of reject-and-refit passes.
    pub max_passes: u32,
    /// Magnitude used by the magnitude term.
    pub magnitude_source: MagnitudeSource,
    /// How stars are weighted.
    pub weights: Weights,
    /// Reference stars need catalogue G >= this (None: no limit); a limit set leaves stars
    /// without G out.
    pub ref_mag_min: Option<f64>,
    /// Reference stars need catalogue G <= this (None: no limit).
    pub ref_mag_max: Option<f64>,
    /// Add to each star's centering error the shift predicted from catalogue stars the frame did
    /// not resolve (docs/method/plate.md#catalogue-blends).
    pub catalogue_blends: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            order: 4,
            magnitude_term: false,
            clip_sigma: 3.0,
            max_passes: 5,
            magnitude_source: MagnitudeSource::Instrumental,
            weights: Weights::InverseVariance,
            ref_mag_min: None,
            ref_mag_max: None,
            catalogue_blends: true,
        }
    }
}

impl Params {
    /// Checks ranges; the message names the key.
    pub fn validate(&self) -> Result<(), Error> {
        if !(1..=MAX_ORDER).contains(&self.order) {
            return Err(Error::BadParam(format!(
                "order = {} (must be 1, 2, 3 or 4)",
                self.order
            )));
        }
        // A loop count (issue 15): the range is docs/pipeline-format.md's.
        crate::params_check::outside_range("plate", "max_passes", f64::from(self.max_passes))
            .map_err(|(lo, hi)| {
                Error::BadParam(format!(
                    "max_passes = {} (must lie in [{lo}, {hi}])",
                    self.max_passes
                ))
            })?;
        if !(self.clip_sigma.is_finite() && self.clip_sigma > 0.0) {
            return Err(Error::BadParam(format!(
                "clip_sigma = {} (must be > 0)",
                self.clip_sigma
            )));
        }
        for (key, v) in [
            ("ref_mag_min", self.ref_mag_min),
            ("ref_mag_max", self.ref_mag_max),
        ] {
            if let Some(m) = v
                && !m.is_finite()
            {
                return Err(Error::BadParam(format!(
                    "{key} = {m} (must be a finite magnitude)"
                )));
            }
        }
        if let (Some(lo), Some(hi)) = (self.ref_mag_min, self.ref_mag_max)
            && lo > hi
        {
            return Err(Error::BadParam(format!(
                "ref_mag_min = {lo} > ref_mag_max = {hi} (no reference star could pass)"
            )));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("plate: invalid parameter {0}")]
    BadParam(String),
    #[error(
        "plate: {n_stars} usable stars, fewer than the {needed} needed even for the 6-constant model (3 per term)"
    )]
    TooFewStars { n_stars: usize, needed: usize },
    #[error("plate: star {index} has a non-finite {what}")]
    NonFinite { index: usize, what: &'static str },
    #[error(
        "plate: the design matrix is singular (stars collinear or clustered, or constant magnitudes with the magnitude term)"
    )]
    Singular,
    #[error("plate: invalid frame size {width_px} x {height_px}")]
    BadFrame { width_px: f64, height_px: f64 },
}
