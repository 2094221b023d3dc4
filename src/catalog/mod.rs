//! The reference catalogue: readers for Gaia archive CSV, ECSV, FITS tables and VOTable, proper-motion
//! propagation to the observation epoch, the gnomonic projection and a 2-D k-d tree (docs/method/catalogue.md, docs/method/matching.md#k-d-tree-matching).
//!
//! ```no_run
//! use astroplate::catalog;
//! let cat = catalog::read("catalogs/m35_gaia_dr3.csv".as_ref(), &catalog::Params::default())?;
//! let plane = cat.project(92.225_f64.to_radians(), 24.333_f64.to_radians(), 2011.9);
//! # Ok::<(), catalog::Error>(())
//! ```
//!
//! Policy for sources without proper motion (documented in docs/catalog.md): with the defaults the
//! 5/6-parameter filter removes them (they are 2-parameter solutions). When that filter is off, `no_pm`
//! decides: `keep` (default) keeps them at the catalogue position, propagated with pm = 0, and
//! [`CatalogStar::no_pm`] reports them so the plate stage can down-weight or exclude them; `drop` removes them.

mod csv_reader;
mod ecsv;
mod error;
mod fits_table;
pub mod kdtree;
mod params;
pub mod projection;
pub mod propagate;
pub(crate) mod table;
mod votable;
mod write;
mod xml;

use std::path::{Path, PathBuf};

pub use error::Error;
pub(crate) use error::Syntax;
pub use kdtree::{KdTree, Neighbour};
pub use params::{ColumnMap, DataRelease, Format, NoPmPolicy, Params};
pub use table::ReadStats;
pub use write::{GAIA_CSV_COLUMNS, write_gaia_csv, write_gaia_lines};

/// The proper motion per axis assumed unknown for a star without one (mas/yr): the dispersion of
/// field stars' motions, a few mas/yr at the magnitudes of a reduction
/// (docs/method/catalogue.md#errors-at-the-epoch).
pub const UNKNOWN_PM_MAS_YR: f64 = 5.0;

/// One reference star as the catalogue gives it, at its own reference epoch.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CatalogStar {
    pub source_id: i64,
    /// ICRS right ascension at `ref_epoch_jyear`, degrees in [0, 360).
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Standard error of ra * cos(dec), mas. None where the file has no error columns.
    pub ra_error_mas: Option<f64>,
    pub dec_error_mas: Option<f64>,
    /// Proper motion in RA, including the cos(dec) factor, mas/yr.
    pub pmra_mas_yr: Option<f64>,
    pub pmdec_mas_yr: Option<f64>,
    /// Standard errors of the proper motion (pmra with cos dec), mas/yr. None where the file has
    /// no such columns (or the star no motion).
    pub pmra_error_mas_yr: Option<f64>,
    pub pmdec_error_mas_yr: Option<f64>,
    /// Correlations between the position and motion errors, where the file gives them.
    pub corr: Correlations,
    pub parallax_mas: Option<f64>,
    pub g_mag: Option<f64>,
    /// Reference epoch of the position, Julian year (Gaia: TCB).
    pub ref_epoch_jyear: f64,
    /// Number of astrometric parameters solved (2, 5 or 6), from `astrometric_params_solved`.
    pub n_params: Option<u8>,
    pub ruwe: Option<f64>,
}

/// Gaia's correlation coefficients between the errors of (ra*, dec, pmra, pmdec), each in
/// [-1, 1]; None where the file has no such column or the value is null (taken as 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Correlations {
    pub ra_dec: Option<f64>,
    pub ra_pmra: Option<f64>,
    pub ra_pmdec: Option<f64>,
    pub dec_pmra: Option<f64>,
    pub dec_pmdec: Option<f64>,
    pub pmra_pmdec: Option<f64>,
}

