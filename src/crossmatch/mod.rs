//! Cross-match of detections with the reference catalogue (docs/method/matching.md): an initial
//! pixel -> tangent-plane transform from the hint (header WCS, or pointing + scale + rotation +
//! parity, with an offset vote) or, when orientation, parity or pointing are unknown or wrong, a
//! triangle pattern match; then mutual nearest neighbours in a k-d tree with an iteratively
//! tightened radius, a 6-constant linear fit, the full plate model and one more match.
//!
//! ("match" is a Rust keyword, hence the module name.) See docs/crossmatch.md.

mod nearest;
mod pattern;
mod run;
mod similarity;

pub use nearest::{Pair, PointTree, mutual_matches};
pub use run::{Found, MatchPair, MatchResult, PatternReport, run};
pub use similarity::{Parity, Similarity, decompose};

use serde::{Deserialize, Serialize};

/// One detected star: 0-based pixel position and flux (any unit; only the ranking matters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub x: f64,
    pub y: f64,
    pub flux: f64,
}

/// One catalogue star projected on the tangent plane of the frame's pointing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefStar {
    pub xi_rad: f64,
    pub eta_rad: f64,
    /// Magnitude (brighter = smaller); ranks stars for the pattern match.
    pub mag: f64,
    /// Caller's index (e.g. into the catalogue), handed back in the pairs.
    pub index: usize,
}

/// Frame size in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameGeometry {
    pub width_px: f64,
    pub height_px: f64,
}

/// A linear pixel -> tangent-plane map, e.g. a header WCS's CD matrix and CRPIX re-expressed
/// about the tangent point: `xi = xi[0] + xi[1] x + xi[2] y` (radians, 0-based pixels), same for eta.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    pub xi: [f64; 3],
    pub eta: [f64; 3],
}

/// What is known about the frame before matching. The tangent point of the catalogue's
/// projection is the pointing; the frame centre is assumed to lie there unless `wcs` says otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hint {
    /// Approximate scale (within `scale_tolerance`).
    pub scale_arcsec_per_px: f64,
    /// Angle from the pixel x axis to the xi axis, counter-clockwise, in the convention of [`Similarity`].
    pub rotation_deg: Option<f64>,
    pub parity: Option<Parity>,
    pub wcs: Option<Affine>,
}

impl Hint {
    /// The hint a header WCS gives: its linear part at the frame centre, expressed in the
    /// tangent plane of (tangent_ra_deg, tangent_dec_deg), where the catalogue is projected.
    /// `None` when the WCS cannot place the frame centre on the sky.
    pub fn from_wcs(
        wcs: &crate::image::Wcs,
        tangent_ra_deg: f64,
        tangent_dec_deg: f64,
        frame: &FrameGeometry,
    ) -> Option<Self> {
        let (a0, d0) = (tangent_ra_deg.to_radians(), tangent_dec_deg.to_radians());
        let (xc, yc) = ((frame.width_px - 1.0) / 2.0, (frame.height_px - 1.0) / 2.0);
        // Differences over 100 px average the distortion's curvature near the centre.
        let h = 100.0;
        let at = |x: f64, y: f64| {
            let (ra, dec) = wcs.pixel_to_world(x, y);
            crate::catalog::projection::project(ra.to_radians(), dec.to_radians(), a0, d0)
        };
        let (c, px, mx, py, my) = (
            at(xc, yc)?,
            at(xc + h, yc)?,
            at(xc - h, yc)?,
            at(xc, yc + h)?,
            at(xc, yc - h)?,
        );
        let dx = [(px.0 - mx.0) / (2.0 * h), (px.1 - mx.1) / (2.0 * h)];
        let dy = [(py.0 - my.0) / (2.0 * h), (py.1 - my.1) / (2.0 * h)];
        let aff = Affine {
            xi: [c.0 - dx[0] * xc - dy[0] * yc, dx[0], dy[0]],
            eta: [c.1 - dx[1] * xc - dy[1] * yc, dx[1], dy[1]],
        };
        let det = dx[0] * dy[1] - dy[0] * dx[1];
        if !(det.is_finite() && det != 0.0) {
            return None;
        }
        Some(Hint {
            scale_arcsec_per_px: det.abs().sqrt() * 180.0 / std::f64::consts::PI * 3600.0,
            rotation_deg: None,
            parity: None,
            wcs: Some(aff),
        })
    }

    pub fn scale_only(scale_arcsec_per_px: f64) -> Self {
        Hint {
            scale_arcsec_per_px,
            rotation_deg: None,
            parity: None,
            wcs: None,
        }
    }
}

/// When to run the triangle pattern match.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PatternMode {
    /// Use the hint when it gives the orientation (WCS, or rotation and parity) and it verifies;
    /// otherwise run the pattern match.
    #[default]
    Auto,
    Always,
    /// Trust the hint (missing rotation = 0, missing parity = direct); only the offset vote runs.
    Never,
}

