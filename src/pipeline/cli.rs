//! The subcommands, as the binary calls them. Each returns one error line on failure.

use std::path::{Path, PathBuf};

use super::outdir::OutputMode;
use super::{PipelineError, PipelineFile, describe, runner, validate};

fn load(file: &Path) -> Result<PipelineFile, PipelineError> {
    let f = PipelineFile::read(file)?;
    validate::validate(&f)?;
    Ok(f)
}

/// `astroplate check FILE`: the file validated, then its catalogue and centroid tables read
/// (what `run` would refuse at once is refused here), then described.
pub fn check(file: &Path) -> Result<(), PipelineError> {
    let f = load(file)?;
    let mut read = Vec::new();
    if let Some(cat) = &f.input.catalog {
        let path = f.resolve(cat);
        let c = crate::catalog::read(&path, &f.catalog).map_err(|e| PipelineError::Invalid {
            path: f.source.clone(),
            message: format!("[input] catalog: {}", super::error::one_line(&e)),
        })?;
        read.push(format!(
            "# catalogue {}: {} stars",
            path.display(),
            c.stars.len()
        ));
    }
    for s in &f.stages {
        if let super::Stage::LoadCenters(p) = s {
            let l =
                crate::load_centers::run(p, &f.base_dir).map_err(|e| PipelineError::Invalid {
                    path: f.source.clone(),
                    message: format!("stage `load_centers`: {}", super::error::one_line(&e)),
                })?;
            let stars: usize = l.frames.iter().map(|fr| fr.stars.len()).sum();
            read.push(format!(
                "# load_centers: {} frames, {stars} stars",
                l.frames.len()
            ));
        }
    }
    print!("{}", describe::describe(&f)?);
    for line in read {
        println!("{line}");
    }
    Ok(())
}

/// `astroplate run FILE [--out DIR] [--threads N] [--force | --resume] [--quick]`.
pub fn run(
    file: &Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    mode: OutputMode,
    quick: bool,
) -> Result<(), PipelineError> {
    let mut f = load(file)?;
    if quick {
        let Some(super::Stage::Experiment(p)) =
            f.stages.iter_mut().find(|s| s.name() == "experiment")
        else {
            return Err(PipelineError::Invalid {
                path: file.to_path_buf(),
                message: "--quick scales an `experiment` stage, and the file has none".into(),
            });
        };
        p.scale = crate::experiment::Scale::Quick;
    }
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
