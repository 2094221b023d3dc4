//! The precision-premium statistic (docs/method/premium.md; Lin et al. 2019): the standard deviation
//! of star-pair separation residuals over the frames of a run, as a function of pair separation.
//!
//! Differences over small separations cancel most of the turbulence, differential refraction
//! and distortion errors, so centering differences show at the small-separation end.

mod bootstrap;
mod curve;
mod paired;
mod pairs;

use crate::params_check::{positive, require, within_count};

pub use bootstrap::error_coverage;
pub use curve::{Curve, CurveErrors, CurveFit, MIN_BINS, MIN_F, NoCurve, fit_curve};
pub use paired::{Difference, paired, signed_sqrt};
pub use pairs::{Bin, PairStat, Residual, StarInfo, bin_pairs, pair_statistics, separation_arcsec};

/// Parameters of stage `premium`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Only stars brighter than this Gaia G (mag) form pairs (the paper's cut).
    pub g_max: f64,
    /// Width of the separation bins (arcsec).
    pub bin_width_arcsec: f64,
    /// Bins with fewer pairs are not reported.
    pub min_pairs_per_bin: usize,
    /// Frames in which both stars must be measured; 0 means max(5, N_frames / 2).
    pub min_frames: usize,
    /// Fit the logistic precision-premium curve to the binned medians.
    pub fit_curve: bool,
    /// Draws of the bootstrap over frames that gives each bin its error; 0: none.
    pub bootstrap: usize,
    /// The method the others' paired differences are taken against; None: `gauss` when the run
    /// has it, else its first method.
    pub reference: Option<String>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            g_max: 14.0,
            bin_width_arcsec: 10.0,
            min_pairs_per_bin: 20,
            min_frames: 0,
            fit_curve: true,
            bootstrap: 200,
            reference: None,
        }
    }
}

impl Params {
    /// N_ij >= max(5, N_frames / 2) unless set explicitly.
    pub fn min_frames_for(&self, n_frames: usize) -> usize {
        if self.min_frames > 0 {
            self.min_frames
        } else {
            5.max(n_frames.div_ceil(2))
        }
    }

    pub fn validate(&self) -> Result<(), Error> {
        positive(
            "bin_width_arcsec",
            self.bin_width_arcsec,
            format!("must be > 0, got {}", self.bin_width_arcsec),
        )?;
        require(
            self.min_pairs_per_bin > 0,
            "min_pairs_per_bin",
            "must be >= 1",
        )?;
        within_count("premium", "bootstrap", self.bootstrap)?;
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{key} {reason}")]
    InvalidParam { key: &'static str, reason: String },
    #[error("no catalogue")]
    NoCatalogue,
    #[error("no frame has an observation epoch")]
    NoEpoch,
    #[error("reference \"{reference}\" is not a method of this run ({methods})")]
    NoReference { reference: String, methods: String },
}

crate::params_check::refusal_is_invalid_param!(Error);

/// The index in `methods` of the paired differences' reference.
pub fn reference_index(params: &Params, methods: &[&str]) -> Result<usize, Error> {
    match &params.reference {
        Some(r) => methods
            .iter()
            .position(|m| m == r)
            .ok_or_else(|| Error::NoReference {
                reference: r.clone(),
                methods: methods.join(", "),
            }),
        None => Ok(methods.iter().position(|m| *m == "gauss").unwrap_or(0)),
    }
}

/// The result for one centering method over one run.
#[derive(Debug, Clone)]
pub struct Premium {
    pub pairs: Vec<PairStat>,
    pub bins: Vec<Bin>,
    /// The fitted curve, or why there is none.
    pub curve: Result<CurveFit, NoCurve>,
    /// The curve's parameter errors and band, from the bootstrap's replicates.
    pub curve_errors: Option<CurveErrors>,
    /// Each star's residuals by frame, which [`paired`] compares between methods.
    series: pairs::Series,
    /// Each pair's outlier frames, in the order of `pairs`.
    rejected: Vec<Vec<usize>>,
}

/// The catalogue as the premium sees it: every star at the run's mean epoch (pairs are
/// separations on the sky, so one epoch for the whole run), by source id.
pub fn catalogue_at_epoch(
    stars: &[crate::catalog::CatalogStar],
    mean_epoch_jyear: f64,
) -> std::collections::HashMap<i64, StarInfo> {
    stars
        .iter()
        .map(|s| {
            let (ra, dec) = s.at_epoch(mean_epoch_jyear);
            let info = StarInfo {
                ra_deg: ra,
                dec_deg: dec,
                g_mag: s.g_mag.unwrap_or(f64::NAN),
            };
            (s.source_id, info)
        })
        .collect()
}

/// Pairs, bins and (optionally) the curve for one method's residuals.
pub fn run(
    residuals: &[Residual],
    stars: &std::collections::HashMap<i64, StarInfo>,
    n_frames: usize,
    params: &Params,
) -> Premium {
    let series = pairs::series(residuals, stars, n_frames, params);
    let (pairs, rejected) = pairs::pairs_of(&series, stars, n_frames, params);
    let mut bins = bin_pairs(&pairs, params);
    let replicates = bootstrap::replicate_medians(
        &series,
        &pairs,
        &rejected,
        &bins,
        n_frames,
        params,
        params.bootstrap,
    );
    let errors = bootstrap::bin_errors(&replicates, bins.len());
    for (b, e) in bins.iter_mut().zip(errors) {
        b.err_mas = e;
    }
    let curve = if params.fit_curve {
        fit_curve(&bins)
    } else {
        Err(NoCurve::NotAsked)
    };
    let curve_errors = match &curve {
        Ok(_) => curve::errors(&bins, &replicates),
        Err(_) => None,
    };
    Premium {
        pairs,
        bins,
        curve,
        curve_errors,
        series,
        rejected,
    }
}

#[cfg(test)]
mod tests;
