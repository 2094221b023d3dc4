//! The format-independent part of reading: which columns hold what, units, nulls, epochs and filters.
//!
//! Each format reader finds the header (names, declared units, declared epoch), calls [`Layout::resolve`],
//! and then hands every row's cells for the resolved columns to [`Builder::push`].

use std::path::{Path, PathBuf};

use super::params::{ColumnMap, DataRelease, NoPmPolicy, Params};
use super::{CatalogStar, Correlations, Error, Syntax};

/// The whole file as text, for the text formats; an I/O error names the file.
pub(crate) fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The quantities the reader extracts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Field {
    SourceId,
    Ra,
    Dec,
    RaError,
    DecError,
    Pmra,
    Pmdec,
    Parallax,
    GMag,
    RefEpoch,
    ParamsSolved,
    Ruwe,
    PmraError,
    PmdecError,
    RaDecCorr,
    RaPmraCorr,
    RaPmdecCorr,
    DecPmraCorr,
    DecPmdecCorr,
    PmraPmdecCorr,
}

pub(crate) const FIELDS: [Field; 20] = [
    Field::SourceId,
    Field::Ra,
    Field::Dec,
    Field::RaError,
    Field::DecError,
    Field::Pmra,
    Field::Pmdec,
    Field::Parallax,
    Field::GMag,
    Field::RefEpoch,
    Field::ParamsSolved,
    Field::Ruwe,
    Field::PmraError,
    Field::PmdecError,
    Field::RaDecCorr,
    Field::RaPmraCorr,
    Field::RaPmdecCorr,
    Field::DecPmraCorr,
    Field::DecPmdecCorr,
    Field::PmraPmdecCorr,
];
pub(crate) const N_FIELDS: usize = FIELDS.len();

impl Field {
    pub(crate) fn index(self) -> usize {
        self as usize
    }

