//! The real 72-frame M67 centroid set against Gaia DR3 (shared/data/real), read once for the
//! `m67_*` tests: every frame is solved from the approximate scale alone (orientation and the
//! mirror parity are found by the pattern match), with the rms figures per order that
//! docs/plate.md records.

use std::sync::OnceLock;

use super::*;
use crate::catalog;
use crate::image::time::parse_epoch;
use crate::load_centers::{self, LoadedCenters};

pub(super) struct M67 {
    pub loaded: LoadedCenters,
    pub catalogue: Vec<CatalogStar>,
    pub epoch_jyear: f64,
}

/// One frame's stars, as the pipeline's `load_centers` path hands them over.
pub(super) struct M67Frame {
    pub name: String,
    pub pointing_deg: (f64, f64),
    pub detected: Vec<Detection>,
    pub centers: Vec<Center>,
}

pub(super) fn m67() -> &'static M67 {
    static DATA: OnceLock<M67> = OnceLock::new();
    DATA.get_or_init(|| {
        let real = crate::testkit::shared_real();
        let dir = real.join("m67_72frame_centroids_vancky");
        let lp: load_centers::Params = toml::from_str(
            r#"path = "centroids_cleaned.csv"
columns = { frame = "frame", x = "x_pix", y = "y_pix", flux = "flux_gauss" }
frames_path = "frames.csv"
frame_columns = { frame = "frame", ra = "ra_center_deg", dec = "dec_center_deg" }"#,
        )
        .expect("params");
        let loaded = load_centers::run(&lp, &dir).expect("load_centers");
        let cat = catalog::read(
            &real.join("m67_gaia_dr3_djk272/NGC2682_M67-result.csv"),
            &catalog::Params::default(),
        )
        .expect("catalogue");
        // 2015-04-24, the night of the file names; the hour is unknown, and a day moves a
        // 10 mas/yr star by 0.03 mas.
        let epoch_jyear = parse_epoch("2015-04-24T16:00:00")
            .expect("epoch")
            .julian_year_tt()
            .expect("after 1972");
        M67 {
            loaded,
            catalogue: cat.stars,
            epoch_jyear,
        }
    })
}

impl M67 {
    pub fn frames(&self) -> impl Iterator<Item = M67Frame> + '_ {
        self.loaded.frames.iter().map(|f| M67Frame {
            name: f.name.clone(),
            pointing_deg: (f.ra_deg.expect("ra"), f.dec_deg.expect("dec")),
            detected: f.detections(),
            centers: f.centers(),
        })
    }

    pub fn frame(&self, name: &str) -> M67Frame {
        self.frames().find(|f| f.name == name).expect("frame")
    }

    pub fn info(&self, pointing_deg: (f64, f64)) -> FrameInfo<'static> {
        FrameInfo {
            width_px: self.loaded.width_px,
            height_px: self.loaded.height_px,
            epoch_jyear: Some(self.epoch_jyear),
            pointing_rad: Some((pointing_deg.0.to_radians(), pointing_deg.1.to_radians())),
            scale_arcsec_per_px: Some(0.58),
            orientation: None,
            wcs: None,
            fwhm_px: None,
        }
    }

    /// The frame solved as the pipeline solves it (default match and plate parameters).
    pub fn solve(
        &self,
        f: &M67Frame,
        info: &FrameInfo,
    ) -> Result<FrameSolution<'_>, super::super::Error> {
        solve_frame(
            info,
            &f.detected,
            &[&f.centers],
            &self.catalogue,
            &crossmatch::Params::default(),
            &plate::Params::default(),
        )
    }
}

/// Separation in mas of two (ra, dec) positions in degrees.
pub(super) fn sep_mas(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0) * b.1.to_radians().cos()).hypot(a.1 - b.1) * 3.6e6
}

pub(super) fn median(v: Vec<f64>) -> f64 {
    crate::stats::median(&v)
}
