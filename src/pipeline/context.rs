//! What the per-frame stages need to know about a FITS frame, from its header with the run's
//! `[instrument]` and `[input]` values applied.

use std::path::Path;

use super::plan::Plan;
use crate::image::time::EpochText;
use crate::image::{self, FrameMeta, Header, Image, MetaOverrides, Wcs};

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
    /// Why the header's WCS is not used (`FrameMeta::wcs_unused`).
    pub wcs_unused: Option<String>,
}

impl FrameContext {
    pub fn new(
        path: &Path,
        header: &Header,
        image: &Image,
        plan: &Plan,
    ) -> Result<Self, image::Error> {
        // Gain, read noise, saturation, scale and pointing from the file override the header
        // (a header's RA/DEC can be the object's, not the frame's); the exposure time is a
        // fallback for frames whose header has none. `[input] epoch`
        // wins over any header date, even a wrong or unreadable one
        // (docs/method/catalogue.md#observation-epoch): a UTC epoch stands for DATE-OBS (the
        // exposure start, so mid-exposure adds EXPTIME/2), a Julian year is the epoch itself.
        let epoch_utc = plan.epoch.and_then(EpochText::utc);
        let overrides = MetaOverrides {
            date_obs_utc: epoch_utc.and(plan.epoch_text.clone()),
            ignore_header_date: plan.epoch.is_some(),
            ra_deg: plan.pointing_deg.0,
            dec_deg: plan.pointing_deg.1,
            ..plan.overrides.clone()
        };
        let mut meta = FrameMeta::from_header(path, image.width, image.height, header, &overrides)?;
        if meta.exptime_s.is_none() && plan.exptime_s.is_some() {
            let fallback = MetaOverrides {
                exptime_s: plan.exptime_s,
                ..overrides.clone()
            };
            meta = FrameMeta::from_header(path, image.width, image.height, header, &fallback)?;
        }
        let epoch_jyear = match plan.epoch {
            Some(EpochText::JulianYear(j)) => Some(j),
            _ => meta.epoch_tt_jyear,
        };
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
        Ok(FrameContext {
            width: image.width,
            height: image.height,
            epoch_jyear,
            pointing_rad: pointing,
            scale_arcsec_per_px: scale,
            saturation_adu: meta.saturation_adu,
            gain_e_per_adu: meta.gain_e_per_adu,
            read_noise_e: meta.read_noise_e,
            wcs: meta.wcs,
            wcs_unused: meta.wcs_unused,
        })
    }

    /// The frame as the astrometry sees it.
    pub fn info(&self) -> crate::astrometry::FrameInfo<'_> {
        crate::astrometry::FrameInfo {
            width_px: self.width as f64,
            height_px: self.height as f64,
            epoch_jyear: self.epoch_jyear,
            pointing_rad: self.pointing_rad,
            scale_arcsec_per_px: self.scale_arcsec_per_px,
            orientation: None,
            wcs: self.wcs.as_ref(),
            fwhm_px: None,
        }
    }
}
