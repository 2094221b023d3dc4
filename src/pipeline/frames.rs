//! The run's frame list: `[input] frames` globs expanded relative to the pipeline file, sorted,
//! each frame named by its file name (the `frame` column of every product), or, where two
//! frames share a file name, by as much of their paths as tells them apart.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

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
/// twice is kept once; files inside the output folder `out` (the products of an earlier run,
/// e.g. its `*.wcs.fits`) are never frames. Returns the frames and how many files were left out
/// for lying in `out`.
pub fn expand(file: &PipelineFile, out: &Path) -> Result<(Vec<FrameInput>, usize), PipelineError> {
    let out = out.canonicalize().ok();
    let inside_out = |p: &Path| match (&out, p.canonicalize()) {
        (Some(o), Ok(p)) => p.starts_with(o),
        _ => false,
    };
    let mut left_out = 0;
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
        let n_matched = matches.len();
        let matches: Vec<PathBuf> = matches.into_iter().filter(|p| !inside_out(p)).collect();
        left_out += n_matched - matches.len();
        if matches.is_empty() {
            let why = if n_matched > 0 {
                format!(" outside the output folder ({n_matched} inside it)")
            } else {
                String::new()
            };
            return Err(invalid(format!(
                "[input] frames: {pattern:?} matches no file{why} ({text})"
            )));
        }
        paths.extend(matches);
    }
    Ok((from_paths(paths), left_out))
}

/// Frames from a list of paths (e.g. what `simulate` wrote).
pub fn from_paths(mut paths: Vec<PathBuf>) -> Vec<FrameInput> {
    paths.sort();
    paths.dedup();
    let names = unique_names(&paths);
    paths
        .into_iter()
        .zip(names)
        .enumerate()
        .map(|(index, (path, name))| FrameInput { index, name, path })
        .collect()
}

/// Each path's file name; where several share one, the fewest trailing components (joined by
/// `/`) that differ between all of them, so that per-frame products never replace each other.
fn unique_names(paths: &[PathBuf]) -> Vec<String> {
    let parts: Vec<Vec<String>> = paths
        .iter()
        .map(|p| {
            p.components()
                .rev()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect()
        })
        .collect();
    let suffix = |k: usize, n: usize| -> String {
        let p = &parts[k];
        let mut v: Vec<&str> = p.iter().take(n.min(p.len())).map(String::as_str).collect();
        v.reverse();
        v.join("/")
    };
    let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
    for k in 0..paths.len() {
        by_name.entry(suffix(k, 1)).or_default().push(k);
    }
    let mut names: Vec<String> = (0..paths.len()).map(|k| suffix(k, 1)).collect();
    for group in by_name.values().filter(|g| g.len() > 1) {
        let longest = group.iter().map(|&k| parts[k].len()).max().unwrap_or(1);
        // Distinct (deduplicated) paths differ somewhere, so some depth tells them apart.
        let depth = (2..=longest)
            .find(|&n| {
                let mut seen: Vec<String> = group.iter().map(|&k| suffix(k, n)).collect();
                seen.sort();
                seen.dedup();
                seen.len() == group.len()
            })
            .unwrap_or(longest);
        for &k in group {
            names[k] = suffix(k, depth);
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_that_share_a_file_name_are_named_by_their_folders() {
        let frames = from_paths(
            [
                "/data/n1/f001.fits",
                "/data/n2/f001.fits",
                "/data/n2/f002.fits",
                "/data/x/n1/f003.fits",
                "/other/x/n1/f003.fits",
            ]
            .iter()
            .map(PathBuf::from)
            .collect(),
        );
        let names: Vec<&str> = frames.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "n1/f001.fits",
                "n2/f001.fits",
                "f002.fits",
                "data/x/n1/f003.fits",
                "other/x/n1/f003.fits",
            ]
        );
    }
}
