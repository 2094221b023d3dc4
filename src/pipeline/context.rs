//! What the per-frame stages need to know about a frame, from its header with the pipeline
//! file's `[instrument]` and `[input]` overrides applied.

use std::path::Path;
use std::sync::Arc;

use super::PipelineFile;
use super::config::AngleKey;
use crate::image::{FrameMeta, Header, Image, MetaOverrides, Wcs};
use crate::psf::PsfField;

/// The frame's facts, resolved.
pub struct FrameContext {
    pub width: usize,
    pub height: usize,
    /// Mid-exposure epoch (Julian year, TT).
    pub epoch_jyear: Option<f64>,
    /// Pointing (tangent-point estimate), radians.
    pub pointing_rad: Option<(f64, f64)>,
    pub scale_arcsec_per_px: Option<f64>,
    pub saturation_adu: Option<f64>,
    pub gain_e_per_adu: Option<f64>,
    pub read_noise_e: Option<f64>,
    pub wcs: Option<Wcs>,
    /// The generating profile of a simulated frame (SIMPSF), for `true_epsf`.
    pub true_psf: Option<Arc<dyn PsfField>>,
    /// The synthetic frame's noise (SIGMAB with SKYNOISE = 'gaussian': Gaussian sigma_B on a noiseless pedestal).
    pub synthetic_sigma_b: Option<f64>,
    /// Synthetic paper sets fit with sigma = sigma_P (SIMSIGP) and the nominal FWHM of the
    /// generating profile (science.md 4, item 5).
    pub sigma_override_px: Option<f64>,
    pub fwhm_override_px: Option<f64>,
}

/// An `[instrument]` angle in degrees: a number, or a sexagesimal string (hours for RA).
pub(super) fn angle(a: &Option<AngleKey>, hours: bool) -> Result<Option<f64>, String> {
    match a {
        None => Ok(None),
        Some(AngleKey::Degrees(d)) => Ok(Some(*d)),
        Some(AngleKey::Text(t)) => {
            crate::image::parse_sexagesimal(t, hours)
                .map(Some)
                .map_err(|e| {
                    format!(
                        "[instrument] {}: {e}",
                        if hours { "ra_deg" } else { "dec_deg" }
                    )
                })
        }
    }
}

impl FrameContext {
    pub fn new(
        path: &Path,
        header: &Header,
        image: &Image,
        file: &PipelineFile,
    ) -> Result<Self, String> {
        let ins = &file.instrument;
        // Gain, read noise, saturation and scale from the file override the header; pointing
        // and date are fallbacks "for frames whose header has none" (interface.md).
        let overrides = MetaOverrides {
            gain_e_per_adu: ins.gain_e_per_adu,
            read_noise_e: ins.read_noise_e,
            saturation_adu: ins.saturation_adu,
            scale_arcsec_per_px: ins.scale_arcsec_per_px,
            ..Default::default()
        };
        let mut meta = FrameMeta::from_header(path, image.width, image.height, header, &overrides)
            .map_err(|e| e.to_string())?;
        if meta.date_obs_utc.is_none() || meta.exptime_s.is_none() || meta.ra_deg.is_none() {
            let fallback = MetaOverrides {
                date_obs_utc: meta
                    .date_obs_utc
                    .is_none()
                    .then(|| file.input.epoch.clone())
                    .flatten(),
                exptime_s: meta.exptime_s.is_none().then_some(ins.exptime_s).flatten(),
                ra_deg: if meta.ra_deg.is_none() {
                    angle(&ins.ra_deg, true)?
                } else {
                    None
                },
                dec_deg: if meta.dec_deg.is_none() {
                    angle(&ins.dec_deg, false)?
                } else {
                    None
                },
                ..overrides
            };
            meta = FrameMeta::from_header(path, image.width, image.height, header, &fallback)
                .map_err(|e| e.to_string())?;
        }
        let pointing = match (meta.ra_deg, meta.dec_deg) {
            (Some(a), Some(d)) => Some((a.to_radians(), d.to_radians())),
            _ => meta.wcs.as_ref().map(|w| {
                let (a, d) = w.pixel_to_world(
                    image.width as f64 / 2.0 - 0.5,
                    image.height as f64 / 2.0 - 0.5,
                );
                (a.to_radians(), d.to_radians())
            }),
        };
        let scale = meta
            .scale_arcsec_per_px
            .or_else(|| meta.wcs.as_ref().map(|w| w.scale_arcsec_per_px()));
        let spec = crate::simulate::ProfileSpec::from_header("SIMPSF", |k| {
            header.get_str(k).map(str::to_string)
        })
        .transpose()
        .map_err(|e| format!("SIMPSF: {e}"))?;
        let true_psf = spec
            .as_ref()
            .map(|s| s.build().map_err(|e| format!("SIMPSF: {e}")))
            .transpose()?;
        // The paper's sets: a noiseless pedestal with Gaussian noise sigma_B, fitted with
        // sigma = sigma_P and the nominal FWHM (science.md 4, item 5).
        let paper_set = header.get_f64("SIMSIGP").is_some();
        let gaussian_noise = header.get_str("SKYNOISE") == Some("gaussian");
        Ok(FrameContext {
            width: image.width,
            height: image.height,
            epoch_jyear: meta.epoch_tt_jyear,
            pointing_rad: pointing,
            scale_arcsec_per_px: scale,
            saturation_adu: meta.saturation_adu,
            gain_e_per_adu: meta.gain_e_per_adu,
            read_noise_e: meta.read_noise_e,
            wcs: meta.wcs,
            true_psf,
            synthetic_sigma_b: if gaussian_noise {
                header.get_f64("SIGMAB")
            } else {
                None
            },
            sigma_override_px: header.get_f64("SIMSIGP"),
            fwhm_override_px: if paper_set {
                spec.as_ref().map(|s| s.fwhm_px())
            } else {
                None
            },
        })
    }

    /// The header WCS's linear part about (a0, d0), for the matcher's hint.
    pub fn wcs_affine(&self, a0: f64, d0: f64) -> Option<crate::crossmatch::Affine> {
        let w = self.wcs.as_ref()?;
        let at = |x: f64, y: f64| -> Option<(f64, f64)> {
            let (a, d) = w.pixel_to_world(x, y);
            crate::catalog::projection::project(a.to_radians(), d.to_radians(), a0, d0)
        };
        let (cx, cy) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        let (x0, e0) = at(cx, cy)?;
        let (x1, e1) = at(cx + 1.0, cy)?;
        let (x2, e2) = at(cx, cy + 1.0)?;
        let (dxx, dxy, dex, dey) = (x1 - x0, x2 - x0, e1 - e0, e2 - e0);
        Some(crate::crossmatch::Affine {
            xi: [x0 - dxx * cx - dxy * cy, dxx, dxy],
            eta: [e0 - dex * cx - dey * cy, dex, dey],
        })
    }
}
