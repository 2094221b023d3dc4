//! Rows of `astrometry.csv` and `plates.csv` (interface.md) for one reduced frame.

use serde::Serialize;

use super::{FrameReduction, SkyStar};
use crate::crossmatch::{Detection, Found, Parity};

/// One matched star of `astrometry.csv`. Pixels in the FITS convention (first pixel 1.0).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AstrometryRow {
    pub frame: String,
    /// Index of the detection within the frame (0-based, as in centers.csv).
    pub star: usize,
    pub method: String,
    pub source_id: i64,
    pub x: f64,
    pub y: f64,
    pub g: f64,
    /// Measured position, degrees.
    pub ra: f64,
    pub dec: f64,
    pub dxi_mas: f64,
    pub deta_mas: f64,
    pub used: bool,
}

/// One frame of `plates.csv`; the columns after `rms_eta_mas` are this project's extension.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlateRow {
    pub frame: String,
    pub method: String,
    pub order: u8,
    pub magnitude_term: bool,
    pub n_used: usize,
    pub n_rejected: usize,
    pub rms_xi_mas: f64,
    pub rms_eta_mas: f64,
    /// The requested order when a fall-back happened, else empty.
    pub fallback_from_order: Option<u8>,
    pub n_matches: usize,
    pub found: Found,
    pub false_match_probability: f64,
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    pub parity: Parity,
    pub tangent_ra_deg: f64,
    pub tangent_dec_deg: f64,
}

/// `sky[k].source_id` names the catalogue star; `method` is the centering method's name.
pub fn astrometry_rows(
    frame: &str,
    method: &str,
    red: &FrameReduction,
    detections: &[Detection],
    sky: &[SkyStar],
) -> Vec<AstrometryRow> {
    red.stars
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let m = s.matched?;
            Some(AstrometryRow {
                frame: frame.to_string(),
                star: i,
                method: method.to_string(),
                source_id: sky[m.sky].source_id,
                x: detections[i].x + 1.0,
                y: detections[i].y + 1.0,
                g: sky[m.sky].mag,
                ra: s.ra_deg,
                dec: s.dec_deg,
                dxi_mas: m.dxi_mas,
                deta_mas: m.deta_mas,
                used: m.used,
            })
        })
        .collect()
}

pub fn plate_row(frame: &str, method: &str, red: &FrameReduction) -> PlateRow {
    let s = &red.solution;
    let m = &red.matching;
    PlateRow {
        frame: frame.to_string(),
        method: method.to_string(),
        order: s.order,
        magnitude_term: s.magnitude_term,
        n_used: s.n_used,
        n_rejected: s.n_rejected,
        rms_xi_mas: s.rms_xi_mas,
        rms_eta_mas: s.rms_eta_mas,
        fallback_from_order: s.fallback.map(|f| f.requested_order),
        n_matches: m.pairs.len(),
        found: m.found,
        false_match_probability: m.false_match_probability,
        scale_arcsec_per_px: m.scale_arcsec_per_px,
        rotation_deg: m.rotation_deg,
        parity: m.parity,
        tangent_ra_deg: red.tangent_ra_deg,
        tangent_dec_deg: red.tangent_dec_deg,
    }
}