    fn key(self) -> &'static str {
        match self {
            Field::SourceId => "source_id",
            Field::Ra => "ra",
            Field::Dec => "dec",
            Field::RaError => "ra_error",
            Field::DecError => "dec_error",
            Field::Pmra => "pmra",
            Field::Pmdec => "pmdec",
            Field::Parallax => "parallax",
            Field::GMag => "g_mag",
            Field::RefEpoch => "ref_epoch",
            Field::ParamsSolved => "params_solved",
            Field::Ruwe => "ruwe",
            Field::PmraError => "pmra_error",
            Field::PmdecError => "pmdec_error",
            Field::RaDecCorr => "ra_dec_corr",
            Field::RaPmraCorr => "ra_pmra_corr",
            Field::RaPmdecCorr => "ra_pmdec_corr",
            Field::DecPmraCorr => "dec_pmra_corr",
            Field::DecPmdecCorr => "dec_pmdec_corr",
            Field::PmraPmdecCorr => "pmra_pmdec_corr",
        }
    }

    /// Built-in column names, tried in order, case-insensitively: Gaia archive names (all releases),
    /// then VizieR / RefCat2-style names.
    fn candidates(self) -> &'static [&'static str] {
        match self {
            Field::SourceId => &["source_id", "source", "objid", "id"],
            Field::Ra => &["ra", "ra_icrs"],
            Field::Dec => &["dec", "de_icrs", "dec_icrs"],
            Field::RaError => &["ra_error", "e_ra_icrs", "e_ra"],
            Field::DecError => &["dec_error", "e_de_icrs", "e_dec_icrs", "e_dec"],
            Field::Pmra => &["pmra"],
            Field::Pmdec => &["pmdec", "pmde"],
            Field::Parallax => &["parallax", "plx"],
            Field::GMag => &["phot_g_mean_mag", "=Gmag", "=GMAG", "=Gaia"],
            Field::RefEpoch => &["ref_epoch", "epoch"],
            Field::ParamsSolved => &["astrometric_params_solved", "solved"],
            Field::Ruwe => &["ruwe"],
            Field::PmraError => &["pmra_error", "e_pmra", "dpmra"],
            Field::PmdecError => &["pmdec_error", "e_pmde", "e_pmdec", "dpmdec"],
            Field::RaDecCorr => &["ra_dec_corr", "radecor"],
            Field::RaPmraCorr => &["ra_pmra_corr", "rapmracor"],
            Field::RaPmdecCorr => &["ra_pmdec_corr", "rapmdecor"],
            Field::DecPmraCorr => &["dec_pmra_corr", "depmracor"],
            Field::DecPmdecCorr => &["dec_pmdec_corr", "depmdecor"],
            Field::PmraPmdecCorr => &["pmra_pmdec_corr", "pmrapmdecor"],
        }
    }

    fn mapped(self, map: &ColumnMap) -> Option<&str> {
        let v = match self {
            Field::SourceId => &map.source_id,
            Field::Ra => &map.ra,
            Field::Dec => &map.dec,
            Field::RaError => &map.ra_error,
            Field::DecError => &map.dec_error,
            Field::Pmra => &map.pmra,
            Field::Pmdec => &map.pmdec,
            Field::Parallax => &map.parallax,
            Field::GMag => &map.g_mag,
            Field::RefEpoch => &map.ref_epoch,
            Field::ParamsSolved => &map.params_solved,
            Field::Ruwe => &map.ruwe,
            Field::PmraError => &map.pmra_error,
            Field::PmdecError => &map.pmdec_error,
            Field::RaDecCorr => &map.ra_dec_corr,
            Field::RaPmraCorr => &map.ra_pmra_corr,
            Field::RaPmdecCorr => &map.ra_pmdec_corr,
            Field::DecPmraCorr => &map.dec_pmra_corr,
            Field::DecPmdecCorr => &map.dec_pmdec_corr,
            Field::PmraPmdecCorr => &map.pmra_pmdec_corr,
        };
        v.as_deref()
    }

    fn required(self) -> bool {
        matches!(self, Field::SourceId | Field::Ra | Field::Dec)
    }

    /// The canonical unit and the factor that converts a declared unit into it.
    fn unit_scale(self, unit: &str) -> Result<f64, &'static str> {
        let u: String = unit
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect::<String>()
            .to_ascii_lowercase();
        if u.is_empty() {
            return Ok(1.0);
        }
        let angle = |expected: &'static str, base_mas: f64| -> Result<f64, &'static str> {
            let mas = match u.as_str() {
                "deg" | "degree" | "degrees" => 3.6e6,
                "arcsec" | "\"" => 1e3,
                "mas" => 1.0,
                "rad" => 180.0 / std::f64::consts::PI * 3.6e6,
                _ => return Err(expected),
            };
            Ok(mas / base_mas)
        };
        match self {
            Field::Ra | Field::Dec => angle("deg", 3.6e6),
            Field::RaError | Field::DecError | Field::Parallax => angle("mas", 1.0),
            Field::Pmra | Field::Pmdec | Field::PmraError | Field::PmdecError => match u.as_str() {
                "mas/yr" | "mas/a" | "mas/year" | "mas.yr**-1" | "mas.a**-1" | "mas.yr-1"
                | "mas.a-1" | "mas/y" | "masyr-1" | "mas*yr**-1" => Ok(1.0),
                "arcsec/yr" | "arcsec/a" | "arcsec.yr**-1" => Ok(1e3),
                _ => Err("mas/yr"),
            },
            Field::GMag => match u.as_str() {
                "mag" | "'mag'" => Ok(1.0),
                _ => Err("mag"),
            },
            Field::RefEpoch => match u.as_str() {
                "yr" | "a" | "year" | "julianyear" | "jyear" => Ok(1.0),
                _ => Err("yr"),
            },
            // Dimensionless; archive tools sometimes write odd unit strings for them.
            Field::SourceId
            | Field::ParamsSolved
            | Field::Ruwe
            | Field::RaDecCorr
            | Field::RaPmraCorr
            | Field::RaPmdecCorr
            | Field::DecPmraCorr
            | Field::DecPmdecCorr
            | Field::PmraPmdecCorr => Ok(1.0),
        }
    }
}

/// A column's declared storage type, where the format declares one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum Kind {
    #[default]
    Unknown,
    Integer,
    Float,
    Text,
    Bool,
    /// Several values per row (FITS repeat > 1, VOTable arraysize on a number).
    Array,
}

impl Kind {
    pub(crate) fn from_ecsv(datatype: &str) -> Kind {
        let t = datatype.trim();
        if t.starts_with("int") || t.starts_with("uint") {
            Kind::Integer
        } else if t.starts_with("float") {
            Kind::Float
        } else if t == "string" {
            Kind::Text
        } else if t == "bool" {
            Kind::Bool
        } else {
            Kind::Unknown
        }
    }
}

