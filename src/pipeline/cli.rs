//! The subcommands, as the binary calls them. Each returns one error line on failure.

use std::path::{Path, PathBuf};

use super::outdir::OutputMode;
use super::shard::{Merge, Part, Shard};
use super::{PipelineError, PipelineFile, describe, runner, validate};

pub(super) fn load(file: &Path) -> Result<PipelineFile, PipelineError> {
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

/// `astroplate run FILE [--out DIR] [--threads N] [--force | --resume] [--quick] [--shard K/N]`.
pub fn run(
    file: &Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    mode: OutputMode,
    (quick, shard): (bool, Option<Shard>),
) -> Result<(), PipelineError> {
    let mut f = load(file)?;
    if let Some(s) = shard {
        let per_frame = ["detect", "load_centers"];
        if !f.stages.iter().any(|st| per_frame.contains(&st.name())) {
            return Err(PipelineError::Invalid {
                path: file.to_path_buf(),
                message: format!(
                    "--shard {s} splits a run's frame stages, and the file has none (no `detect` or `load_centers` stage)"
                ),
            });
        }
    }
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
    let part = shard.map_or(Part::Whole, Part::Shard);
    runner::run(&f, &out, threads, mode, &part)
}

/// `astroplate merge DIR... [--out DIR] [--threads N] [--force]`: the shards' frames in one
/// folder, with the run-level products; `out` defaults to the pipeline's `[output] dir`.
pub fn merge(
    dirs: &[PathBuf],
    out: Option<PathBuf>,
    threads: Option<usize>,
    mode: OutputMode,
) -> Result<(), PipelineError> {
    let m = Merge::read(dirs)?;
    let f = m.pipeline()?;
    let out = out.unwrap_or_else(|| f.resolve(&f.output.dir));
    m.check_out(&out)?;
    runner::run(&f, &out, threads, mode, &Part::Merge(m))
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
    runner::run(&f, &out, None, mode, &Part::Whole)
}

/// `astroplate compare DIR... [--out DIR]`.
pub fn compare(dirs: &[PathBuf], out: Option<PathBuf>) -> Result<(), PipelineError> {
    let out = out.unwrap_or_else(|| PathBuf::from("compare"));
    super::compare::run(dirs, &out)
}
