//! `--resume` (docs/products.md#the-output-folder): each finished frame leaves a checkpoint,
//! `frames/<frame>/frame.done.toml`, written after all its other products, that names the input
//! it was made from (by content) and holds what its tables do not (epoch, log lines, what failed
//! alone). A resumed run takes such a frame's rows back from its own tables, exactly as written:
//! CSV floats are written shortest-exact, so the run's products are byte-identical to those of an
//! uninterrupted run.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::frames::FrameInput;
use super::job::FrameResult;
use super::log::FrameLog;
use super::{PipelineError, products};

/// The checkpoint's name in `frames/<frame>/`.
pub(super) const CHECKPOINT: &str = "frame.done.toml";

#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct Checkpoint {
    /// SHA-256 of the frame file (none for loaded centres), the run's other inputs and the name.
    input: String,
    /// Rows of the frame's centers.csv, astrometry.csv and plates.csv, checked on reading.
    rows: [usize; 3],
    epoch_jyear: Option<f64>,
    failed_alone: Vec<String>,
    lines: Vec<String>,
    warnings: Vec<String>,
    /// Method `auto`'s advice on the frame (the run's advice.csv row).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    advice: Option<super::advise::Row>,
}

/// What a frame's products are made from: its file's content (none for loaded centres), the
/// run's `key` and the frame's name. None where the file cannot be read: the frame then fails
/// as it would have, and no checkpoint is written.
pub fn fingerprint(frame: &FrameInput, key: &str) -> Option<String> {
    let mut h = Sha256::new();
    if !frame.path.as_os_str().is_empty() {
        h.update(&std::fs::read(&frame.path).ok()?);
    }
    h.update(key.as_bytes());
    h.update(frame.name.as_bytes());
    Some(hex(&h.finalize()))
}

/// What every frame's products depend on besides its own file and the resolved pipeline: the
/// program's version and the content of the catalogue and centroid tables.
pub fn run_key(files: &[std::path::PathBuf]) -> Result<String, PipelineError> {
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    for p in files {
        let bytes = std::fs::read(p).map_err(|source| PipelineError::Read {
            path: p.clone(),
            source,
        })?;
        h.update(&bytes);
    }
    Ok(hex(&h.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Records that `frame` is finished; its tables are already written.
pub fn save(
    parts_dir: &Path,
    frame: &FrameInput,
    input: String,
    result: &FrameResult,
    log: &FrameLog,
) -> Result<(), PipelineError> {
    let dir = parts_dir.join(&frame.name);
    // The tables reach the disk before the checkpoint that vouches for them.
    for name in ["centers.csv", "astrometry.csv", "plates.csv"] {
        if let Ok(f) = std::fs::File::open(dir.join(name)) {
            f.sync_all().map_err(|source| PipelineError::Write {
                path: dir.join(name),
                source,
            })?;
        }
    }
    let c = Checkpoint {
        input,
        rows: [
            result.centers.len(),
            result.astrometry.len(),
            result.plates.len(),
        ],
        epoch_jyear: result.epoch_jyear,
        failed_alone: result.failed_alone.clone(),
        lines: log.lines.clone(),
        warnings: log.warnings.clone(),
        advice: result.advice.clone(),
    };
    let path = dir.join(CHECKPOINT);
    let text = toml::to_string(&c).map_err(|e| PipelineError::Invalid {
        path: path.clone(),
        message: e.to_string(),
    })?;
    products::write_atomic(&path, text.as_bytes())
}

/// The finished frame's rows and log, when its checkpoint is there, made from `input`, and its
/// tables hold the rows it counts; None otherwise (the frame is then reduced again).
pub fn load(parts_dir: &Path, frame: &FrameInput, input: &str) -> Option<(FrameResult, FrameLog)> {
    use super::rows::{AstrometryRow, CenterRow, PlateRow};
    let dir = parts_dir.join(&frame.name);
    let text = std::fs::read_to_string(dir.join(CHECKPOINT)).ok()?;
    let c = toml::from_str::<Checkpoint>(&text).ok()?;
    if c.input != input {
        return None;
    }
    fn table<T: serde::de::DeserializeOwned>(dir: &Path, name: &str, n: usize) -> Option<Vec<T>> {
        let path = dir.join(name);
        let rows = match path.is_file() {
            true => products::read_csv::<T>(&path).ok()?,
            false => Vec::new(),
        };
        (rows.len() == n).then_some(rows)
    }
    let result = FrameResult {
        centers: table::<CenterRow>(&dir, "centers.csv", c.rows[0])?,
        astrometry: table::<AstrometryRow>(&dir, "astrometry.csv", c.rows[1])?,
        plates: table::<PlateRow>(&dir, "plates.csv", c.rows[2])?,
        epoch_jyear: c.epoch_jyear,
        failed_alone: c.failed_alone,
        advice: c.advice,
    };
    let log = FrameLog {
        lines: c.lines,
        warnings: c.warnings,
    };
    Some((result, log))
}
