//! The run's frame list: `[input] frames` globs expanded relative to the pipeline file, sorted,
//! each frame named by its file name (the `frame` column of every product).

use std::path::PathBuf;

use super::{PipelineError, PipelineFile};

/// One input frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInput {
    /// Position in the run (sorted by path).
    pub index: usize,
    /// File name, as written in the `frame` column.
    pub name: String,
    pub path: PathBuf,
}

/// Expands `[input] frames`. A pattern that matches nothing is an error naming it; a frame listed
/// twice is kept once.
pub fn expand(file: &PipelineFile) -> Result<Vec<FrameInput>, PipelineError> {
    let mut paths = Vec::new();
    for pattern in &file.input.frames {
        let full = file.resolve(std::path::Path::new(pattern));
        let text = full.to_string_lossy().into_owned();
        let invalid = |message: String| PipelineError::Invalid {
            path: file.source.clone(),
            message,
        };
        let matches: Vec<PathBuf> = glob::glob(&text)
            .map_err(|e| invalid(format!("[input] frames: bad pattern {pattern:?}: {e}")))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect();
        if matches.is_empty() {
            return Err(invalid(format!(
                "[input] frames: {pattern:?} matches no file ({text})"
            )));
        }
        paths.extend(matches);
    }
    Ok(from_paths(paths))
}

/// Frames from a list of paths (e.g. what `simulate` wrote).
pub fn from_paths(mut paths: Vec<PathBuf>) -> Vec<FrameInput> {
    paths.sort();
    paths.dedup();
    paths
        .into_iter()
        .enumerate()
        .map(|(index, path)| FrameInput {
            index,
            name: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| path.display().to_string()),
            path,
        })
        .collect()
}