/// A column as the header declares it.
#[derive(Debug, Clone, Default)]
pub(crate) struct ColumnInfo {
    pub name: String,
    pub unit: Option<String>,
    pub kind: Kind,
}

/// Which file column holds each field, and the unit factor to apply.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub column: [Option<usize>; N_FIELDS],
    scale: [f64; N_FIELDS],
    names: [String; N_FIELDS],
}

impl Layout {
    pub(crate) fn resolve(
        path: &Path,
        columns: &[ColumnInfo],
        map: &ColumnMap,
    ) -> Result<Layout, Error> {
        let mut column = [None; N_FIELDS];
        let mut scale = [1.0; N_FIELDS];
        let mut names: [String; N_FIELDS] = Default::default();
        // An exact match wins; otherwise a unique case-insensitive one. A candidate written "=Name" must
        // match exactly (Gmag is Gaia G in VizieR tables, gmag is often Pan-STARRS g).
        let find = |name: &str| -> Option<usize> {
            let (name, exact_only) = match name.strip_prefix('=') {
                Some(n) => (n, true),
                None => (name.trim(), false),
            };
            if let Some(i) = columns.iter().position(|c| c.name.trim() == name) {
                return Some(i);
            }
            if exact_only {
                return None;
            }
            let mut ci = columns
                .iter()
                .enumerate()
                .filter(|(_, c)| c.name.trim().eq_ignore_ascii_case(name));
            match (ci.next(), ci.next()) {
                (Some((i, _)), None) => Some(i),
                _ => None,
            }
        };
        for f in FIELDS {
            let found = match f.mapped(map) {
                Some(name) => match find(name) {
                    Some(i) => Some(i),
                    None => {
                        return Err(Error::MissingColumn {
                            path: path.to_path_buf(),
                            field: f.key(),
                            looked_for: format!("'{name}' (from the column mapping)"),
                        });
                    }
                },
                None => f.candidates().iter().find_map(|c| find(c)),
            };
            match found {
                Some(i) => {
                    check_kind(path, f, &columns[i])?;
                    if let Some(unit) = &columns[i].unit {
                        scale[f.index()] = f.unit_scale(unit).map_err(|expected| Error::Unit {
                            path: path.to_path_buf(),
                            column: columns[i].name.clone(),
                            unit: unit.clone(),
                            expected,
                        })?;
                    }
                    names[f.index()] = columns[i].name.trim().to_string();
                    column[f.index()] = Some(i);
                }
                None if f.required() => {
                    return Err(Error::MissingColumn {
                        path: path.to_path_buf(),
                        field: f.key(),
                        looked_for: f
                            .candidates()
                            .iter()
                            .map(|c| format!("'{c}'"))
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
                None => {}
            }
        }
        if column[Field::Pmra.index()].is_some() != column[Field::Pmdec.index()].is_some() {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: "the file has only one of the two proper-motion columns".into(),
            });
        }
        Ok(Layout {
            column,
            scale,
            names,
        })
    }
}

/// A source_id declared as floating point has lost digits; numbers declared as text or booleans are a
/// wrong mapping.
fn check_kind(path: &Path, f: Field, c: &ColumnInfo) -> Result<(), Error> {
    let problem = match (f, c.kind) {
        (_, Kind::Array) => Some("holds several values per row"),
        (_, Kind::Bool) => Some("is boolean"),
        (Field::SourceId, Kind::Float) => {
            Some("is floating point, which cannot hold a 64-bit source_id exactly")
        }
        (Field::SourceId, _) => None,
        (_, Kind::Text) => Some("is declared as text"),
        _ => None,
    };
    match problem {
        Some(p) => Err(Error::Format {
            path: path.to_path_buf(),
            message: format!("column '{}' (read as {}) {p}", c.name.trim(), f.key()),
        }),
        None => Ok(()),
    }
}

/// One cell as a reader hands it over.
// Float and Int come from the binary formats (FITS, VOTable BINARY2), added next.
#[allow(dead_code)]
#[derive(Debug, Clone, Copy)]
pub(crate) enum Cell<'a> {
    Null,
    Text(&'a str),
    Float(f64),
    Int(i64),
}

/// True for the null spellings of text formats: empty, NaN, "null", "--" (astropy's masked value).
fn is_null_text(s: &str) -> bool {
    let t = s.trim();
    t.is_empty()
        || t.eq_ignore_ascii_case("nan")
        || t.eq_ignore_ascii_case("null")
        || t.eq_ignore_ascii_case("none")
        || t == "--"
}

impl Cell<'_> {
    fn as_f64(&self) -> Result<Option<f64>, Syntax> {
        match *self {
            Cell::Null => Ok(None),
            Cell::Float(v) => Ok(if v.is_finite() { Some(v) } else { None }),
            Cell::Int(v) => Ok(Some(v as f64)),
            Cell::Text(s) if is_null_text(s) => Ok(None),
            Cell::Text(s) => match s.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                Ok(_) => Ok(None),
                Err(_) => Err(Syntax::new(format!("'{s}' is not a number"))),
            },
        }
    }

    fn as_i64(&self) -> Result<Option<i64>, Syntax> {
        match *self {
            Cell::Null => Ok(None),
            Cell::Int(v) => Ok(Some(v)),
            Cell::Float(v) if !v.is_finite() => Ok(None),
            // Exactly representable integers only: a source_id stored as a double has lost digits.
            Cell::Float(v) if v.fract() == 0.0 && v.abs() < 9.007_199_254_740_992e15 => {
                Ok(Some(v as i64))
            }
            Cell::Float(v) => Err(Syntax::new(format!("{v} is not an exact integer"))),
            Cell::Text(s) if is_null_text(s) => Ok(None),
            Cell::Text(s) => s
                .trim()
                .parse::<i64>()
                .map(Some)
                .map_err(|_| Syntax::new(format!("'{s}' is not an integer"))),
        }
    }
}

