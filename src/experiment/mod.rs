//! The founding paper's centering experiments on its synthetic sets, rerun from a pipeline file
//! (docs/experiments.md): frames made in memory by the simulator's own generator, detected and
//! centred by the same routines a user's frames go through, residuals against the exact truth,
//! written as one CSV table and its plots.
//!
//! * `ladder`: the flux ladder of every asked set, profile, sigma_B and R_f: std and mean of the
//!   x residuals per method, with the Cramer-Rao bound and the least-squares prediction
//!   (`predict`), optionally after a 30-constant mapping (set 5) or a magnitude term (set 4);
//! * `pixel_phase`: the noise-free pixel-phase bias of G and E against x phase.

mod epsf_from;
mod error;
mod ladder;
mod output;
mod phase;
pub mod predict;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

pub use error::Error;
pub use ladder::mapped_residuals;

use crate::center::Method;
use crate::lsq::Weighting;
use crate::params_check::within_count;

/// What an `experiment` stage measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// std and mean of the x residuals along the flux ladder.
    #[default]
    Ladder,
    /// Noise-free bias against x pixel phase.
    PixelPhase,
}

/// The size of a run: the paper's, or the quick one of the tests (`astroplate run --quick`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    #[default]
    Full,
    /// A quarter of the frames per level (at least one), every third of the levels run, a
    /// quarter of the phases: a check that the findings hold, in seconds.
    Quick,
}

