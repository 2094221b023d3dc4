//! `run.log`: what each stage did, per frame, and every warning and failure. A frame's lines are
//! written together as soon as it finishes, so a run that stops leaves the record of every frame
//! it finished; when all frames are done the file is rewritten with the frames in frame order,
//! so the finished log does not depend on the thread count.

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
    state: Mutex<State>,
}

struct State {
    file: std::fs::File,
    /// Every line so far, with the index of the frame it belongs to.
    lines: Vec<(Option<usize>, String)>,
}

impl RunLog {
    pub fn create(path: &Path) -> Result<Self, PipelineError> {
        let file = std::fs::File::create(path).map_err(|source| PipelineError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(RunLog {
            path: path.to_path_buf(),
            state: Mutex::new(State {
                file,
                lines: Vec::new(),
            }),
        })
    }

    fn write_err(&self, source: std::io::Error) -> PipelineError {
        PipelineError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Appends lines (flushed at once, so a crash keeps what was logged).
    fn append(&self, frame: Option<usize>, lines: &[String]) -> Result<(), PipelineError> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        for l in lines {
            writeln!(st.file, "{l}").map_err(|e| self.write_err(e))?;
        }
        st.file.flush().map_err(|e| self.write_err(e))?;
        st.lines.extend(lines.iter().map(|l| (frame, l.clone())));
        Ok(())
    }

    /// Appends a line.
    pub fn line(&self, text: impl AsRef<str>) -> Result<(), PipelineError> {
        self.append(None, &[text.as_ref().to_string()])
    }

    /// A warning: to the log and to stderr.
    pub fn warn(&self, text: impl AsRef<str>) -> Result<(), PipelineError> {
        eprintln!("astroplate: warning: {}", text.as_ref());
        self.line(format!("warning: {}", text.as_ref()))
    }

    /// A finished frame's lines, each prefixed with the frame name, and its failure if it
    /// failed; its warnings go to stderr.
    pub fn frame(
        &self,
        index: usize,
        frame: &str,
        log: &FrameLog,
        failure: Option<&str>,
    ) -> Result<(), PipelineError> {
        let mut lines: Vec<String> = log.lines.iter().map(|l| format!("{frame}: {l}")).collect();
        for w in &log.warnings {
            eprintln!("astroplate: {frame}: {w}");
        }
        if let Some(f) = failure {
            eprintln!("astroplate: warning: failed: {f}");
            lines.push(format!("warning: failed: {f}"));
        }
        self.append(Some(index), &lines)
    }

    /// Rewrites the file with the frames' lines in frame order (each frame's lines in their
    /// own order), through a temporary file renamed over it.
    pub fn order_frames(&self) -> Result<(), PipelineError> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        // The run's lines before the first frame's stay first; the rest is frames' lines (and
        // any run line logged among them, which goes after them), sorted stably by frame.
        let Some(first) = st.lines.iter().position(|(f, _)| f.is_some()) else {
            return Ok(());
        };
        st.lines[first..].sort_by_key(|(f, _)| f.unwrap_or(usize::MAX));
        let tmp = self.path.with_extension("log.tmp");
        let text: String = st.lines.iter().map(|(_, l)| format!("{l}\n")).collect();
        std::fs::write(&tmp, text).map_err(|e| self.write_err(e))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| self.write_err(e))?;
        st.file = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| self.write_err(e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 15: a frame's lines are on disk as soon as it finishes (a run killed after it
    /// keeps them); the finished log has the frames in frame order.
    #[test]
    fn frames_are_logged_as_they_finish_and_ordered_at_the_end() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.log");
        let log = RunLog::create(&path).unwrap();
        log.line("start").unwrap();
        let mut late = FrameLog::default();
        late.info("detect", "12 stars");
        log.frame(1, "b.fits", &late, None).unwrap();
        let read = || std::fs::read_to_string(&path).unwrap();
        assert_eq!(read(), "start\nb.fits: detect: 12 stars\n");
        let mut early = FrameLog::default();
        early.info("read", "64 x 64 px");
        log.frame(
            0,
            "a.fits",
            &early,
            Some("frame a.fits: stage `detect`: no stars"),
        )
        .unwrap();
        log.order_frames().unwrap();
        log.line("done").unwrap();
        assert_eq!(
            read(),
            "start\na.fits: read: 64 x 64 px\nwarning: failed: frame a.fits: stage `detect`: no stars\n\
             b.fits: detect: 12 stars\ndone\n"
        );
        assert!(!dir.path().join("run.log.tmp").exists());
    }
}