/// Parameters of the `match` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// First match radius r_m, pixels.
    pub radius_px: f64,
    /// Floor of the tightened radius, pixels.
    pub min_radius_px: f64,
    /// Tightened radius = this x the rms of the last fit (the larger axis).
    pub radius_rms_factor: f64,
    pub pattern: PatternMode,
    /// Brightest detections (and, scaled by area, catalogue stars) used by the pattern match
    /// and the offset vote.
    pub n_brightest: usize,
    /// Allowed fractional error of the hint's scale.
    pub scale_tolerance: f64,
    /// Radius of the catalogue area searched by the pattern match around the pointing, in
    /// units of the frame's half-diagonal (1.5 covers a pointing error of half the half-diagonal).
    pub search_radius_frac: f64,
    /// Half-width of the offset vote box, arcsec.
    pub offset_search_arcsec: f64,
    /// Bin size of the offset vote, pixels.
    pub offset_bin_px: f64,
    /// Fewest matches accepted for a frame (at least [`MIN_MATCHES`]).
    pub min_matches: usize,
    /// Largest accepted probability that the matches found are chance coincidences.
    pub max_false_match_probability: f64,
    /// Order of the plate model used for the final match (1..=4).
    pub plate_order: u8,
}

/// The fewest matches any frame can be accepted with: a linear plate fit's 3 stars per term.
pub const MIN_MATCHES: usize = 9;

impl Default for Params {
    fn default() -> Self {
        Params {
            radius_px: 5.0,
            min_radius_px: 1.0,
            radius_rms_factor: 3.0,
            pattern: PatternMode::Auto,
            n_brightest: 40,
            scale_tolerance: 0.15,
            search_radius_frac: 1.5,
            offset_search_arcsec: 60.0,
            offset_bin_px: 2.0,
            min_matches: 10,
            max_false_match_probability: 1e-6,
            plate_order: 4,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), Error> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let bad =
            |key: &str, v: String, why: &str| Err(Error::BadParam(format!("{key} = {v} ({why})")));
        if !pos(self.radius_px) {
            return bad("radius_px", self.radius_px.to_string(), "must be > 0");
        }
        if !pos(self.min_radius_px) {
            return bad(
                "min_radius_px",
                self.min_radius_px.to_string(),
                "must be > 0",
            );
        }
        if !pos(self.radius_rms_factor) {
            return bad(
                "radius_rms_factor",
                self.radius_rms_factor.to_string(),
                "must be > 0",
            );
        }
        // The range keeps the catalogue share (up to 4 n_brightest) from overflowing (issue 15).
        // The vote box in bins, (2 search / bin + 1)^2 trials, must not overflow (issue 15).
        for (key, v) in [
            ("n_brightest", self.n_brightest as f64),
            ("offset_search_arcsec", self.offset_search_arcsec),
            ("offset_bin_px", self.offset_bin_px),
        ] {
            if let Err((lo, hi)) = crate::params_check::outside_range("match", key, v) {
                let shown = if key == "n_brightest" {
                    self.n_brightest.to_string()
                } else {
                    v.to_string()
                };
                return bad(key, shown, &format!("must lie in [{lo}, {hi}]"));
            }
        }
        if !(self.scale_tolerance.is_finite()
            && self.scale_tolerance > 0.0
            && self.scale_tolerance < 1.0)
        {
            return bad(
                "scale_tolerance",
                self.scale_tolerance.to_string(),
                "must be in (0, 1)",
            );
        }
        if !(self.search_radius_frac.is_finite() && self.search_radius_frac >= 1.0) {
            return bad(
                "search_radius_frac",
                self.search_radius_frac.to_string(),
                "must be >= 1",
            );
        }
        if !pos(self.offset_search_arcsec) || !pos(self.offset_bin_px) {
            return bad(
                "offset_search_arcsec / offset_bin_px",
                format!("{} / {}", self.offset_search_arcsec, self.offset_bin_px),
                "must be > 0",
            );
        }
        // The match's linear fit, like every plate fit, needs 3 stars per term and axis.
        if self.min_matches < MIN_MATCHES {
            return bad(
                "min_matches",
                self.min_matches.to_string(),
                "must be >= 9 (the linear fit that places the catalogue needs 3 stars per term)",
            );
        }
        if !(self.max_false_match_probability > 0.0 && self.max_false_match_probability <= 1.0) {
            return bad(
                "max_false_match_probability",
                self.max_false_match_probability.to_string(),
                "must be in (0, 1]",
            );
        }
        if !(1..=4).contains(&self.plate_order) {
            return bad("plate_order", self.plate_order.to_string(), "must be 1..=4");
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("match: invalid parameter {0}")]
    BadParam(String),
    #[error("match: invalid hint: {0}")]
    BadHint(String),
    #[error("match: {what} {index} has a non-finite position")]
    NonFinite { what: &'static str, index: usize },
    #[error("match: only {n} detections (need at least {needed})")]
    TooFewDetections { n: usize, needed: usize },
    #[error(
        "match: no catalogue star within {radius_arcmin:.1}' of the pointing (no overlap with the catalogue)"
    )]
    NoCatalogue { radius_arcmin: f64 },
    #[error(
        "match: no overlap with the catalogue found: best transform matched {n_matches} of {n_detections} detections, false-match probability {false_match_probability:.1e} (limit {limit:.0e}, need >= {min_matches} matches)"
    )]
    NoMatch {
        n_matches: usize,
        n_detections: usize,
        false_match_probability: f64,
        limit: f64,
        min_matches: usize,
    },
    #[error("match: plate fit failed")]
    Plate(#[from] crate::plate::Error),
}

#[cfg(test)]
mod tests;