/// Counts of what the filters removed, for the run log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ReadStats {
    pub rows: usize,
    pub kept: usize,
    pub dropped_magnitude: usize,
    pub dropped_solution: usize,
    pub dropped_ruwe: usize,
    pub dropped_no_pm: usize,
    pub kept_no_pm: usize,
}

impl ReadStats {
    /// What the selection left out, as " (of 120 rows: 8 without a 5/6-parameter solution)";
    /// empty when every row was kept.
    pub fn dropped(&self) -> String {
        let parts: Vec<String> = [
            (self.dropped_magnitude, "outside the magnitude range"),
            (self.dropped_solution, "without a 5/6-parameter solution"),
            (self.dropped_ruwe, "above ruwe_max"),
            (self.dropped_no_pm, "without proper motion"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, why)| format!("{n} {why}"))
        .collect();
        match parts.is_empty() {
            true => String::new(),
            false => format!(" (of {} rows: {} left out)", self.rows, parts.join(", ")),
        }
    }
}

/// What a format reader hands its rows to: the catalogue's stars, or any other table read through
/// the same readers (a centroid table). `columns` sees the header's declarations and says which
/// file column fills each of the sink's slots (None: not in the file); `push` then gets each row's
/// cells in slot order. `declared_epoch` gives the epoch the file declares for the positions in
/// a given column (VOTable's COOSYS; None in the other formats).
pub(crate) trait RowSink {
    fn columns(
        &mut self,
        path: &Path,
        columns: &[ColumnInfo],
        declared_epoch: &dyn Fn(Option<usize>) -> Option<f64>,
    ) -> Result<Vec<Option<usize>>, Error>;
    /// One row; `at` says where it is in the file, for messages.
    fn push(&mut self, cells: &[Cell<'_>], at: &dyn Fn() -> String) -> Result<(), Error>;
}

/// The catalogue's sink: the column mapping, units, epochs and filters of `params`.
pub(crate) struct StarSink<'p> {
    params: &'p Params,
    builder: Option<Builder<'p>>,
}

impl<'p> StarSink<'p> {
    pub(crate) fn new(params: &'p Params) -> Self {
        StarSink {
            params,
            builder: None,
        }
    }
    /// The stars and counts; None if the reader never reached a header.
    pub(crate) fn finish(self) -> Option<(Vec<CatalogStar>, ReadStats)> {
        self.builder.map(|b| (b.stars, b.stats))
    }
}

impl RowSink for StarSink<'_> {
    fn columns(
        &mut self,
        path: &Path,
        columns: &[ColumnInfo],
        declared_epoch: &dyn Fn(Option<usize>) -> Option<f64>,
    ) -> Result<Vec<Option<usize>>, Error> {
        let layout = Layout::resolve(path, columns, &self.params.columns)?;
        let declared = declared_epoch(layout.column[Field::Ra.index()]);
        let epoch = fallback_epoch(path, self.params, declared, infer_release(columns))?;
        let slots = layout.column.to_vec();
        self.builder = Some(Builder::new(path, self.params, layout, epoch));
        Ok(slots)
    }