impl CatalogStar {
    /// A star known only by its position at `ref_epoch_jyear`: every optional column None.
    pub fn new(source_id: i64, ra_deg: f64, dec_deg: f64, ref_epoch_jyear: f64) -> Self {
        CatalogStar {
            source_id,
            ra_deg,
            dec_deg,
            ra_error_mas: None,
            dec_error_mas: None,
            pmra_mas_yr: None,
            pmdec_mas_yr: None,
            pmra_error_mas_yr: None,
            pmdec_error_mas_yr: None,
            corr: Correlations::default(),
            parallax_mas: None,
            g_mag: None,
            ref_epoch_jyear,
            n_params: None,
            ruwe: None,
        }
    }

    /// The covariance of the star's position error at the Julian epoch `jyear`, in mas^2, on
    /// the axes (ra cos dec, dec): [[C_aa, C_ad], [C_ad, C_dd]] (docs/method/catalogue.md#errors-at-the-epoch).
    ///
    /// With dt = jyear - ref_epoch, position p(t) = p0 + dt mu, so
    /// C(t) = C_pos + dt (C_pos,pm + C_pm,pos) + dt^2 C_pm, each block built from the standard
    /// errors and correlations (a missing correlation counts as 0, missing proper-motion errors
    /// leave the position's own error). None when the file gives no position errors.
    pub fn position_covariance_mas2(&self, jyear: f64) -> Option<[[f64; 2]; 2]> {
        let (sa, sd) = (self.ra_error_mas?, self.dec_error_mas?);
        let r = |v: Option<f64>| v.unwrap_or(0.0);
        let (spa, spd) = (r(self.pmra_error_mas_yr), r(self.pmdec_error_mas_yr));
        let c = &self.corr;
        let dt = jyear - self.ref_epoch_jyear;
        // C_pos,pm: rows (ra*, dec), columns (pmra, pmdec).
        let x = [
            [r(c.ra_pmra) * sa * spa, r(c.ra_pmdec) * sa * spd],
            [r(c.dec_pmra) * sd * spa, r(c.dec_pmdec) * sd * spd],
        ];
        // A star without a proper motion is propagated with pm = 0; its own motion is then an
        // error of |dt| times the motion of a typical field star on each axis.
        let unknown = if self.no_pm() {
            (dt * UNKNOWN_PM_MAS_YR).powi(2)
        } else {
            0.0
        };
        let aa = sa * sa + 2.0 * dt * x[0][0] + dt * dt * spa * spa + unknown;
        let dd = sd * sd + 2.0 * dt * x[1][1] + dt * dt * spd * spd + unknown;
        let ad = r(c.ra_dec) * sa * sd
            + dt * (x[0][1] + x[1][0])
            + dt * dt * r(c.pmra_pmdec) * spa * spd;
        Some([[aa, ad], [ad, dd]])
    }

    /// True when the star has no proper motion: it is propagated with pm = 0 and its position at any
    /// other epoch carries an unknown error of |dt| times its (unknown) motion.
    pub fn no_pm(&self) -> bool {
        self.pmra_mas_yr.is_none() || self.pmdec_mas_yr.is_none()
    }

    /// (ra_deg, dec_deg) at the Julian epoch `jyear`, by the rigorous propagation of docs/method/catalogue.md.
    pub fn at_epoch(&self, jyear: f64) -> (f64, f64) {
        match (self.pmra_mas_yr, self.pmdec_mas_yr) {
            (Some(pmra), Some(pmdec)) => propagate::propagate(
                self.ra_deg,
                self.dec_deg,
                pmra,
                pmdec,
                jyear - self.ref_epoch_jyear,
            ),
            _ => (self.ra_deg, self.dec_deg),
        }
    }
}

/// A catalogue read from one file, filtered as the parameters say.
#[derive(Debug, Clone)]
pub struct Catalog {
    pub stars: Vec<CatalogStar>,
    /// The reference epoch shared by all stars (Julian year); None if they differ or there are none.
    pub ref_epoch_jyear: Option<f64>,
    pub source: PathBuf,
    /// What the reader saw and what the filters removed.
    pub stats: ReadStats,
}

