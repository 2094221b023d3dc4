//! The pipeline file resolved once per run into what every frame's work needs: the raw file
//! stays with the runner, frames get checked, typed values.

use std::path::PathBuf;

use super::{PipelineError, PipelineFile, Stage};
use crate::catalog::Catalog;
use crate::image::time::EpochText;
use crate::image::{HduSelector, MetaOverrides};
use crate::{center, crossmatch, detect, plate};

/// What the per-frame stages of a run are, with their parameters.
pub struct Plan<'a> {
    pub hdu: Option<HduSelector>,
    /// `[instrument]` values that override a frame's header.
    pub overrides: MetaOverrides,
    /// `[instrument]` pointing (degrees), for frames whose header has none.
    pub pointing_deg: (Option<f64>, Option<f64>),
    /// `[instrument] exptime_s`, for frames whose header has none.
    pub exptime_s: Option<f64>,
    /// `[input] epoch` as written (a FITS frame's exposure start) and parsed (loaded frames).
    pub epoch_text: Option<String>,
    pub epoch: Option<EpochText>,
    /// Pointing of frames that give none: the catalogue's centre (it was extracted around the field).
    pub default_pointing_deg: Option<(f64, f64)>,
    pub plots: bool,
    pub detect: Option<&'a detect::Params>,
    pub center: Option<&'a center::Params>,
    pub matching: Option<&'a crossmatch::Params>,
    pub plate: Option<&'a plate::Params>,
    pub catalog: Option<&'a Catalog>,
    /// Folder of the per-frame part files.
    pub parts_dir: PathBuf,
}

impl<'a> Plan<'a> {
    pub fn resolve(
        file: &'a PipelineFile,
        catalog: Option<&'a Catalog>,
        parts_dir: PathBuf,
    ) -> Result<Self, PipelineError> {
        let (mut detect, mut center, mut matching, mut plate) = (None, None, None, None);
        // Validation allows one stage of a kind; should a file hold two, the first counts.
        for stage in &file.stages {
            match stage {
                Stage::Detect(p) => detect = detect.or(Some(p)),
                Stage::Center(p) => center = center.or(Some(p)),
                Stage::Match(p) => matching = matching.or(Some(p)),
                Stage::Plate(p) => plate = plate.or(Some(p)),
                _ => {}
            }
        }
        let ins = &file.instrument;
        Ok(Plan {
            hdu: file.input.hdu.as_ref().map(|h| h.selector()),
            overrides: MetaOverrides {
                gain_e_per_adu: ins.gain_e_per_adu,
                read_noise_e: ins.read_noise_e,
                saturation_adu: ins.saturation_adu,
                scale_arcsec_per_px: ins.scale_arcsec_per_px,
                ..Default::default()
            },
            pointing_deg: file.instrument_pointing_deg()?,
            exptime_s: ins.exptime_s,
            epoch_text: file.input.epoch.clone(),
            epoch: file.input_epoch()?,
            default_pointing_deg: catalog.and_then(|c| crate::catalog::centre_deg(&c.stars)),
            plots: file.output.plots,
            detect,
            center,
            matching,
            plate,
            catalog,
            parts_dir,
        })
    }

    /// `[instrument]`'s pointing when it gives both angles.
    pub fn instrument_pointing_deg(&self) -> Option<(f64, f64)> {
        match self.pointing_deg {
            (Some(a), Some(d)) => Some((a, d)),
            _ => None,
        }
    }
}