    fn push(&mut self, cells: &[Cell<'_>], at: &dyn Fn() -> String) -> Result<(), Error> {
        let b = self.builder.as_mut().expect("columns() comes first");
        let cells: &[Cell<'_>; N_FIELDS] = cells.try_into().expect("one cell a field");
        b.push(cells, at)
    }
}

/// Turns rows of cells into filtered [`CatalogStar`]s.
pub(crate) struct Builder<'p> {
    path: PathBuf,
    params: &'p Params,
    layout: Layout,
    fallback_epoch: Option<f64>,
    pub stars: Vec<CatalogStar>,
    pub stats: ReadStats,
}

/// The epoch for rows without their own, from the parameters and what the file says.
///
/// `declared` is the file's own statement (VOTable COOSYS epoch or RELEASE parameter); `inferred` is a
/// release recognised from columns that exist only in EDR3/DR3. A parameter that contradicts either is an
/// error rather than a silent choice.
pub(crate) fn fallback_epoch(
    path: &Path,
    params: &Params,
    declared: Option<f64>,
    inferred: Option<DataRelease>,
) -> Result<Option<f64>, Error> {
    let hint = params
        .ref_epoch_jyear
        .or(params.data_release.map(DataRelease::ref_epoch_jyear));
    let inferred = inferred.map(DataRelease::ref_epoch_jyear);
    for (file, how) in [
        (declared, "declares"),
        (inferred, "has columns of Gaia EDR3/DR3, epoch"),
    ] {
        if let (Some(h), Some(d)) = (hint, file)
            && (h - d).abs() > 1e-9
        {
            return Err(Error::Params {
                path: path.to_path_buf(),
                message: format!("the parameters give epoch J{h} but the file {how} J{d}"),
            });
        }
    }
    Ok(hint.or(declared).or(inferred))
}

/// A release recognised from columns that exist only in Gaia EDR3/DR3 `gaia_source` (all at J2016.0).
///
/// `ruwe` alone is not used: DR2 users often join it from `gaiadr2.ruwe`.
pub(crate) fn infer_release(columns: &[ColumnInfo]) -> Option<DataRelease> {
    const EDR3_ON: [&str; 6] = [
        "nu_eff_used_in_astrometry",
        "pseudocolour",
        "ipd_frac_multi_peak",
        "has_xp_continuous",
        "teff_gspphot",
        "non_single_star",
    ];
    columns
        .iter()
        .any(|c| {
            EDR3_ON
                .iter()
                .any(|n| c.name.trim().eq_ignore_ascii_case(n))
        })
        .then_some(DataRelease::Edr3)
}

impl<'p> Builder<'p> {
    pub(crate) fn new(
        path: &Path,
        params: &'p Params,
        layout: Layout,
        fallback_epoch: Option<f64>,
    ) -> Self {
        Builder {
            path: path.to_path_buf(),
            params,
            layout,
            fallback_epoch,
            stars: Vec::new(),
            stats: ReadStats::default(),
        }
    }