impl Catalog {
    fn new(stars: Vec<CatalogStar>, source: &Path, stats: ReadStats) -> Catalog {
        let first = stars.first().map(|s| s.ref_epoch_jyear);
        let ref_epoch_jyear = first.filter(|&e| stars.iter().all(|s| s.ref_epoch_jyear == e));
        Catalog {
            stars,
            ref_epoch_jyear,
            source: source.to_path_buf(),
            stats,
        }
    }

    /// Positions (ra_deg, dec_deg) of every star at the Julian epoch `jyear`, in `stars` order.
    pub fn at_epoch(&self, jyear: f64) -> Vec<(f64, f64)> {
        self.stars.iter().map(|s| s.at_epoch(jyear)).collect()
    }

    /// Standard coordinates (xi, eta) in radians about (a0, d0) (radians) at epoch `jyear`, in `stars`
    /// order. Stars 90 degrees or more from the tangent point get NaN.
    pub fn project(&self, a0_rad: f64, d0_rad: f64, jyear: f64) -> Vec<(f64, f64)> {
        self.stars
            .iter()
            .map(|s| {
                let (ra, dec) = s.at_epoch(jyear);
                projection::project(ra.to_radians(), dec.to_radians(), a0_rad, d0_rad)
                    .unwrap_or((f64::NAN, f64::NAN))
            })
            .collect()
    }
}

/// Whether a magnitude lies in [min, max] (either end None: open). Without limits every star
/// passes, one without G too; with a limit set a star without G fails. The catalogue's
/// `g_min`/`g_max` filter and the plate's reference-star window both use it.
pub fn g_in_window(g: Option<f64>, min: Option<f64>, max: Option<f64>) -> bool {
    if min.is_none() && max.is_none() {
        return true;
    }
    g.is_some_and(|g| min.is_none_or(|lo| g >= lo) && max.is_none_or(|hi| g <= hi))
}

/// The centre of a set of stars at their catalogue positions (normalised mean of the unit
/// vectors), degrees: the pointing for a frame that has none, when the catalogue was extracted
/// around the field. None for no stars.
pub fn centre_deg(stars: &[CatalogStar]) -> Option<(f64, f64)> {
    let mut v = [0.0; 3];
    for s in stars {
        let (a, d) = (s.ra_deg.to_radians(), s.dec_deg.to_radians());
        v[0] += d.cos() * a.cos();
        v[1] += d.cos() * a.sin();
        v[2] += d.sin();
    }
    let r = v[0].hypot(v[1]);
    if stars.is_empty() || (r == 0.0 && v[2] == 0.0) {
        return None;
    }
    Some((
        v[1].atan2(v[0]).to_degrees().rem_euclid(360.0),
        v[2].atan2(r).to_degrees(),
    ))
}

/// Reads a reference catalogue, detecting the format unless `params.format` names it.
pub fn read(path: &Path, params: &Params) -> Result<Catalog, Error> {
    check_params(path, params)?;
    let mut sink = table::StarSink::new(params);
    read_rows(path, params.format, params.fits_hdu, &mut sink)?;
    let (stars, stats) = sink.finish().ok_or_else(|| Error::Format {
        path: path.to_path_buf(),
        message: "no table header".into(),
    })?;
    refuse_duplicate_ids(path, &stars)?;
    if stars.is_empty() {
        let hint = match (stats.rows, stats.dropped_solution) {
            (0, _) => "the file has no data rows".to_string(),
            (_, 0) => format!("no star passes the selection{}", stats.dropped()),
            _ => format!(
                "no star passes the selection{}; five_or_six_param_only = false keeps stars \
                 without proper motion at their catalogue position",
                stats.dropped()
            ),
        };
        return Err(Error::Format {
            path: path.to_path_buf(),
            message: hint,
        });
    }
    Ok(Catalog::new(stars, path, stats))
}

