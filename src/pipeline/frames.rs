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
/// twice is kept once; the products of an earlier run into the output folder `out` (anything
/// under its `frames/` and `sim/`) are never frames. Returns the frames and how many files were
/// left out as such products.
pub fn expand(file: &PipelineFile, out: &Path) -> Result<(Vec<FrameInput>, usize), PipelineError> {
    let out = out.canonicalize().ok();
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
        let matches: Vec<PathBuf> = matches
            .into_iter()
            .filter(|p| !is_product(p, out.as_deref()))
            .collect();
        left_out += n_matched - matches.len();
        if matches.is_empty() {
            let why = if n_matched > 0 {
                format!(" but products of an earlier run in the output folder ({n_matched})")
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

/// Each path's file name; where several share one (letter case aside, for file systems that
/// ignore it), the fewest trailing folder names (joined by `/`) that tell all of them apart, so
/// that per-frame products never replace each other. Only names enter: a root, `.` or `..`
/// would make the product folder leave `frames/`; paths that still cannot be told apart get
/// `~2`, `~3`, ...
fn unique_names(paths: &[PathBuf]) -> Vec<String> {
    let parts: Vec<Vec<String>> = paths
        .iter()
        .map(|p| {
            p.components()
                .rev()
                .filter_map(|c| match c {
                    std::path::Component::Normal(n) => Some(n.to_string_lossy().into_owned()),
                    _ => None,
                })
                .collect()
        })
        .collect();
    let suffix = |k: usize, n: usize| -> String {
        let mut v: Vec<&str> = parts[k].iter().take(n).map(String::as_str).collect();
        v.reverse();
        v.join("/")
    };
    let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
    for k in 0..paths.len() {
        by_name
            .entry(suffix(k, 1).to_lowercase())
            .or_default()
            .push(k);
    }
    let mut names: Vec<String> = (0..paths.len()).map(|k| suffix(k, 1)).collect();
    for group in by_name.values().filter(|g| g.len() > 1) {
        let longest = group.iter().map(|&k| parts[k].len()).max().unwrap_or(1);
        let distinct = |n: usize| {
            let mut seen: Vec<String> =
                group.iter().map(|&k| suffix(k, n).to_lowercase()).collect();
            seen.sort();
            seen.dedup();
            seen.len() == group.len()
        };
        match (2..=longest).find(|&n| distinct(n)) {
            Some(depth) => {
                for &k in group {
                    names[k] = suffix(k, depth);
                }
            }
            None => {
                for (i, &k) in group.iter().enumerate() {
                    names[k] = format!("{}~{}", suffix(k, longest), i + 1);
                }
            }
        }
    }
    names
}

/// Whether `path` is a product of an earlier run into `out`: anything under its `frames/` (plate
/// headers, ePSF tables) or `sim/` (simulated frames). Nothing else in `out` is left out, so
/// frames kept beside the output folder's products are still read.
fn is_product(path: &Path, out: Option<&Path>) -> bool {
    match (out, path.canonicalize()) {
        (Some(out), Ok(p)) => p.starts_with(out.join("frames")) || p.starts_with(out.join("sim")),
        _ => false,
    }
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
        // Names only (no root or `..`, which would lead the product folder out of frames/),
        // letter case ignored.
        let frames = from_paths(
            [
                "/f.fits",
                "/mnt/f.fits",
                "x/F.FITS",
                "y/f.fits",
                "../h.fits",
                "z/h.fits",
            ]
            .iter()
            .map(PathBuf::from)
            .collect(),
        );
        let mut names: Vec<&str> = frames.iter().map(|f| f.name.as_str()).collect();
        names.sort();
        assert_eq!(
            names,
            [
                "f.fits",
                "h.fits",
                "mnt/f.fits",
                "x/F.FITS",
                "y/f.fits",
                "z/h.fits"
            ]
        );
    }
}
