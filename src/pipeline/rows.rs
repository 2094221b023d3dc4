//! Row types of the CSV products (docs/products.md names the required columns; the others are
//! extras). Pixel coordinates are FITS 1-based here and only here.

use serde::{Deserialize, Serialize};

use crate::center::Center;

/// Converts a 0-based coordinate to the FITS convention.
pub fn fits(v: f64) -> f64 {
    v + 1.0
}

/// `radec_source` values: the method's plate, the frame's header WCS, neither.
pub const RADEC_PLATE: &str = "plate";
pub const RADEC_WCS: &str = "wcs";
pub const RADEC_NONE: &str = "none";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CenterRow {
    pub frame: String,
    pub star: usize,
    pub method: String,
    pub x: f64,
    pub y: f64,
    pub flux: f64,
    pub background: f64,
    pub flags: u32,
    pub x_err: f64,
    pub y_err: f64,
    pub fwhm_px: f64,
    pub chi2_reduced: f64,
    pub snr: f64,
    pub crlb_px: f64,
    /// Measured position through the method's plate, else through the frame's header WCS (NaN
    /// with neither, or without a centre).
    pub ra: f64,
    pub dec: f64,
    /// Where `ra`, `dec` come from: `plate`, `wcs` or `none` (docs/products.md).
    pub radec_source: String,
    /// The method the position came from: `method` itself, or for `auto` the one its advice
    /// chose on this frame (docs/advise.md).
    pub chosen_method: String,
}

pub const CENTER_COLUMNS: &[&str] = &[
    "frame",
    "star",
    "method",
    "x",
    "y",
    "flux",
    "background",
    "flags",
    "x_err",
    "y_err",
    "fwhm_px",
    "chi2_reduced",
    "snr",
    "crlb_px",
    "ra",
    "dec",
    "radec_source",
    "chosen_method",
];

