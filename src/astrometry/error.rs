#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("no observation date: set [input] epoch or DATE-OBS")]
    NoEpoch,
    #[error("no pointing: set [instrument] ra_deg/dec_deg or RA/DEC in the header")]
    NoPointing,
    #[error("no pixel scale: set [instrument] scale_arcsec_per_px")]
    NoScale,
    #[error(transparent)]
    Match(#[from] crate::crossmatch::Error),
    #[error(transparent)]
    Plate(#[from] crate::plate::Error),
}

impl Error {
    /// The pipeline stage the failure belongs to.
    pub fn stage(&self) -> &'static str {
        match self {
            Error::Plate(_) => "plate",
            _ => "match",
        }
    }
}
