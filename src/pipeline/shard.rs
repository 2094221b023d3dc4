//! Runs larger than one machine (docs/cluster.md): `run --shard K/N` reduces the K-th of N
//! contiguous blocks of the frame list and writes only the per-frame products, with a record of
//! the shard (`shard.toml`); `merge DIR...` gathers the shards' frames into one output folder
//! and computes the run-level products from them, as the unsharded run would have.
//!
//! A merge reduces no frame: each one is taken back from its shard's checkpoint (docs/products.md,
//! the `--resume` mechanism), which names the input it was made from, so a shard made from
//! other frames, another catalogue or another program is refused rather than mixed in.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::frames::FrameInput;
use super::log::FrameLog;
use super::{PipelineError, PipelineFile, products};

/// The shard's record in its output folder, written when its frames are done.
pub const SHARD_FILE: &str = "shard.toml";

/// The K-th (from 1) of N parts of a run's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?}: a shard is K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n) = (
            k.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl Shard {
    /// Its frames: a contiguous block, so that the shards' sizes differ by one at most and a
    /// shard's frames are neighbours in time (sorted by path, as the run orders them).
    pub fn take(&self, frames: &[FrameInput]) -> Vec<FrameInput> {
        let len = frames.len();
        frames[(self.k - 1) * len / self.n..self.k * len / self.n].to_vec()
    }
}

/// A frame that failed in its shard: what the merged run's log and report say of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failed {
    pub frame: String,
    pub error: String,
    pub lines: Vec<String>,
    pub warnings: Vec<String>,
}

impl Failed {
    pub fn new(frame: &str, error: &str, log: &FrameLog) -> Self {
        Failed {
            frame: frame.into(),
            error: error.into(),
            lines: log.lines.clone(),
            warnings: log.warnings.clone(),
        }
    }

