use std::fmt::Write as _;
use std::path::PathBuf;

/// A pipeline failure, always naming the file, stage, key or frame it concerns.
///
/// Named `PipelineError` rather than `Error`: it is the crate's top-level error, the one the
/// command and library callers see, and every module's `Error` ends up in its source chain.
///
/// Convention for this crate's errors: a variant's text does not repeat its source's; the
/// whole chain is printed on one line by [`one_line`].
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{path}: cannot read")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: cannot write")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("stage `{stage}`")]
    Stage {
        stage: String,
        source: Box<StageError>,
    },
    #[error("frame {frame}: stage `{stage}`")]
    Frame {
        frame: String,
        stage: String,
        source: Box<StageError>,
    },
    #[error(
        "interrupted: {finished} of {total} frames finished and kept in {out}; `--resume` finishes the run"
    )]
    Interrupted {
        finished: usize,
        total: usize,
        out: PathBuf,
    },
    /// `first` is the first failure's whole chain, already on one line.
    #[error("{failed} of {total} frames failed (first: {first})")]
    FramesFailed {
        failed: usize,
        total: usize,
        first: String,
    },
}

/// What a stage failed with: the stage module's own error, kept whole so its chain survives.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error(transparent)]
    Image(#[from] crate::image::Error),
    #[error(transparent)]
    Detect(#[from] crate::detect::Error),
    #[error(transparent)]
    Center(#[from] crate::center::Error),
    #[error(transparent)]
    Advise(#[from] crate::advise::Error),
    #[error(transparent)]
    Epsf(#[from] crate::center::epsf::Error),
    #[error(transparent)]
    Astrometry(#[from] crate::astrometry::Error),
    #[error(transparent)]
    Plate(#[from] crate::plate::Error),
    /// One centring method's plate, named because every method gets its own.
    #[error("method {method}")]
    MethodPlate {
        method: String,
        source: crate::astrometry::Error,
    },
    #[error(transparent)]
    Crossmatch(#[from] crate::crossmatch::Error),
    #[error(transparent)]
    Catalog(#[from] crate::catalog::Error),
    #[error(transparent)]
    LoadCenters(#[from] crate::load_centers::Error),
    #[error(transparent)]
    Premium(#[from] crate::premium::Error),
    #[error(transparent)]
    Experiment(#[from] crate::experiment::Error),
    #[error(transparent)]
    Report(#[from] crate::report::Error),
    #[error(transparent)]
    Simulate(#[from] crate::simulate::Error),
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot start {threads:?} threads")]
    Threads {
        threads: Option<usize>,
        source: rayon::ThreadPoolBuildError,
    },
}

/// `e` and every error in its `source()` chain on one line, `a: b: c`, line breaks inside
/// messages turned to spaces.
///
/// A source whose text already ends the line is skipped: errors that still embed their source
/// in their own text (against the convention above) would otherwise print it twice.
pub fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut next = e.source();
    while let Some(s) = next {
        let text = s.to_string();
        if !text.is_empty() && !line.ends_with(&text) {
            let _ = write!(line, ": {text}");
        }
        next = s.source();
    }
    // A message that quotes the input (a VOTable attribute, a CSV field) may hold its line
    // breaks: the line stays one line.
    if line.contains(['\n', '\r']) {
        line = line.replace("\r\n", " ").replace(['\n', '\r'], " ");
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer {0}")]
    struct Embeds(#[source] std::io::Error);

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] Embeds);

    #[test]
    fn the_chain_is_one_line_without_repeats() {
        let io = || std::io::Error::other("disk on fire");
        let e = PipelineError::Read {
            path: "p.toml".into(),
            source: io(),
        };
        assert_eq!(one_line(&e), "p.toml: cannot read: disk on fire");
        // The embedded text is not printed a second time.
        assert_eq!(one_line(&Outer(Embeds(io()))), "outer: outer disk on fire");
        let frame = PipelineError::Frame {
            frame: "f001".into(),
            stage: "center".into(),
            source: Box::new(StageError::Io {
                path: "out/f001".into(),
                source: io(),
            }),
        };
        let text = one_line(&frame);
        assert_eq!(text, "frame f001: stage `center`: out/f001: disk on fire");
        assert!(!text.contains('\n'));
    }
}
