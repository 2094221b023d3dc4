//! The `load_centers` stage: centroids measured elsewhere, one table row per star per frame, in
//! place of `detect` + `center`, with an optional per-frame table of pointings and epochs.
//!
//! An input of its own, beside FITS frames (`image`): it neither matches nor centres, it hands
//! already measured stars to the same astrometry as the frames' own centres.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::catalog::Format;
use crate::catalog::table::{Cell, ColumnInfo, RowSink};
use crate::center::Center;
use crate::image::time::{EpochText, parse_epoch};

/// Column names of the centroid table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CenterColumns {
    pub frame: String,
    pub x: String,
    pub y: String,
    pub flux: String,
    pub mag: Option<String>,
    /// Integer flag bits (crate::flags); non-zero rows are kept but carry their flags.
    pub flags: Option<String>,
}

impl Default for CenterColumns {
    fn default() -> Self {
        CenterColumns {
            frame: "frame".into(),
            x: "x".into(),
            y: "y".into(),
            flux: "flux".into(),
            mag: None,
            flags: None,
        }
    }
}

/// Column names of the per-frame table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrameColumns {
    pub frame: String,
    /// Pointing (frame centre estimate), degrees.
    pub ra: String,
    pub dec: String,
    /// Observation time: ISO 8601 UTC, a Julian year (1800-2100) or a JD (> 2400000).
    pub epoch: Option<String>,
}

impl Default for FrameColumns {
    fn default() -> Self {
        FrameColumns {
            frame: "frame".into(),
            ra: "ra".into(),
            dec: "dec".into(),
            epoch: None,
        }
    }
}

/// Parameters of the `load_centers` stage. Paths are relative to the pipeline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub path: PathBuf,
    pub columns: CenterColumns,
    pub frames_path: Option<PathBuf>,
    pub frame_columns: FrameColumns,
    /// Format of the centroid table: auto (by extension, then content), csv, ecsv, fits, votable.
    pub format: Format,
    /// Format of the frame table.
    pub frames_format: Format,
    /// Pixel coordinate of the first pixel's centre in the file: 1 (FITS, default) or 0.
    pub pixel_origin: f64,
    /// Frame size in pixels; when absent, the largest coordinate of any star, rounded up.
    pub width_px: Option<f64>,
    pub height_px: Option<f64>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            path: PathBuf::new(),
            columns: CenterColumns::default(),
            frames_path: None,
            frame_columns: FrameColumns::default(),
            format: Format::Auto,
            frames_format: Format::Auto,
            pixel_origin: 1.0,
            width_px: None,
            height_px: None,
        }
    }
}

/// One star of a frame, 0-based pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadedStar {
    pub x: f64,
    pub y: f64,
    pub flux: f64,
    pub mag: Option<f64>,
    pub flags: u32,
}

/// One frame: its name (the `frame` column's value), stars in file order, and what the frame
/// table says about it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedFrame {
    pub name: String,
    pub stars: Vec<LoadedStar>,
    pub ra_deg: Option<f64>,
    pub dec_deg: Option<f64>,
    pub epoch_jyear: Option<f64>,
}

impl LoadedFrame {
    /// The stars as detections: what ranks them for the match, and where an unusable centre
    /// falls back to.
    pub fn detections(&self) -> Vec<crate::crossmatch::Detection> {
        self.stars
            .iter()
            .map(|s| crate::crossmatch::Detection {
                x: s.x,
                y: s.y,
                flux: s.flux,
            })
            .collect()
    }

    /// The stars as centres (star id = row order within the frame): only position, flux and
    /// flags are known.
    pub fn centers(&self) -> Vec<Center> {
        self.stars
            .iter()
            .enumerate()
            .map(|(id, s)| Center {
                x: s.x,
                y: s.y,
                flux: s.flux,
                ..Center::unmeasured(id, s.flags)
            })
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct LoadedCenters {
    /// In order of first appearance in the centroid table.
    pub frames: Vec<LoadedFrame>,
    pub width_px: f64,
    pub height_px: f64,
}

/// The largest pixel coordinate a centroid table may hold (px): no detector is 10^5 px wide.
const MAX_COORDINATE_PX: f64 = 1e5;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("load_centers: key `path` is required (the centroid table)")]
    NoPath,
    #[error("load_centers: path: no such file {}", path.display())]
    NoFile { path: PathBuf },
    #[error("load_centers: cannot read {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The reader's own complaint: a broken row or header, an unreadable format.
    #[error("load_centers: {path}: {message}")]
    Table { path: PathBuf, message: String },
    #[error("load_centers: {path}: no column `{column}` (key `{key}`); the header has: {header}")]
    MissingColumn {
        path: PathBuf,
        column: String,
        key: String,
        header: String,
    },
    #[error("load_centers: {path} {at}: column `{column}`: cannot read `{value}` as {what}")]
    BadValue {
        path: PathBuf,
        /// Where the row is, as the reader says it ("line 3 (data row 2)", "HDU 1, row 2").
        at: String,
        column: String,
        value: String,
        what: &'static str,
    },
    #[error("load_centers: {path}: no rows")]
    Empty { path: PathBuf },
    #[error("load_centers: frame `{frame}` of {path} is not in the frame table {frames_path}")]
    FrameNotInTable {
        frame: String,
        path: PathBuf,
        frames_path: PathBuf,
    },
    #[error("load_centers: invalid parameter {0}")]
    BadParam(String),
}