impl CenterRow {
    /// `method` is the centering method's name, or `loaded` for centres read by `load_centers`.
    pub fn new(frame: &str, method: &str, c: &Center) -> Self {
        CenterRow {
            frame: frame.to_string(),
            star: c.star,
            method: method.to_string(),
            x: fits(c.x),
            y: fits(c.y),
            flux: c.flux,
            background: c.background,
            flags: c.flags,
            x_err: c.x_err,
            y_err: c.y_err,
            fwhm_px: c.fwhm_px,
            chi2_reduced: c.chi2_reduced,
            snr: c.snr,
            crlb_px: c.crlb_px,
            ra: f64::NAN,
            dec: f64::NAN,
            radec_source: RADEC_NONE.to_string(),
            chosen_method: method.to_string(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AstrometryRow {
    pub frame: String,
    pub star: usize,
    pub method: String,
    pub source_id: i64,
    pub x: f64,
    pub y: f64,
    pub g: f64,
    pub ra: f64,
    pub dec: f64,
    pub dxi_mas: f64,
    pub deta_mas: f64,
    pub used: bool,
    pub mag_inst: f64,
    pub flags: u32,
    /// 1-sigma errors of the measured position on ra cos(dec) and dec (mas): centering through
    /// the plate, the plate's sigma_extra and its own covariance at the star.
    pub ra_err_mas: f64,
    pub dec_err_mas: f64,
}

pub const ASTROMETRY_COLUMNS: &[&str] = &[
    "frame",
    "star",
    "method",
    "source_id",
    "x",
    "y",
    "g",
    "ra",
    "dec",
    "dxi_mas",
    "deta_mas",
    "used",
    "mag_inst",
    "flags",
    "ra_err_mas",
    "dec_err_mas",
];

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlateRow {
    pub frame: String,
    pub method: String,
    pub order: u8,
    pub magnitude_term: bool,
    pub n_used: usize,
    pub n_rejected: usize,
    pub rms_xi_mas: f64,
    pub rms_eta_mas: f64,
    pub requested_order: u8,
    pub n_matched: usize,
    pub epoch_jyear: f64,
    pub tangent_ra: f64,
    pub tangent_dec: f64,
    /// How the matcher found the frame's orientation (hint, offset vote, pattern match).
    pub found: String,
    pub false_match_probability: f64,
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    pub parity: String,
    /// The fitted per-frame extra error (mas) and the final fit's reduced chi2.
    pub sigma_extra_mas: f64,
    pub chi2_reduced: f64,
    /// As in centers.csv: `method`, or the method `auto` chose on this frame.
    pub chosen_method: String,
}

pub const PLATE_COLUMNS: &[&str] = &[
    "frame",
    "method",
    "order",
    "magnitude_term",
    "n_used",
    "n_rejected",
    "rms_xi_mas",
    "rms_eta_mas",
    "requested_order",
    "n_matched",
    "epoch_jyear",
    "tangent_ra",
    "tangent_dec",
    "found",
    "false_match_probability",
    "scale_arcsec_per_px",
    "rotation_deg",
    "parity",
    "sigma_extra_mas",
    "chi2_reduced",
    "chosen_method",
];

/// A row of `premium.csv`. The columns after `std_mas` are optional on reading (NaN where a
/// table written by another tool or an older run lacks them), so `compare` reads any table that
/// has the interface's required columns.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PremiumRow {
    pub method: String,
    pub sep_lo_arcsec: f64,
    pub sep_hi_arcsec: f64,
    pub n_pairs: usize,
    pub std_mas: f64,
    #[serde(default = "nan")]
    pub mean_mas: f64,
    #[serde(default = "nan")]
    pub std_xi_mas: f64,
    #[serde(default = "nan")]
    pub std_eta_mas: f64,
    /// The bootstrap error of `std_mas` (added last: scripts reading by position keep working).
    #[serde(default = "nan")]
    pub std_err_mas: f64,
    /// The method of the paired difference (premium `reference`); empty on its own rows.
    #[serde(default)]
    pub vs_method: String,
    /// sqrt((sigma_vs^2 - sigma^2) / 2), signed: the per-star error this method removes.
    #[serde(default = "nan")]
    pub d_center_mas: f64,
    #[serde(default = "nan")]
    pub d_center_err_mas: f64,
    /// The difference in standard errors of its square.
    #[serde(default = "nan")]
    pub d_center_z: f64,
    /// Median std of the scalar form rho_obs - rho_cat.
    #[serde(default = "nan")]
    pub std_rho_mas: f64,
    /// Pair-frames left out as outliers of their pair's separation series.
    #[serde(default)]
    pub n_rejected: usize,
}

/// A row of `premium_curve.csv`: one method's fitted curve and its bootstrap errors.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurveRow {
    pub method: String,
    pub s_0_mas: f64,
    pub s_0_err_mas: f64,
    pub s_inf_mas: f64,
    pub s_inf_err_mas: f64,
    pub s0_arcsec: f64,
    pub s0_err_arcsec: f64,
    pub w_arcsec: f64,
    pub w_err_arcsec: f64,
    pub chi2: f64,
    pub n_bins: usize,
    /// Bootstrap replicates that gave a curve, of those drawn.
    pub replicates_fitted: usize,
    pub replicates: usize,
}

pub const CURVE_COLUMNS: &[&str] = &[
    "method",
    "s_0_mas",
    "s_0_err_mas",
    "s_inf_mas",
    "s_inf_err_mas",
    "s0_arcsec",
    "s0_err_arcsec",
    "w_arcsec",
    "w_err_arcsec",
    "chi2",
    "n_bins",
    "replicates_fitted",
    "replicates",
];

fn nan() -> f64 {
    f64::NAN
}

pub const PREMIUM_COLUMNS: &[&str] = &[
    "method",
    "sep_lo_arcsec",
    "sep_hi_arcsec",
    "n_pairs",
    "std_mas",
    "mean_mas",
    "std_xi_mas",
    "std_eta_mas",
    "std_err_mas",
    "vs_method",
    "d_center_mas",
    "d_center_err_mas",
    "d_center_z",
    "std_rho_mas",
    "n_rejected",
];

#[cfg(test)]
mod tests {
    use super::*;

    /// The header serde would write for one row.
    fn serde_header<T: Serialize>(row: &T) -> Vec<String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        text.lines()
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect()
    }

    #[test]
    fn column_lists_match_the_row_fields() {
        let c = CenterRow::new("f", "gauss", &Center::unmeasured(0, 0));
        assert_eq!(serde_header(&c), CENTER_COLUMNS);
        let a = AstrometryRow {
            frame: String::new(),
            star: 0,
            method: String::new(),
            source_id: 0,
            x: 0.0,
            y: 0.0,
            g: 0.0,
            ra: 0.0,
            dec: 0.0,
            dxi_mas: 0.0,
            deta_mas: 0.0,
            used: true,
            mag_inst: 0.0,
            flags: 0,
            ra_err_mas: 0.0,
            dec_err_mas: 0.0,
        };
        assert_eq!(serde_header(&a), ASTROMETRY_COLUMNS);
        let p = PlateRow {
            frame: String::new(),
            method: String::new(),
            order: 4,
            magnitude_term: false,
            n_used: 0,
            n_rejected: 0,
            rms_xi_mas: 0.0,
            rms_eta_mas: 0.0,
            requested_order: 4,
            n_matched: 0,
            epoch_jyear: 0.0,
            tangent_ra: 0.0,
            tangent_dec: 0.0,
            found: String::new(),
            false_match_probability: 0.0,
            scale_arcsec_per_px: 0.0,
            rotation_deg: 0.0,
            parity: String::new(),
            sigma_extra_mas: 0.0,
            chi2_reduced: 0.0,
            chosen_method: String::new(),
        };
        assert_eq!(serde_header(&p), PLATE_COLUMNS);
        let q = PremiumRow {
            method: String::new(),
            sep_lo_arcsec: 0.0,
            sep_hi_arcsec: 0.0,
            n_pairs: 0,
            std_mas: 0.0,
            mean_mas: 0.0,
            std_xi_mas: 0.0,
            std_eta_mas: 0.0,
            std_err_mas: 0.0,
            vs_method: String::new(),
            d_center_mas: 0.0,
            d_center_err_mas: 0.0,
            d_center_z: 0.0,
            std_rho_mas: 0.0,
            n_rejected: 0,
        };
        assert_eq!(serde_header(&q), PREMIUM_COLUMNS);
    }
}