/// Keys of the `experiment` stage (docs/experiments.md#keys).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub kind: Kind,
    /// Paper sets 1..5.
    pub sets: Vec<u8>,
    /// sigma_B levels (ADU); default each set's own.
    pub sigma_b: Option<Vec<f64>>,
    /// Set 2's Moffat FWHMs (px); default 2.0, 2.5 and 5.0. `pixel_phase`: the scanned FWHMs.
    pub fwhm_px: Option<Vec<f64>>,
    /// Only these ladder levels k.
    pub levels: Option<Vec<usize>>,
    /// Every n-th of the kept ladder levels, from the brightest.
    pub level_step: usize,
    /// These fluxes F (ADU) instead of the ladder.
    pub flux_adu: Option<Vec<f64>>,
    /// R_f of every fit and of the ladder's stopping rule, in sigma_P.
    pub r_f_sigma: Vec<f64>,
    pub methods: Vec<Method>,
    /// Weights of wgauss, epsf and true_epsf (gauss keeps unit weights): counts (1/M, the
    /// paper's) or model (1/V).
    pub weights: Weighting,
    pub frames_per_level: usize,
    pub width: usize,
    pub height: usize,
    /// Sampling stars of the ePSF per ovs (the paper's 15); a 3 x 3 grid gets this many per
    /// fiducial.
    pub sampling_stars_per_ovs: Vec<usize>,
    /// Fiducial grid of the built ePSF: [1, 1], or [3, 3] (default for set 5).
    pub epsf_grid: Option<[usize; 2]>,
    pub ovs: Option<usize>,
    /// Expected pixel values only (no noise).
    pub noise_free: bool,
    /// Also the std after the 30-constant mapping of measured onto true positions, per frame.
    pub mapping: bool,
    /// Also the mean offset after a term linear in magnitude, fitted per method over the levels.
    pub magnitude_term: bool,
    /// `pixel_phase`: x phases scanned in [-1/2, 1/2).
    pub phases: usize,
    /// `pixel_phase`: peak of the scanned star (ADU).
    pub peak_adu: f64,
    pub seed: u64,
    pub scale: Scale,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            kind: Kind::Ladder,
            sets: vec![1],
            sigma_b: None,
            fwhm_px: None,
            levels: None,
            level_step: 1,
            flux_adu: None,
            r_f_sigma: vec![2.5],
            methods: vec![
                Method::Gauss,
                Method::Wgauss,
                Method::Epsf,
                Method::TrueEpsf,
            ],
            weights: Weighting::Counts,
            frames_per_level: 4,
            width: 2048,
            height: 2048,
            sampling_stars_per_ovs: vec![15],
            epsf_grid: None,
            ovs: None,
            noise_free: false,
            mapping: false,
            magnitude_term: false,
            phases: 200,
            peak_adu: 60000.0,
            seed: 1,
            scale: Scale::Full,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |key: &'static str, reason: String| Err(Error::InvalidParam { key, reason });
        if self.sets.is_empty() || self.sets.iter().any(|s| !(1..=5).contains(s)) {
            return bad("sets", format!("{:?}: paper sets are 1..5", self.sets));
        }
        if self.methods.is_empty() {
            return bad("methods", "needs at least one method".into());
        }
        if let Some(m) = self.methods.iter().find(|m| matches!(m, Method::Moffat)) {
            return bad(
                "methods",
                format!("`{}` is not one of the paper's methods", m.name()),
            );
        }
        if self.methods.contains(&Method::Auto) && (self.noise_free || self.kind != Kind::Ladder) {
            return bad(
                "methods",
                "`auto` chooses from a frame's noise: it runs on the flux ladder's noisy frames only"
                    .into(),
            );
        }
        if self.r_f_sigma.is_empty()
            || self
                .r_f_sigma
                .iter()
                .any(|r| !(r.is_finite() && *r >= 0.5 && *r <= 10.0))
        {
            return bad(
                "r_f_sigma",
                format!("{:?}: each in 0.5 .. 10", self.r_f_sigma),
            );
        }
        for (key, list) in [
            ("sigma_b", &self.sigma_b),
            ("fwhm_px", &self.fwhm_px),
            ("flux_adu", &self.flux_adu),
        ] {
            if let Some(v) = list
                && (v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)))
            {
                return bad(
                    key,
                    format!("{v:?}: a non-empty list of finite values >= 0"),
                );
            }
        }
        if self
            .fwhm_px
            .as_ref()
            .is_some_and(|v| v.iter().any(|f| *f < 1.0 || *f > 20.0))
        {
            return bad("fwhm_px", "each in 1 .. 20 px".into());
        }
        if self.sampling_stars_per_ovs.is_empty()
            || self
                .sampling_stars_per_ovs
                .iter()
                .any(|n| !(1..=100).contains(n))
        {
            return bad("sampling_stars_per_ovs", "each in 1 .. 100".into());
        }
        if let Some([nx, ny]) = self.epsf_grid
            && !(1..=5).contains(&nx) | !(1..=5).contains(&ny)
        {
            return bad("epsf_grid", format!("[{nx}, {ny}]: each in 1 .. 5"));
        }
        if !(self.peak_adu.is_finite() && self.peak_adu > 0.0) {
            return bad("peak_adu", "must be positive".into());
        }
        for (key, n) in [
            ("frames_per_level", self.frames_per_level),
            ("level_step", self.level_step),
            ("width", self.width),
            ("height", self.height),
            ("phases", self.phases),
        ] {
            within_count("experiment", key, n)?;
        }
        if let Some(o) = self.ovs {
            within_count("experiment", "ovs", o)?;
        }
        Ok(())
    }

    /// The values a scale runs with.
    fn scaled(&self) -> Params {
        match self.scale {
            Scale::Full => self.clone(),
            Scale::Quick => Params {
                frames_per_level: self.frames_per_level.div_ceil(4),
                phases: (self.phases / 4).max(20),
                ..self.clone()
            },
        }
    }

    /// Ladder levels kept at this scale: every `level_step`-th from the brightest, and of those
    /// every third at the quick scale.
    fn keeps_level(&self, index: usize) -> bool {
        let step = self.level_step * if self.scale == Scale::Quick { 3 } else { 1 };
        index % step == 0
    }
}

/// What a run wrote.
#[derive(Debug, Clone)]
pub struct Summary {
    pub table: PathBuf,
    pub plots: Vec<PathBuf>,
    pub rows: usize,
    /// One line per group measured, for the run log.
    pub log: Vec<String>,
}

/// Runs the experiment on the current rayon pool, writing `experiment.csv` and its plots into
/// `out`.
pub fn run(params: &Params, out: &Path, plots: bool) -> Result<Summary, Error> {
    params.validate()?;
    let p = params.scaled();
    std::fs::create_dir_all(out).map_err(|source| Error::Io {
        path: out.to_path_buf(),
        source,
    })?;
    match p.kind {
        Kind::Ladder => {
            let (rows, log) = ladder::run(&p)?;
            output::ladder(&rows, &p, out, plots, log)
        }
        Kind::PixelPhase => {
            let (rows, log) = phase::run(&p)?;
            output::phase(&rows, out, plots, log)
        }
    }
}