    pub fn log(&self) -> FrameLog {
        FrameLog {
            lines: self.lines.clone(),
            warnings: self.warnings.clone(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Record {
    shard: usize,
    of: usize,
    /// The pipeline file, absolute, for the merge to read wherever it runs.
    pipeline: PathBuf,
    /// The pipeline file as the command named it, as the run's log and report name it.
    pipeline_as_given: PathBuf,
    frames: Vec<String>,
    failed: Vec<Failed>,
}

/// Writes `out/shard.toml` once the shard's frames are done.
pub fn record(
    out: &Path,
    file: &PipelineFile,
    shard: Shard,
    frames: &[FrameInput],
    failed: Vec<Failed>,
) -> Result<(), PipelineError> {
    let pipeline = file
        .source
        .canonicalize()
        .map_err(|source| PipelineError::Read {
            path: file.source.clone(),
            source,
        })?;
    let r = Record {
        shard: shard.k,
        of: shard.n,
        pipeline,
        pipeline_as_given: file.source.clone(),
        frames: frames.iter().map(|f| f.name.clone()).collect(),
        failed,
    };
    let path = out.join(SHARD_FILE);
    let text = toml::to_string(&r).map_err(|e| invalid(&path, e.to_string()))?;
    products::write_atomic(&path, text.as_bytes())
}

fn invalid(path: &Path, message: impl Into<String>) -> PipelineError {
    PipelineError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The finished shards of one run, read and checked against each other.
#[derive(Debug)]
pub struct Merge {
    /// By shard number.
    shards: Vec<(PathBuf, Record)>,
    /// Their `pipeline.resolved.toml`, the same for all.
    resolved: String,
}

impl Merge {
    /// Reads the shards in `dirs`: each must be finished, all of the same pipeline (file and
    /// resolved content) and split, and together every one of the N shards.
    pub fn read(dirs: &[PathBuf]) -> Result<Self, PipelineError> {
        let mut shards: Vec<(PathBuf, Record)> = Vec::new();
        for dir in dirs {
            let path = dir.join(SHARD_FILE);
            let text = std::fs::read_to_string(&path).map_err(|_| {
                invalid(
                    dir,
                    format!(
                        "merge: holds no finished shard (no {SHARD_FILE}): run its `astroplate run --shard K/N` to the end (`--resume` finishes an interrupted one)"
                    ),
                )
            })?;
            let r: Record = toml::from_str(&text)
                .map_err(|e| invalid(&path, format!("merge: {}", e.message())))?;
            shards.push((dir.clone(), r));
        }
        shards.sort_by_key(|(_, r)| r.shard);
        let (first_dir, first) = &shards[0];
        let resolved = |d: &Path| {
            let p = d.join("pipeline.resolved.toml");
            std::fs::read_to_string(&p).map_err(|source| PipelineError::Read { path: p, source })
        };
        let want = resolved(first_dir)?;
        for (dir, r) in &shards[1..] {
            if r.of != first.of || r.pipeline != first.pipeline {
                return Err(invalid(
                    dir,
                    format!(
                        "merge: shard {}/{} of {} does not belong with shard {}/{} of {} in {}",
                        r.shard,
                        r.of,
                        r.pipeline.display(),
                        first.shard,
                        first.of,
                        first.pipeline.display(),
                        first_dir.display()
                    ),
                ));
            }
            if resolved(dir)? != want {
                return Err(invalid(
                    dir,
                    format!(
                        "merge: pipeline.resolved.toml differs from that of {}: the shards ran different configurations",
                        first_dir.display()
                    ),
                ));
            }
        }
        for w in shards.windows(2) {
            if w[0].1.shard == w[1].1.shard {
                return Err(invalid(
                    &w[1].0,
                    format!(
                        "merge: shard {}/{} is also in {}",
                        w[1].1.shard,
                        w[1].1.of,
                        w[0].0.display()
                    ),
                ));
            }
        }
        let n = first.of;
        if let Some(k) = (1..=n).find(|k| !shards.iter().any(|(_, r)| r.shard == *k)) {
            return Err(invalid(
                first_dir,
                format!(
                    "merge: shard {k}/{n} is missing: {} of {n} shard folders given",
                    shards.len()
                ),
            ));
        }
        Ok(Merge {
            shards,
            resolved: want,
        })
    }

    /// The pipeline the shards ran, read again from its file, named as the shards named it;
    /// refused if it has changed since.
    pub fn pipeline(&self) -> Result<PipelineFile, PipelineError> {
        let (dir, r) = &self.shards[0];
        let mut f = PipelineFile::read(&r.pipeline)?;
        super::validate::validate(&f)?;
        if f.to_resolved_toml()? != self.resolved {
            return Err(invalid(
                &r.pipeline,
                format!(
                    "merge: the file has changed since the shards ran (their pipeline.resolved.toml in {} differs)",
                    dir.display()
                ),
            ));
        }
        f.source = r.pipeline_as_given.clone();
        Ok(f)
    }

    /// Refuses an output folder that is, or holds, one of the shards' folders: writing it would
    /// overwrite what the merge reads.
    pub fn check_out(&self, out: &Path) -> Result<(), PipelineError> {
        let Ok(o) = out.canonicalize() else {
            return Ok(());
        };
        for (dir, r) in &self.shards {
            if dir.canonicalize().is_ok_and(|d| d.starts_with(&o)) {
                return Err(invalid(
                    out,
                    format!(
                        "merge: the output folder holds shard {}/{} ({}): choose another",
                        r.shard,
                        r.of,
                        dir.display()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Checks that the shards split `frames` as `run --shard` does now, then copies each
    /// finished frame's products into `parts_dir` (the merged run's `frames/`).
    pub fn gather(&self, frames: &[FrameInput], parts_dir: &Path) -> Result<(), PipelineError> {
        for (dir, r) in &self.shards {
            let shard = Shard {
                k: r.shard,
                n: r.of,
            };
            let now: Vec<String> = shard.take(frames).into_iter().map(|f| f.name).collect();
            if now != r.frames {
                return Err(invalid(
                    dir,
                    format!(
                        "merge: shard {shard} reduced {} frames, and its part of the frame list is now {} other: the frame list changed since; run the shards again",
                        r.frames.len(),
                        now.len()
                    ),
                ));
            }
            for name in &r.frames {
                if self.failed(name).is_some() {
                    continue;
                }
                let (from, to) = (dir.join("frames").join(name), parts_dir.join(name));
                super::outdir::copy_frame(&from, &to)?;
            }
        }
        Ok(())
    }

    /// How the frame failed in its shard, if it did.
    pub fn failed(&self, name: &str) -> Option<&Failed> {
        self.shards
            .iter()
            .flat_map(|(_, r)| &r.failed)
            .find(|f| f.frame == name)
    }

    /// The error for a frame whose products the checkpoint does not vouch for.
    pub fn stale(&self, name: &str) -> PipelineError {
        let (dir, r) = self
            .shards
            .iter()
            .find(|(_, r)| r.frames.iter().any(|f| f == name))
            .unwrap_or(&self.shards[0]);
        invalid(
            &dir.join("frames").join(name),
            format!(
                "merge: frame {name}: these products were made from other inputs than the merge reads (its frame, the catalogue or the program changed): run shard {}/{} again",
                r.shard, r.of
            ),
        )
    }

    /// For the run's log: how many shards, from where.
    pub fn describe(&self) -> String {
        let dirs: Vec<String> = self
            .shards
            .iter()
            .map(|(d, _)| d.display().to_string())
            .collect();
        format!(
            "merge: {} frames from {} shards ({})",
            self.shards
                .iter()
                .map(|(_, r)| r.frames.len())
                .sum::<usize>(),
            self.shards.len(),
            dirs.join(", ")
        )
    }
}

/// What part of the run this process does.
#[derive(Debug, Default)]
pub enum Part {
    /// Every frame and the run-level products.
    #[default]
    Whole,
    /// One shard's frames, and no run-level product.
    Shard(Shard),
    /// No frame: the shards' frames gathered, and the run-level products.
    Merge(Merge),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: usize) -> Vec<FrameInput> {
        (0..n)
            .map(|index| FrameInput {
                index,
                name: format!("f{index}.fits"),
                path: PathBuf::new(),
            })
            .collect()
    }

    #[test]
    fn shards_cover_every_frame_once_in_blocks_that_differ_by_one_at_most() {
        for (len, n) in [(8, 3), (54, 8), (2, 5), (0, 2), (7, 7)] {
            let fs = frames(len);
            let parts: Vec<Vec<FrameInput>> = (1..=n).map(|k| Shard { k, n }.take(&fs)).collect();
            let all: Vec<FrameInput> = parts.concat();
            assert_eq!(all, fs, "{len} frames in {n}");
            let sizes: Vec<usize> = parts.iter().map(Vec::len).collect();
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(hi - lo <= 1, "{sizes:?}");
        }
    }

    #[test]
    fn a_shard_is_k_of_n() {
        assert_eq!("2/8".parse::<Shard>(), Ok(Shard { k: 2, n: 8 }));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", "-1/3"] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("K/N"), "{bad}: {e}");
        }
    }
}
