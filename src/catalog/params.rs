//! Reader parameters: format, column mapping, epoch hints, filters and the no-proper-motion policy.

use serde::{Deserialize, Serialize};

/// Input format; `auto` decides by extension, then by content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    #[default]
    Auto,
    /// Comma-separated with one header row (the Gaia archive's CSV).
    Csv,
    /// Enhanced CSV: a `# `-prefixed YAML header, then CSV.
    Ecsv,
    /// FITS binary table (first table HDU, or `fits_hdu`).
    Fits,
    /// IVOA VOTable, TABLEDATA or BINARY2/BINARY (base64).
    Votable,
}

/// Gaia data release, used only to supply the reference epoch when rows carry none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DataRelease {
    Dr2,
    Edr3,
    Dr3,
}

impl DataRelease {
    /// The release's reference epoch (Julian year, TCB): DR2 J2015.5, EDR3 and DR3 J2016.0.
    pub fn ref_epoch_jyear(self) -> f64 {
        match self {
            DataRelease::Dr2 => 2015.5,
            DataRelease::Edr3 | DataRelease::Dr3 => 2016.0,
        }
    }
}

/// What to do with sources that have no proper motion (null pmra or pmdec).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NoPmPolicy {
    /// Keep them at the catalogue position (pm taken as 0 when propagating); [`super::CatalogStar::no_pm`]
    /// is true so that the plate stage can down-weight or exclude them.
    #[default]
    Keep,
    /// Drop them at read time.
    Drop,
}

/// Column names to use instead of the built-in candidates. Each name is matched case-insensitively;
/// a name given here must exist in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ColumnMap {
    pub source_id: Option<String>,
    pub ra: Option<String>,
    pub dec: Option<String>,
    pub ra_error: Option<String>,
    pub dec_error: Option<String>,
    pub pmra: Option<String>,
    pub pmdec: Option<String>,
    pub parallax: Option<String>,
    pub g_mag: Option<String>,
    pub ref_epoch: Option<String>,
    /// Gaia's `astrometric_params_solved` bit mask (3, 31, 95).
    pub params_solved: Option<String>,
    pub ruwe: Option<String>,
    pub pmra_error: Option<String>,
    pub pmdec_error: Option<String>,
    /// Gaia's correlation coefficients between the astrometric parameters.
    pub ra_dec_corr: Option<String>,
    pub ra_pmra_corr: Option<String>,
    pub ra_pmdec_corr: Option<String>,
    pub dec_pmra_corr: Option<String>,
    pub dec_pmdec_corr: Option<String>,
    pub pmra_pmdec_corr: Option<String>,
}

/// Parameters of [`super::read`]. Defaults follow docs/method/catalogue.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub format: Format,
    /// FITS only: the HDU holding the table (0-based, as cfitsio counts; 1 = first extension). Default: the
    /// first binary or ASCII table.
    pub fits_hdu: Option<usize>,
    pub columns: ColumnMap,
    /// Release whose epoch applies to rows without a `ref_epoch` value.
    pub data_release: Option<DataRelease>,
    /// Epoch (Julian year) for rows without a `ref_epoch` value; overrides `data_release`.
    pub ref_epoch_jyear: Option<f64>,
    /// Keep only sources with G >= g_min (sources with null G are dropped when a range is set).
    pub g_min: Option<f64>,
    /// Keep only sources with G <= g_max.
    pub g_max: Option<f64>,
    /// Keep only 5- or 6-parameter solutions: `astrometric_params_solved` 31 or 95 where the column exists,
    /// otherwise a non-null proper motion. When true, sources without proper motion never reach `no_pm`.
    pub five_or_six_param_only: bool,
    /// Keep only sources with RUWE below this (docs/method/catalogue.md#gaia-selection suggests 1.4); null RUWE passes.
    pub ruwe_max: Option<f64>,
    pub no_pm: NoPmPolicy,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            format: Format::Auto,
            fits_hdu: None,
            columns: ColumnMap::default(),
            data_release: None,
            ref_epoch_jyear: None,
            g_min: None,
            g_max: None,
            five_or_six_param_only: true,
            ruwe_max: None,
            no_pm: NoPmPolicy::Keep,
        }
    }
}
