//! What a simulation writes: FITS frames (through `crate::image`) and `truth.csv`.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::Error;
use crate::image::{Card, Image, write_image};

/// One row of `truth.csv`: the true centre of a star on a frame (FITS convention, first pixel
/// centre at 1.0, 1.0), its flux, G, and the image-motion displacement included in (x, y).
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    pub frame: String,
    pub source_id: i64,
    pub x: f64,
    pub y: f64,
    /// ADU in the exposure (for a truncated profile, inside R_s).
    pub flux: f64,
    pub g: Option<f64>,
    /// Image motion along the pixel axes (mas), already included in x and y.
    pub dx_motion_mas: f64,
    pub dy_motion_mas: f64,
    pub profile_id: u32,
    /// True sky position at the frame's epoch (degrees), before image motion; None on the
    /// paper sets, which have no sky.
    pub ra_dec_deg: Option<(f64, f64)>,
}

/// Writes `truth.csv`. Coordinates with 9 decimals (1e-9 px), so the truth is exact for any
/// centering test.
pub fn write_truth(path: &Path, rows: &[TruthRow]) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "frame,source_id,x,y,flux,g,dx_motion_mas,dy_motion_mas,profile_id,ra,dec"
    )
    .map_err(io)?;
    for r in rows {
        let g = r.g.map_or(String::new(), |g| format!("{g:.6}"));
        let (ra, dec) = r
            .ra_dec_deg
            .map_or((String::new(), String::new()), |(a, d)| {
                (format!("{a:.12}"), format!("{d:.12}"))
            });
        writeln!(
            w,
            "{},{},{:.9},{:.9},{:.6},{},{:.4},{:.4},{},{},{}",
            r.frame,
            r.source_id,
            r.x,
            r.y,
            r.flux,
            g,
            r.dx_motion_mas,
            r.dy_motion_mas,
            r.profile_id,
            ra,
            dec
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Writes one float32 frame with its header cards.
pub fn write_frame(path: &Path, image: &Image, cards: &[Card]) -> Result<(), Error> {
    write_image(path, image, cards).map_err(|e| Error::Write {
        path: path.to_path_buf(),
        source: e.into(),
    })
}

/// The frame paths in order and all their truth rows, from each frame's (path, rows).
pub fn paths_and_rows(results: Vec<(PathBuf, Vec<TruthRow>)>) -> (Vec<PathBuf>, Vec<TruthRow>) {
    let mut paths = Vec::with_capacity(results.len());
    let mut rows = Vec::new();
    for (p, r) in results {
        paths.push(p);
        rows.extend(r);
    }
    (paths, rows)
}