    /// Reads one row. `at` describes where the row is in the file, for error messages.
    pub(crate) fn push(
        &mut self,
        cells: &[Cell<'_>; N_FIELDS],
        at: &dyn Fn() -> String,
    ) -> Result<(), Error> {
        self.stats.rows += 1;
        let f64_of = |f: Field| -> Result<Option<f64>, Error> {
            match self.layout.column[f.index()] {
                None => Ok(None),
                Some(_) => cells[f.index()]
                    .as_f64()
                    .map(|v| v.map(|x| x * self.layout.scale[f.index()]))
                    .map_err(|e| self.value_error(f, at(), e.0)),
            }
        };
        let source_id = cells[Field::SourceId.index()]
            .as_i64()
            .map_err(|e| self.value_error(Field::SourceId, at(), e.0))?
            .ok_or_else(|| self.value_error(Field::SourceId, at(), "null source_id".into()))?;
        let ra_deg = f64_of(Field::Ra)?
            .ok_or_else(|| self.value_error(Field::Ra, at(), "null position".into()))?;
        let dec_deg = f64_of(Field::Dec)?
            .ok_or_else(|| self.value_error(Field::Dec, at(), "null position".into()))?;
        if !(-90.0..=90.0).contains(&dec_deg) {
            return Err(self.value_error(Field::Dec, at(), format!("{dec_deg} outside [-90, 90]")));
        }
        let pmra = f64_of(Field::Pmra)?;
        let pmdec = f64_of(Field::Pmdec)?;
        let (pmra, pmdec) = match (pmra, pmdec) {
            (Some(a), Some(b)) => (Some(a), Some(b)),
            _ => (None, None),
        };
        let params_solved = f64_of(Field::ParamsSolved)?;
        let n_params = params_solved.map(|v| (v as u32).count_ones() as u8);
        let ref_epoch = match f64_of(Field::RefEpoch)? {
            Some(e) => e,
            None => self.fallback_epoch.ok_or_else(|| Error::NoEpoch {
                path: self.path.clone(),
                at: at(),
            })?,
        };
        // A correlation coefficient outside [-1, 1] would make the covariance of
        // `CatalogStar::position_covariance_mas2` meaningless (negative variances).
        let corr_of = |f: Field| -> Result<Option<f64>, Error> {
            match f64_of(f)? {
                Some(r) if !(-1.0..=1.0).contains(&r) => {
                    Err(self.value_error(f, at(), format!("correlation {r} outside [-1, 1]")))
                }
                r => Ok(r),
            }
        };
        let star = CatalogStar {
            source_id,
            ra_deg: ra_deg.rem_euclid(360.0),
            dec_deg,
            ra_error_mas: f64_of(Field::RaError)?,
            dec_error_mas: f64_of(Field::DecError)?,
            pmra_mas_yr: pmra,
            pmdec_mas_yr: pmdec,
            pmra_error_mas_yr: f64_of(Field::PmraError)?,
            pmdec_error_mas_yr: f64_of(Field::PmdecError)?,
            corr: Correlations {
                ra_dec: corr_of(Field::RaDecCorr)?,
                ra_pmra: corr_of(Field::RaPmraCorr)?,
                ra_pmdec: corr_of(Field::RaPmdecCorr)?,
                dec_pmra: corr_of(Field::DecPmraCorr)?,
                dec_pmdec: corr_of(Field::DecPmdecCorr)?,
                pmra_pmdec: corr_of(Field::PmraPmdecCorr)?,
            },
            parallax_mas: f64_of(Field::Parallax)?,
            g_mag: f64_of(Field::GMag)?,
            ref_epoch_jyear: ref_epoch,
            n_params,
            ruwe: f64_of(Field::Ruwe)?,
        };
        self.filter_and_keep(star);
        Ok(())
    }

    fn filter_and_keep(&mut self, star: CatalogStar) {
        let p = self.params;
        if !super::g_in_window(star.g_mag, p.g_min, p.g_max) {
            self.stats.dropped_magnitude += 1;
            return;
        }
        if p.five_or_six_param_only {
            let ok = match star.n_params {
                Some(n) => n == 5 || n == 6,
                None => !star.no_pm(),
            };
            if !ok {
                self.stats.dropped_solution += 1;
                return;
            }
        }
        if let (Some(max), Some(r)) = (p.ruwe_max, star.ruwe)
            && r >= max
        {
            self.stats.dropped_ruwe += 1;
            return;
        }
        if star.no_pm() {
            match p.no_pm {
                NoPmPolicy::Drop => {
                    self.stats.dropped_no_pm += 1;
                    return;
                }
                NoPmPolicy::Keep => self.stats.kept_no_pm += 1,
            }
        }
        self.stats.kept += 1;
        self.stars.push(star);
    }

    fn value_error(&self, f: Field, at: String, message: String) -> Error {
        Error::Value {
            path: self.path.clone(),
            at,
            column: self.layout.names[f.index()].clone(),
            message,
        }
    }
}
