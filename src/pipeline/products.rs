//! Files a run writes. Every file is written to a temporary name in the same folder and renamed,
//! so an interrupted run never leaves a half-written product and finished ones stay intact.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::PipelineError;

fn write_err(path: &Path, source: std::io::Error) -> PipelineError {
    PipelineError::Write {
        path: path.to_path_buf(),
        source,
    }
}

fn temp_name(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    }
    let tmp = temp_name(path);
    let r = std::fs::write(&tmp, bytes)
        .map_err(|e| write_err(&tmp, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| write_err(path, e)));
    if r.is_err() {
        // A full disk leaves no half-written temporary behind.
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// Writes serialisable rows as CSV with a header row, atomically. With no rows, `header` is
/// written alone so the file's columns are always known.
pub fn write_csv<T: Serialize>(
    path: &Path,
    header: &[&str],
    rows: &[T],
) -> Result<(), PipelineError> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    let io = |e: csv::Error| write_err(path, std::io::Error::other(e.to_string()));
    w.write_record(header).map_err(io)?;
    for r in rows {
        w.serialize(r).map_err(io)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| write_err(path, std::io::Error::other(e.to_string())))?;
    write_atomic(path, &bytes)
}

/// Reads a CSV written by `write_csv` (or by hand) into rows of `T`.
pub fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, PipelineError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| PipelineError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    r.deserialize()
        .enumerate()
        .map(|(k, row)| {
            row.map_err(|e| PipelineError::Parse {
                path: path.to_path_buf(),
                message: format!("row {}: {e}", k + 2),
            })
        })
        .collect()
}
