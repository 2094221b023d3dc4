//! The output folder's guard (docs/products.md#the-output-folder): a folder that holds a run's
//! products is not written again unless asked (`--force` replaces them, `--resume` finishes
//! them), no input is ever among the products, and a lock file keeps two runs apart.

use std::path::{Path, PathBuf};

use super::PipelineError;

/// What to do with an output folder that already holds a run's products.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputMode {
    /// Refuse it.
    #[default]
    Fresh,
    /// Remove the run's products first (nothing else in the folder is touched).
    Force,
    /// Keep the finished frames of an earlier run of the same pipeline and redo the rest.
    Resume,
}

/// What a run writes at the top of its output folder (docs/products.md). Only these are removed
/// by `--force`, so an output folder that also holds the frames keeps them.
pub const RUN_PRODUCTS: [&str; 11] = [
    "pipeline.resolved.toml",
    "run.log",
    "centers.csv",
    "astrometry.csv",
    "plates.csv",
    "premium.csv",
    "premium.png",
    "premium.svg",
    "report.html",
    "frames",
    "sim",
];

/// The lock file's name: it holds the process id of the run writing into the folder.
pub const LOCK: &str = ".astroplate.lock";

/// The folder's lock, removed when dropped (at the end of the run, whatever its outcome).
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    /// The process id of a run that had died holding it, when this run took it over.
    pub stale_pid: Option<u32>,
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn invalid(path: &Path, message: String) -> PipelineError {
    PipelineError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

fn io_err(path: &Path, source: std::io::Error) -> PipelineError {
    PipelineError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// Makes `out` ready for a run whose resolved pipeline is `resolved`, reading `inputs` (frames,
/// catalogue, centroid tables, the pipeline file): creates it, takes its lock, checks that no
/// input is a product, then applies `mode` to an earlier run's products.
pub fn prepare(
    out: &Path,
    mode: OutputMode,
    resolved: &str,
    inputs: &[PathBuf],
) -> Result<Lock, PipelineError> {
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let lock = take_lock(out)?;
    let canon = out.canonicalize().map_err(|e| io_err(out, e))?;
    for input in inputs {
        let Ok(p) = input.canonicalize() else {
            continue;
        };
        if let Some(product) = RUN_PRODUCTS
            .iter()
            .find(|name| p == canon.join(name) || p.starts_with(canon.join(name)))
        {
            return Err(invalid(
                input,
                format!(
                    "this input is the run's product `{product}` in the output folder {}: choose another output folder",
                    out.display()
                ),
            ));
        }
    }
    let present: Vec<&str> = RUN_PRODUCTS
        .iter()
        .copied()
        .filter(|name| out.join(name).exists())
        .collect();
    if present.is_empty() {
        return Ok(lock);
    }
    match mode {
        OutputMode::Fresh => Err(invalid(
            out,
            format!(
                "holds the products of an earlier run ({}): --force replaces them, --resume finishes that run",
                present.join(", ")
            ),
        )),
        OutputMode::Force => {
            for name in present {
                let p = out.join(name);
                let r = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                r.map_err(|e| io_err(&p, e))?;
            }
            Ok(lock)
        }
        OutputMode::Resume => {
            let path = out.join("pipeline.resolved.toml");
            match std::fs::read_to_string(&path) {
                Ok(earlier) if earlier == resolved => Ok(lock),
                Ok(_) => Err(invalid(
                    &path,
                    "--resume: the earlier run in this folder had another configuration: --force replaces its products"
                        .into(),
                )),
                Err(_) => Err(invalid(
                    out,
                    "--resume: no pipeline.resolved.toml, so nothing tells what the earlier run was: --force replaces its products"
                        .into(),
                )),
            }
        }
    }
}

/// Creates the lock file, or takes over one whose run is no longer alive.
fn take_lock(out: &Path) -> Result<Lock, PipelineError> {
    let path = out.join(LOCK);
    let me = std::process::id();
    let mut stale_pid = None;
    for _ in 0..2 {
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                use std::io::Write;
                writeln!(f, "{me}").map_err(|e| io_err(&path, e))?;
                return Ok(Lock { path, stale_pid });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = std::fs::read_to_string(&path).unwrap_or_default();
                let pid = text.trim().parse::<u32>().ok();
                match pid {
                    Some(pid) if pid != me && alive(pid) != Some(false) => {
                        return Err(invalid(
                            out,
                            format!(
                                "another run (process {pid}) is writing into this folder; if none is, remove {}",
                                path.display()
                            ),
                        ));
                    }
                    None if !text.is_empty() => {
                        return Err(invalid(
                            &path,
                            "is not an astroplate lock file (no process id): remove it if no run is writing here"
                                .into(),
                        ));
                    }
                    _ => {
                        // Its run died (kill -9, power cut): the lock is ours.
                        stale_pid = pid;
                        std::fs::remove_file(&path).map_err(|e| io_err(&path, e))?;
                    }
                }
            }
            Err(e) => return Err(io_err(&path, e)),
        }
    }
    Err(invalid(
        out,
        format!(
            "{}: the lock file came back while being taken over",
            path.display()
        ),
    ))
}