/// Reads the centroid table (and frame table) of `params`, resolving relative paths against `base_dir`.
pub fn run(params: &Params, base_dir: &Path) -> Result<LoadedCenters, Error> {
    if params.path.as_os_str().is_empty() {
        return Err(Error::NoPath);
    }
    if !(params.pixel_origin == 0.0 || params.pixel_origin == 1.0) {
        return Err(Error::BadParam(format!(
            "pixel_origin = {} (must be 0 or 1)",
            params.pixel_origin
        )));
    }
    let path = base_dir.join(&params.path);
    let c = &params.columns;
    let mut wanted = vec![
        (c.frame.as_str(), "columns.frame"),
        (c.x.as_str(), "columns.x"),
        (c.y.as_str(), "columns.y"),
        (c.flux.as_str(), "columns.flux"),
    ];
    let i_mag = c.mag.as_deref().map(|m| {
        wanted.push((m, "columns.mag"));
        wanted.len() - 1
    });
    let i_flags = c.flags.as_deref().map(|f| {
        wanted.push((f, "columns.flags"));
        wanted.len() - 1
    });
    let rows = read_table(&path, params.format, &wanted)?;

    let mut frames: Vec<LoadedFrame> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let (mut max_x, mut max_y) = (0.0f64, 0.0f64);
    for row in &rows {
        let bad = |k: usize, what: &'static str| row.bad(&path, wanted[k].0, k, what);
        let num = |k: usize| row.number(k).ok_or_else(|| bad(k, "a finite number"));
        // A coordinate beyond any detector is a broken row, which would otherwise make the
        // inferred frame that large and every frame miss the catalogue ("no overlap").
        let coordinate = |k: usize| -> Result<f64, Error> {
            let v = num(k)?;
            if v.abs() > MAX_COORDINATE_PX {
                return Err(bad(
                    k,
                    "a pixel coordinate within +-100000 px (no detector is larger)",
                ));
            }
            Ok(v - params.pixel_origin)
        };
        let name = row.text(0);
        let x = coordinate(1)?;
        let y = coordinate(2)?;
        let flux = num(3)?;
        let mag = match i_mag {
            Some(k) if !row.is_null(k) => Some(num(k)?),
            _ => None,
        };
        let flags = match i_flags {
            Some(k) if !row.is_null(k) => {
                row.number(k)
                    .filter(|v| v.fract() == 0.0 && (0.0..=u32::MAX as f64).contains(v))
                    .ok_or_else(|| bad(k, "an unsigned integer"))? as u32
            }
            _ => 0,
        };
        max_x = max_x.max(x);
        max_y = max_y.max(y);
        let k = *by_name.entry(name.clone()).or_insert_with(|| {
            frames.push(LoadedFrame {
                name,
                stars: Vec::new(),
                ra_deg: None,
                dec_deg: None,
                epoch_jyear: None,
            });
            frames.len() - 1
        });
        frames[k].stars.push(LoadedStar {
            x,
            y,
            flux,
            mag,
            flags,
        });
    }
    if frames.is_empty() {
        return Err(Error::Empty { path });
    }
    if let Some(fp) = &params.frames_path {
        read_frame_table(&base_dir.join(fp), params, &path, &mut frames)?;
    }
    // The largest 0-based coordinate lies inside the last pixel, which ends at coordinate + 0.5.
    let width_px = params.width_px.unwrap_or((max_x + 0.5).ceil());
    let height_px = params.height_px.unwrap_or((max_y + 0.5).ceil());
    Ok(LoadedCenters {
        frames,
        width_px,
        height_px,
    })
}

fn read_frame_table(
    fpath: &Path,
    params: &Params,
    centers_path: &Path,
    frames: &mut [LoadedFrame],
) -> Result<(), Error> {
    let fc = &params.frame_columns;
    let mut wanted = vec![
        (fc.frame.as_str(), "frame_columns.frame"),
        (fc.ra.as_str(), "frame_columns.ra"),
        (fc.dec.as_str(), "frame_columns.dec"),
    ];
    if let Some(e) = fc.epoch.as_deref() {
        wanted.push((e, "frame_columns.epoch"));
    }
    let rows = read_table(fpath, params.frames_format, &wanted)?;
    let mut table: HashMap<String, (f64, f64, Option<f64>)> = HashMap::new();
    for row in &rows {
        let bad = |k: usize, what: &'static str| row.bad(fpath, wanted[k].0, k, what);
        let ra = row.number(1).ok_or_else(|| bad(1, "degrees"))?;
        let dec = row
            .number(2)
            .filter(|v| v.abs() <= 90.0)
            .ok_or_else(|| bad(2, "degrees in [-90, 90]"))?;
        let epoch = match wanted.len() {
            4 if !row.is_null(3) => Some(
                parse_epoch(&row.text(3))
                    .ok()
                    .and_then(EpochText::julian_year_tt)
                    .ok_or_else(|| bad(3, "an epoch (ISO 8601 UTC, Julian year or JD)"))?,
            ),
            _ => None,
        };
        table.insert(row.text(0), (ra, dec, epoch));
    }
    for f in frames.iter_mut() {
        let Some(&(ra, dec, epoch)) = table.get(&f.name) else {
            return Err(Error::FrameNotInTable {
                frame: f.name.clone(),
                path: centers_path.to_path_buf(),
                frames_path: fpath.to_path_buf(),
            });
        };
        f.ra_deg = Some(ra);
        f.dec_deg = Some(dec);
        f.epoch_jyear = epoch;
    }
    Ok(())
}

