//! The `load_centers` stage: centroids measured elsewhere, one CSV row per star per frame, in
//! place of `detect` + `center`, with an optional per-frame table of pointings and epochs.
//!
//! An input of its own, beside FITS frames (`image`): it neither matches nor centres, it hands
//! already measured stars to the same astrometry as the frames' own centres.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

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
    #[error("load_centers: key `path` is required (the centroid CSV)")]
    NoPath,
    #[error("load_centers: path: no such file {}", path.display())]
    NoFile { path: PathBuf },
    #[error("load_centers: cannot read {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("load_centers: {path}")]
    Csv { path: PathBuf, source: csv::Error },
    #[error("load_centers: {path}: no column `{column}` (key `{key}`); the header has: {header}")]
    MissingColumn {
        path: PathBuf,
        column: String,
        key: String,
        header: String,
    },
    #[error("load_centers: {path} line {line}: column `{column}`: cannot read `{value}` as {what}")]
    BadValue {
        path: PathBuf,
        line: u64,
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
    let mut rdr = open(&path)?;
    let header = headers(&mut rdr, &path)?;
    let c = &params.columns;
    let col = |name: &str, key: &str| column(&header, name, key, &path);
    let i_frame = col(&c.frame, "columns.frame")?;
    let i_x = col(&c.x, "columns.x")?;
    let i_y = col(&c.y, "columns.y")?;
    let i_flux = col(&c.flux, "columns.flux")?;
    let i_mag = c
        .mag
        .as_deref()
        .map(|m| col(m, "columns.mag"))
        .transpose()?;
    let i_flags = c
        .flags
        .as_deref()
        .map(|m| col(m, "columns.flags"))
        .transpose()?;

    let mut frames: Vec<LoadedFrame> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let (mut max_x, mut max_y) = (0.0f64, 0.0f64);
    for rec in rdr.records() {
        let rec = rec.map_err(|source| Error::Csv {
            path: path.clone(),
            source,
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        let field = |i: usize| rec.get(i).unwrap_or("").trim();
        let num = |i: usize, name: &str| -> Result<f64, Error> {
            let v = field(i);
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| Error::BadValue {
                    path: path.clone(),
                    line,
                    column: name.to_string(),
                    value: v.to_string(),
                    what: "a finite number",
                })
        };
        let name = field(i_frame).to_string();
        // A coordinate beyond any detector is a broken row, which would otherwise make the
        // inferred frame that large and every frame miss the catalogue ("no overlap").
        let coordinate = |i: usize, name: &str| -> Result<f64, Error> {
            let v = num(i, name)?;
            if v.abs() > MAX_COORDINATE_PX {
                return Err(Error::BadValue {
                    path: path.clone(),
                    line,
                    column: name.to_string(),
                    value: field(i).to_string(),
                    what: "a pixel coordinate within +-100000 px (no detector is larger)",
                });
            }
            Ok(v - params.pixel_origin)
        };
        let x = coordinate(i_x, &c.x)?;
        let y = coordinate(i_y, &c.y)?;
        let flux = num(i_flux, &c.flux)?;
        let mag = match (i_mag, &c.mag) {
            (Some(i), Some(n)) if !field(i).is_empty() => Some(num(i, n)?),
            _ => None,
        };
        let flags = match (i_flags, &c.flags) {
            (Some(i), Some(n)) if !field(i).is_empty() => {
                let v = field(i);
                v.parse::<u32>().map_err(|_| Error::BadValue {
                    path: path.clone(),
                    line,
                    column: n.clone(),
                    value: v.to_string(),
                    what: "an unsigned integer",
                })?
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
        read_frame_table(
            &base_dir.join(fp),
            &params.frame_columns,
            &path,
            &mut frames,
        )?;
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
    fc: &FrameColumns,
    centers_path: &Path,
    frames: &mut [LoadedFrame],
) -> Result<(), Error> {
    let mut rdr = open(fpath)?;
    let header = headers(&mut rdr, fpath)?;
    let col = |name: &str, key: &str| column(&header, name, key, fpath);
    let i_frame = col(&fc.frame, "frame_columns.frame")?;
    let i_ra = col(&fc.ra, "frame_columns.ra")?;
    let i_dec = col(&fc.dec, "frame_columns.dec")?;
    let i_epoch = fc
        .epoch
        .as_deref()
        .map(|e| col(e, "frame_columns.epoch"))
        .transpose()?;
    let mut table: HashMap<String, (f64, f64, Option<f64>)> = HashMap::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|source| Error::Csv {
            path: fpath.to_path_buf(),
            source,
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        let field = |i: usize| rec.get(i).unwrap_or("").trim();
        let bad = |i: usize, column: &str, what: &'static str| Error::BadValue {
            path: fpath.to_path_buf(),
            line,
            column: column.to_string(),
            value: field(i).to_string(),
            what,
        };
        let ra = field(i_ra)
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(i_ra, &fc.ra, "degrees"))?;
        let dec = field(i_dec)
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && v.abs() <= 90.0)
            .ok_or_else(|| bad(i_dec, &fc.dec, "degrees in [-90, 90]"))?;
        let epoch = match (i_epoch, &fc.epoch) {
            (Some(i), Some(n)) if !field(i).is_empty() => Some(
                parse_epoch(field(i))
                    .ok()
                    .and_then(EpochText::julian_year_tt)
                    .ok_or_else(|| bad(i, n, "an epoch (ISO 8601 UTC, Julian year or JD)"))?,
            ),
            _ => None,
        };
        table.insert(field(i_frame).to_string(), (ra, dec, epoch));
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

fn open(path: &Path) -> Result<csv::Reader<std::fs::File>, Error> {
    let f = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(csv::ReaderBuilder::new().flexible(false).from_reader(f))
}

fn headers(rdr: &mut csv::Reader<std::fs::File>, path: &Path) -> Result<Vec<String>, Error> {
    Ok(rdr
        .headers()
        .map_err(|source| Error::Csv {
            path: path.to_path_buf(),
            source,
        })?
        .iter()
        .map(|h| h.trim().to_string())
        .collect())
}

fn column(header: &[String], name: &str, key: &str, path: &Path) -> Result<usize, Error> {
    header
        .iter()
        .position(|h| h.eq_ignore_ascii_case(name))
        .ok_or_else(|| Error::MissingColumn {
            path: path.to_path_buf(),
            column: name.to_string(),
            key: key.to_string(),
            header: header.join(","),
        })
}

#[cfg(test)]
mod tests;
