//! What a simulated frame's header says about how it was made. The simulator writes these
//! private keys; this is the one place that reads them, so the generic frame handling never
//! depends on them.

use std::sync::Arc;

use super::Error;
use crate::image::Header;
use crate::psf::PsfField;

/// The simulator's header keys, read once per frame.
#[derive(Clone, Default)]
pub struct SimulatedTruth {
    /// The generating profile (SIMPSF): what `true_epsf` fits with.
    pub profile: Option<Arc<dyn PsfField>>,
    /// The paper's synthetic sets fit with sigma = sigma_P (SIMSIGP) and the nominal FWHM of the
    /// generating profile instead of the values measured on the frame (docs/method).
    pub sigma_p_px: Option<f64>,
    pub nominal_fwhm_px: Option<f64>,
    /// Gaussian noise sigma_B on a noiseless pedestal (SIGMAB with SKYNOISE = 'gaussian'): the
    /// frame's noise model is that, not Poisson + read noise.
    pub gaussian_sigma_b_adu: Option<f64>,
}

impl std::fmt::Debug for SimulatedTruth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimulatedTruth")
            .field("profile", &self.profile.is_some())
            .field("sigma_p_px", &self.sigma_p_px)
            .field("nominal_fwhm_px", &self.nominal_fwhm_px)
            .field("gaussian_sigma_b_adu", &self.gaussian_sigma_b_adu)
            .finish()
    }
}

impl SimulatedTruth {
    /// Reads SIMPSF, SIMSIGP, SKYNOISE and SIGMAB; every field is None on a real frame.
    pub fn from_header(header: &Header) -> Result<Self, Error> {
        let bad = |reason: String| Error::SimulatedHeader {
            key: "SIMPSF",
            reason,
        };
        let spec = crate::simulate::ProfileSpec::from_header("SIMPSF", |k| {
            header.get_str(k).map(str::to_string)
        })
        .transpose()
        .map_err(|e| bad(e.to_string()))?;
        let profile = spec
            .as_ref()
            .map(|s| s.build().map_err(|e| bad(e.to_string())))
            .transpose()?;
        let sigma_p_px = header.get_f64("SIMSIGP");
        let gaussian = header.get_str("SKYNOISE") == Some("gaussian");
        Ok(SimulatedTruth {
            profile,
            sigma_p_px,
            nominal_fwhm_px: sigma_p_px.and(spec.as_ref().map(|s| s.fwhm_px())),
            gaussian_sigma_b_adu: if gaussian {
                header.get_f64("SIGMAB")
            } else {
                None
            },
        })
    }
}
