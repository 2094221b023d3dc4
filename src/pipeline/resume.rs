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

const CHECKPOINT: &str = "frame.done.toml";

#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct Checkpoint {
    /// SHA-256 of the frame file (or, for loaded centres, of the centroid tables) and the name.
    input: String,
    epoch_jyear: Option<f64>,
    failed_alone: Vec<String>,
    lines: Vec<String>,
    warnings: Vec<String>,
}

/// What a frame's products are made from: its file's content, else `source` (the centroid
/// tables' fingerprint), with the frame's name.
pub fn fingerprint(frame: &FrameInput, source: &str) -> Result<String, PipelineError> {
    let mut h = Sha256::new();
    if frame.path.as_os_str().is_empty() {
        h.update(source.as_bytes());
    } else {
        let bytes = std::fs::read(&frame.path).map_err(|source| PipelineError::Read {
            path: frame.path.clone(),
            source,
        })?;
        h.update(&bytes);
    }
    h.update(frame.name.as_bytes());
    Ok(hex(&h.finalize()))
}

/// The centroid tables' content, for the fingerprints of the frames loaded from them.
pub fn tables_fingerprint(paths: &[std::path::PathBuf]) -> Result<String, PipelineError> {
    let mut h = Sha256::new();
    for p in paths {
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
    let c = Checkpoint {
        input,
        epoch_jyear: result.epoch_jyear,
        failed_alone: result.failed_alone.clone(),
        lines: log.lines.clone(),
        warnings: log.warnings.clone(),
    };
    let path = parts_dir.join(&frame.name).join(CHECKPOINT);
    let text = toml::to_string(&c).map_err(|e| PipelineError::Invalid {
        path: path.clone(),
        message: e.to_string(),
    })?;
    products::write_atomic(&path, text.as_bytes())
}

/// The finished frame's rows and log, when its checkpoint is there and made from `input`.
pub fn load(
    parts_dir: &Path,
    frame: &FrameInput,
    input: &str,
) -> Result<Option<(FrameResult, FrameLog)>, PipelineError> {
    use super::rows::{AstrometryRow, CenterRow, PlateRow};
    let dir = parts_dir.join(&frame.name);
    let Ok(text) = std::fs::read_to_string(dir.join(CHECKPOINT)) else {
        return Ok(None);
    };
    let Ok(c) = toml::from_str::<Checkpoint>(&text) else {
        return Ok(None);
    };
    if c.input != input {
        return Ok(None);
    }
    let table = |name: &str| dir.join(name);
    let read_if = |name: &str| table(name).is_file();
    let mut result = FrameResult {
        epoch_jyear: c.epoch_jyear,
        failed_alone: c.failed_alone,
        ..Default::default()
    };
    if read_if("centers.csv") {
        result.centers = products::read_csv::<CenterRow>(&table("centers.csv"))?;
    }
    if read_if("plates.csv") {
        result.plates = products::read_csv::<PlateRow>(&table("plates.csv"))?;
        result.astrometry = products::read_csv::<AstrometryRow>(&table("astrometry.csv"))?;
    }
    let log = FrameLog {
        lines: c.lines,
        warnings: c.warnings,
    };
    Ok(Some((result, log)))
}
