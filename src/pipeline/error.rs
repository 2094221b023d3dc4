use std::path::PathBuf;

/// A pipeline failure, always naming the file, stage, key or frame it concerns.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("stage `{stage}`: {message}")]
    Stage { stage: String, message: String },
    #[error("frame {frame}: stage `{stage}`: {message}")]
    Frame {
        frame: String,
        stage: String,
        message: String,
    },
    #[error("{failed} of {total} frames failed (first: {first})")]
    FramesFailed {
        failed: usize,
        total: usize,
        first: String,
    },
}