/// One cell as read, owned: the readers lend theirs only for the row.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Null,
    Text(String),
    Float(f64),
    Int(i64),
}

/// One row of the wanted columns, with where it stands in the file.
struct Row {
    at: String,
    cells: Vec<Value>,
}

impl Row {
    fn is_null(&self, k: usize) -> bool {
        match &self.cells[k] {
            Value::Null => true,
            Value::Text(t) => t.is_empty(),
            _ => false,
        }
    }
    /// The cell as text; an integral float (a frame number in a FITS double column) without
    /// its ".0", so that it names the same frame as in a text table.
    fn text(&self, k: usize) -> String {
        match &self.cells[k] {
            Value::Null => String::new(),
            Value::Text(t) => t.clone(),
            Value::Int(v) => v.to_string(),
            Value::Float(v) if v.fract() == 0.0 && v.abs() < 9e15 => (*v as i64).to_string(),
            Value::Float(v) => v.to_string(),
        }
    }
    /// The cell as a finite number.
    fn number(&self, k: usize) -> Option<f64> {
        match &self.cells[k] {
            Value::Null => None,
            Value::Text(t) => t.parse::<f64>().ok(),
            Value::Float(v) => Some(*v),
            Value::Int(v) => Some(*v as f64),
        }
        .filter(|v| v.is_finite())
    }
    fn bad(&self, path: &Path, column: &str, k: usize, what: &'static str) -> Error {
        Error::BadValue {
            path: path.to_path_buf(),
            at: self.at.clone(),
            column: column.to_string(),
            value: self.text(k),
            what,
        }
    }
}

/// Collects the wanted columns (name, key), found by case-insensitive name.
struct Collect<'a> {
    wanted: &'a [(&'a str, &'static str)],
    missing: Option<Error>,
    rows: Vec<Row>,
}

impl RowSink for Collect<'_> {
    fn columns(
        &mut self,
        path: &Path,
        columns: &[ColumnInfo],
        _: &dyn Fn(Option<usize>) -> Option<f64>,
    ) -> Result<Vec<Option<usize>>, crate::catalog::Error> {
        let mut slots = Vec::with_capacity(self.wanted.len());
        for &(name, key) in self.wanted {
            let i = columns
                .iter()
                .position(|c| c.name.trim().eq_ignore_ascii_case(name.trim()));
            if i.is_none() {
                let header: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
                let e = Error::MissingColumn {
                    path: path.to_path_buf(),
                    column: name.to_string(),
                    key: key.to_string(),
                    header: header.join(","),
                };
                let message = e.to_string();
                self.missing = Some(e);
                return Err(crate::catalog::Error::Format {
                    path: path.to_path_buf(),
                    message,
                });
            }
            slots.push(i);
        }
        Ok(slots)
    }

    fn push(
        &mut self,
        cells: &[Cell<'_>],
        at: &dyn Fn() -> String,
    ) -> Result<(), crate::catalog::Error> {
        let cells = cells
            .iter()
            .map(|c| match c {
                Cell::Null => Value::Null,
                Cell::Text(t) => Value::Text(t.trim().to_string()),
                Cell::Float(v) => Value::Float(*v),
                Cell::Int(v) => Value::Int(*v),
            })
            .collect();
        self.rows.push(Row { at: at(), cells });
        Ok(())
    }
}

/// The wanted columns of every row of the table at `path`, through the catalogue's readers
/// (CSV, ECSV, FITS, VOTable).
fn read_table(
    path: &Path,
    format: Format,
    wanted: &[(&str, &'static str)],
) -> Result<Vec<Row>, Error> {
    let mut sink = Collect {
        wanted,
        missing: None,
        rows: Vec::new(),
    };
    match crate::catalog::read_rows(path, format, None, &mut sink) {
        Ok(()) => Ok(sink.rows),
        Err(_) if sink.missing.is_some() => Err(sink.missing.take().expect("just seen")),
        Err(crate::catalog::Error::Io { path, source }) => Err(Error::Io { path, source }),
        Err(
            crate::catalog::Error::Row { path, at, message }
            | crate::catalog::Error::Value {
                path, at, message, ..
            },
        ) => Err(Error::Table {
            path,
            message: format!("{at}: {message}"),
        }),
        Err(crate::catalog::Error::Format { path, message }) => Err(Error::Table { path, message }),
        Err(e) => Err(Error::Table {
            path: path.to_path_buf(),
            message: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests;