/// Two stars with one `source_id` would be one star to the match and the pair statistics (the
/// premium pairs them by id): the file is refused with the first repeated id named.
fn refuse_duplicate_ids(path: &Path, stars: &[CatalogStar]) -> Result<(), Error> {
    let mut seen = std::collections::HashMap::with_capacity(stars.len());
    for (k, s) in stars.iter().enumerate() {
        if let Some(first) = seen.insert(s.source_id, k) {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: format!(
                    "source_id {} is given twice (stars {} and {} of those the selection kept): ids must be unique",
                    s.source_id,
                    first + 1,
                    k + 1
                ),
            });
        }
    }
    Ok(())
}

impl Catalog {
    /// Stars without a proper motion, which are used at their catalogue position with an assumed
    /// motion error ([`UNKNOWN_PM_MAS_YR`]): the run says how many.
    pub fn without_pm(&self) -> usize {
        self.stars.iter().filter(|s| s.no_pm()).count()
    }
}

fn check_params(path: &Path, p: &Params) -> Result<(), Error> {
    let bad = |message: String| {
        Err(Error::Params {
            path: path.to_path_buf(),
            message,
        })
    };
    if let (Some(lo), Some(hi)) = (p.g_min, p.g_max)
        && lo > hi
    {
        return bad(format!("g_min {lo} > g_max {hi}"));
    }
    if let Some(r) = p.ruwe_max
        && (r.is_nan() || r <= 0.0)
    {
        return bad(format!("ruwe_max must be positive, got {r}"));
    }
    if let Some(e) = p.ref_epoch_jyear
        && !(1900.0..=2100.0).contains(&e)
    {
        return bad(format!(
            "ref_epoch_jyear {e} is not a plausible Julian year"
        ));
    }
    Ok(())
}

/// By extension first (.csv, .ecsv, .fits/.fit/.fts/.fits.gz, .vot/.xml/.votable), then by content.
/// Reads any table in the formats catalogues come in (CSV, ECSV, FITS, VOTable; `Auto` decides
/// by extension, then content) into `sink`: the catalogue's readers serve the centroid tables too.
pub(crate) fn read_rows(
    path: &Path,
    format: Format,
    fits_hdu: Option<usize>,
    sink: &mut dyn table::RowSink,
) -> Result<(), Error> {
    let format = match format {
        Format::Auto => detect_format(path)?,
        f => f,
    };
    match format {
        Format::Csv | Format::Auto => csv_reader::read_csv(path, sink),
        Format::Ecsv => ecsv::read_ecsv(path, sink),
        Format::Fits => fits_table::read_fits(path, fits_hdu, sink),
        Format::Votable => votable::read_votable(path, sink),
    }
}

fn detect_format(path: &Path) -> Result<Format, Error> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let by_ext = [
        (".ecsv", Format::Ecsv),
        (".csv", Format::Csv),
        (".fits", Format::Fits),
        (".fit", Format::Fits),
        (".fts", Format::Fits),
        (".fits.gz", Format::Fits),
        (".vot", Format::Votable),
        (".votable", Format::Votable),
        (".xml", Format::Votable),
    ];
    if let Some((_, f)) = by_ext.iter().find(|(e, _)| name.ends_with(e)) {
        // An ECSV file is often saved as .csv: the header says which.
        if *f == Format::Csv && sniff(path)? == Some(Format::Ecsv) {
            return Ok(Format::Ecsv);
        }
        return Ok(*f);
    }
    Ok(sniff(path)?.unwrap_or(Format::Csv))
}

fn sniff(path: &Path) -> Result<Option<Format>, Error> {
    use std::io::Read;
    let mut head = [0u8; 512];
    let mut f = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let n = f.read(&mut head).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let head = &head[..n];
    let text = String::from_utf8_lossy(head);
    Ok(if head.starts_with(b"SIMPLE  =") {
        Some(Format::Fits)
    } else if text.trim_start().starts_with("# %ECSV") {
        Some(Format::Ecsv)
    } else if text.trim_start().starts_with("<?xml") || text.contains("<VOTABLE") {
        Some(Format::Votable)
    } else {
        None
    })
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_ecsv;
