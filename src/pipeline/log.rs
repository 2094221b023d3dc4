//! `run.log`: what each stage did, per frame, and every warning and failure. Per-frame lines are
//! buffered and written in frame order, so the log does not depend on the thread count.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::PipelineError;

/// Lines about one frame, collected while it is processed.
#[derive(Debug, Default, Clone)]
pub struct FrameLog {
    pub lines: Vec<String>,
    pub warnings: Vec<String>,
}

impl FrameLog {
    pub fn info(&mut self, stage: &str, msg: impl AsRef<str>) {
        self.lines.push(format!("{stage}: {}", msg.as_ref()));
    }

    pub fn warn(&mut self, stage: &str, msg: impl AsRef<str>) {
        let line = format!("{stage}: warning: {}", msg.as_ref());
        self.warnings.push(line.clone());
        self.lines.push(line);
    }
}

/// The run's log file.
pub struct RunLog {
    path: PathBuf,
    file: Mutex<std::fs::File>,
}

impl RunLog {
    pub fn create(path: &Path) -> Result<Self, PipelineError> {
        let file = std::fs::File::create(path).map_err(|source| PipelineError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(RunLog {
            path: path.to_path_buf(),
            file: Mutex::new(file),
        })
    }

    /// Appends a line (flushed at once, so a crash keeps what was logged).
    pub fn line(&self, text: impl AsRef<str>) -> Result<(), PipelineError> {
        let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
        writeln!(f, "{}", text.as_ref())
            .and_then(|_| f.flush())
            .map_err(|source| PipelineError::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// A warning: to the log and to stderr.
    pub fn warn(&self, text: impl AsRef<str>) -> Result<(), PipelineError> {
        eprintln!("astroplate: warning: {}", text.as_ref());
        self.line(format!("warning: {}", text.as_ref()))
    }

    /// A frame's buffered lines, each prefixed with the frame name.
    pub fn frame(&self, frame: &str, log: &FrameLog) -> Result<(), PipelineError> {
        for l in &log.lines {
            self.line(format!("{frame}: {l}"))?;
        }
        for w in &log.warnings {
            eprintln!("astroplate: {frame}: {w}");
        }
        Ok(())
    }
}