/// Whether process `pid` runs, where the system says (Linux's /proc); None where it cannot tell,
/// which keeps the lock.
fn alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    proc.is_dir().then(|| proc.join(pid.to_string()).exists())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn products(out: &Path) {
        std::fs::write(out.join("pipeline.resolved.toml"), "a = 1\n").unwrap();
        std::fs::write(out.join("centers.csv"), "x\n").unwrap();
        std::fs::create_dir_all(out.join("frames/f.fits")).unwrap();
        std::fs::write(out.join("frame.fits"), "not a product").unwrap();
    }

    #[test]
    fn an_earlier_runs_products_are_refused_replaced_or_resumed() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        drop(prepare(&out, OutputMode::Fresh, "a = 1\n", &[]).unwrap());
        products(&out);
        let e = prepare(&out, OutputMode::Fresh, "a = 1\n", &[]).unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        let e = prepare(&out, OutputMode::Resume, "a = 2\n", &[]).unwrap_err();
        assert!(e.to_string().contains("another configuration"), "{e}");
        drop(prepare(&out, OutputMode::Resume, "a = 1\n", &[]).unwrap());
        assert!(out.join("centers.csv").exists());
        drop(prepare(&out, OutputMode::Force, "a = 2\n", &[]).unwrap());
        assert!(!out.join("centers.csv").exists() && !out.join("frames").exists());
        // Not a product: the frame kept beside them stays.
        assert!(out.join("frame.fits").exists());
        assert!(!out.join(LOCK).exists());
    }

    #[test]
    fn an_input_among_the_products_is_refused_even_with_force() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        products(out);
        let table = out.join("centers.csv");
        let e = prepare(out, OutputMode::Force, "", std::slice::from_ref(&table)).unwrap_err();
        assert!(e.to_string().contains("product `centers.csv`"), "{e}");
        assert!(table.exists());
        // A frame beside the products is no product.
        drop(prepare(out, OutputMode::Force, "", &[out.join("frame.fits")]).unwrap());
    }

    #[test]
    fn a_live_lock_is_refused_and_a_dead_ones_taken_over() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let held = prepare(out, OutputMode::Fresh, "", &[]).unwrap();
        // This process holds it; a second run (another pid in the file) is refused.
        std::fs::write(out.join(LOCK), "1\n").unwrap();
        let e = prepare(out, OutputMode::Fresh, "", &[]).unwrap_err();
        assert!(e.to_string().contains("process 1"), "{e}");
        drop(held);
        // A process id that no process has (above Linux's pid_max).
        std::fs::write(out.join(LOCK), "4294967295\n").unwrap();
        let lock = prepare(out, OutputMode::Fresh, "", &[]).unwrap();
        assert_eq!(lock.stale_pid, Some(4294967295));
    }
}
