//! The subcommands, as the binary calls them. Each returns one error line on failure.

use std::path::{Path, PathBuf};

use super::outdir::OutputMode;
use super::{PipelineError, PipelineFile, describe, runner, validate};

fn load(file: &Path) -> Result<PipelineFile, PipelineError> {
    let f = PipelineFile::read(file)?;
    validate::validate(&f)?;
    Ok(f)
}

/// `astroplate check FILE`.
pub fn check(file: &Path) -> Result<(), PipelineError> {
    let f = load(file)?;
    print!("{}", describe::describe(&f)?);
    Ok(())
}

/// `astroplate run FILE [--out DIR] [--threads N] [--force | --resume]`.
pub fn run(
    file: &Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    mode: OutputMode,
) -> Result<(), PipelineError> {
    let f = load(file)?;
    let out = out.unwrap_or_else(|| f.resolve(&f.output.dir));
    runner::run(&f, &out, threads, mode)
}

/// `astroplate simulate FILE [--out DIR] [--force]`: only the file's `simulate` stage.
pub fn simulate(file: &Path, out: Option<PathBuf>, mode: OutputMode) -> Result<(), PipelineError> {
    let mut f = load(file)?;
    if f.stages.first().map(|s| s.name()) != Some("simulate") {
        return Err(PipelineError::Invalid {
            path: file.to_path_buf(),
            message: "has no `simulate` stage".into(),
        });
    }
    f.stages.truncate(1);
    let out = out.unwrap_or_else(|| f.resolve(&f.output.dir));
    runner::run(&f, &out, None, mode)
}

/// `astroplate compare DIR... [--out DIR]`.
pub fn compare(dirs: &[PathBuf], out: Option<PathBuf>) -> Result<(), PipelineError> {
    let out = out.unwrap_or_else(|| PathBuf::from("compare"));
    super::compare::run(dirs, &out)
}
