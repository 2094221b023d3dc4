use std::path::PathBuf;

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("experiment key `{key}`: {reason}")]
    InvalidParam { key: &'static str, reason: String },
    #[error("simulate: {0}")]
    Simulate(#[from] crate::simulate::Error),
    #[error("set {set}, profile {profile}, sigma_B {sigma_b}: {what}")]
    Group {
        set: u8,
        profile: usize,
        sigma_b: f64,
        what: String,
    },
    #[error("pixel phase, FWHM {fwhm} px: {what}")]
    Scan { fwhm: f64, what: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("plot {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}

crate::params_check::refusal_is_invalid_param!(Error);
