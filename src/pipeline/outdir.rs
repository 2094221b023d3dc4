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

/// The files a run writes at the top of its output folder (docs/products.md). Only these, the
/// product-named files under `frames/` and a `sim/` that holds a `truth.csv` are removed by
/// `--force`, so an output folder that also holds the frames or a folder of the user's keeps them.
pub const RUN_FILES: [&str; 12] = [
    "pipeline.resolved.toml",
    "run.log",
    super::shard::SHARD_FILE,
    "centers.csv",
    "astrometry.csv",
    "plates.csv",
    super::runner::ADVICE_FILE,
    "premium.csv",
    "premium_curve.csv",
    "premium.png",
    "premium.svg",
    "report.html",
];

/// Whether a file under `frames/` has the name of a per-frame product (docs/products.md): the
/// tables, the checkpoint, plate headers, check plots, ePSF files, or a temporary of one.
fn is_frame_product(name: &str) -> bool {
    matches!(name, "centers.csv" | "astrometry.csv" | "plates.csv")
        || name == super::resume::CHECKPOINT
        || name.ends_with(".wcs.fits")
        || name.ends_with("_vectors.png")
        || name.ends_with("_mag.png")
        || name.contains("_epsf") && [".fits", ".png", ".log"].iter().any(|e| name.ends_with(e))
        || name.contains(".tmp") && is_frame_product(&name[..name.find(".tmp").unwrap_or(0)])
}

/// The product-named files below `dir` (a run's `frames/`), deepest first.
fn frame_products(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() && !p.is_symlink() {
            found.extend(frame_products(&p));
        } else if e.file_name().to_str().is_some_and(is_frame_product) {
            found.push(p);
        }
    }
    found
}

/// Removes a frame's products from its folder `dir` before it is reduced again, so that none of
/// an earlier attempt's is left beside the new ones.
pub fn clear_frame(dir: &Path) -> Result<(), PipelineError> {
    for p in frame_products(dir) {
        std::fs::remove_file(&p).map_err(|e| io_err(&p, e))?;
    }
    Ok(())
}

/// Copies a finished frame's products from its folder `from` (a shard's) into `to` (the merged
/// run's), through temporary names, so that a merge cut short leaves no half-copied table.
pub fn copy_frame(from: &Path, to: &Path) -> Result<(), PipelineError> {
    let entries = std::fs::read_dir(from).map_err(|source| PipelineError::Read {
        path: from.to_path_buf(),
        source,
    })?;
    let mut names: Vec<std::ffi::OsString> = entries
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| e.file_name())
        .filter(|n| {
            n.to_str().is_some_and(is_frame_product) && !n.to_string_lossy().contains(".tmp")
        })
        .collect();
    // The checkpoint last, as the run writes it: it vouches for the rest.
    names.sort_by_key(|n| (n == super::resume::CHECKPOINT, n.clone()));
    for n in names {
        let bytes = std::fs::read(from.join(&n)).map_err(|source| PipelineError::Read {
            path: from.join(&n),
            source,
        })?;
        super::products::write_atomic(&to.join(&n), &bytes)?;
    }
    Ok(())
}

/// The folders under `frames_dir` that hold a frame's products directly but are not the folder
/// of any of `names` (frame names, `/`-separated where they carry folders): a frame that has
/// left the frame list since the earlier run (its file removed from under a glob).
pub fn stale_frames(frames_dir: &Path, names: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, rel: &str, names: &[&str], depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        let mut holds_products = false;
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() && !p.is_symlink() {
                if depth < 8 {
                    let sub = if rel.is_empty() {
                        name
                    } else {
                        format!("{rel}/{name}")
                    };
                    walk(&p, &sub, names, depth + 1, out);
                }
            } else if is_frame_product(&name) {
                holds_products = true;
            }
        }
        if holds_products && !rel.is_empty() && !names.contains(&rel) {
            out.push(dir.to_path_buf());
        }
    }
    let mut out = Vec::new();
    walk(frames_dir, "", names, 0, &mut out);
    out.sort();
    out
}

/// The earlier run's products in `out`: top-level files, per-frame files, a simulated night.
fn products_in(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = RUN_FILES
        .iter()
        .map(|n| out.join(n))
        .filter(|p| p.is_file())
        .collect();
    // Per-frame products live in frames/<frame>/, never directly in frames/.
    let frames = out.join("frames");
    if let Ok(entries) = std::fs::read_dir(&frames) {
        for e in entries.flatten().filter(|e| e.path().is_dir()) {
            v.extend(frame_products(&e.path()));
        }
    }
    if out.join("sim/truth.csv").is_file() {
        v.push(out.join("sim"));
    }
    v
}

/// Removes `paths` (files, or the `sim/` folder), then the folders under `frames/` left empty.
fn remove_products(out: &Path, paths: &[PathBuf]) -> Result<(), PipelineError> {
    for p in paths {
        let r = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
        r.map_err(|e| io_err(p, e))?;
    }
    fn prune(dir: &Path) {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries
                .flatten()
                .filter(|e| e.path().is_dir() && !e.path().is_symlink())
            {
                prune(&e.path());
            }
        }
        // Fails, as meant, where anything else is left.
        let _ = std::fs::remove_dir(dir);
    }
    prune(&out.join("frames"));
    Ok(())
}

/// The lock file's name. It holds the process id of the run writing into the folder, where that
/// id means something (the boot and the PID namespace: another machine or container sharing the
/// folder has processes of its own under the same ids) and the host's name for the message.
pub const LOCK: &str = ".astroplate.lock";

/// One lock file's content: `PID PLACE HOST`. Files of the earlier form, a bare PID, are read as
/// this place's.
struct Holder {
    pid: u32,
    place: Option<String>,
    host: Option<String>,
}

impl Holder {
    fn parse(text: &str) -> Option<Holder> {
        let mut words = text.split_whitespace();
        let pid = words.next()?.parse().ok()?;
        Some(Holder {
            pid,
            place: words.next().map(str::to_string),
            host: words.next().map(str::to_string),
        })
    }
    fn here(&self) -> bool {
        self.place.as_deref().is_none_or(|p| p == place())
    }
}

/// This process's lock line.
fn my_line() -> String {
    format!("{} {} {}\n", std::process::id(), place(), host())
}

/// Where a process id names one process: the boot (Linux's boot_id) and the PID namespace, `-`
/// for what the system does not tell.
fn place() -> String {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|t| t.trim().to_string())
        .unwrap_or_default();
    let ns = std::fs::read_link("/proc/self/ns/pid")
        .map(|l| l.to_string_lossy().replace(['[', ']', ':'], ""))
        .unwrap_or_default();
    let place = format!("{boot}/{ns}");
    if place == "/" {
        "-".into()
    } else {
        place.replace(char::is_whitespace, "")
    }
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().replace(char::is_whitespace, ""))
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "-".into())
}

/// The folder's lock, removed when dropped (at the end of the run, whatever its outcome) if it is
/// still this run's.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    /// The process id of a run that had died holding it, when this run took it over.
    pub stale_pid: Option<u32>,
}

/// The locks this process holds, for a stop that skips destructors (a second SIGINT).
static HELD: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn held() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    HELD.lock().unwrap_or_else(|p| p.into_inner())
}

/// Removes the lock at `path` if it is this process's.
fn release(path: &Path) {
    let me = std::process::id();
    let mine = |t: &str| Holder::parse(t).is_some_and(|h| h.pid == me && h.here());
    if std::fs::read_to_string(path).is_ok_and(|t| mine(&t)) {
        let _ = std::fs::remove_file(path);
    }
}

/// Removes every lock this process holds: for an exit that runs no destructor.
pub fn release_all() {
    for p in held().iter() {
        release(p);
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        release(&self.path);
        held().retain(|p| p != &self.path);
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
        let product = RUN_FILES
            .iter()
            .find(|name| p == canon.join(name))
            .copied()
            .or_else(|| p.starts_with(canon.join("frames")).then_some("frames/"))
            .or_else(|| p.starts_with(canon.join("sim")).then_some("sim/"));
        if let Some(product) = product {
            return Err(invalid(
                input,
                format!(
                    "this input is the run's product `{product}` in the output folder {}: choose another output folder",
                    out.display()
                ),
            ));
        }
    }
    let present = products_in(out);
    if present.is_empty() {
        return Ok(lock);
    }
    let names = || {
        let mut v: Vec<String> = present
            .iter()
            .map(|p| {
                let rel = p.strip_prefix(out).unwrap_or(p);
                match rel.components().next() {
                    Some(c) if rel.components().count() > 1 => {
                        format!("{}/", c.as_os_str().to_string_lossy())
                    }
                    _ => rel.to_string_lossy().into_owned(),
                }
            })
            .collect();
        v.dedup();
        v.join(", ")
    };
    match mode {
        OutputMode::Fresh => Err(invalid(
            out,
            format!(
                "holds the products of an earlier run ({}): --force replaces them, --resume finishes that run",
                names()
            ),
        )),
        OutputMode::Force => {
            remove_products(out, &present)?;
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

/// Creates the lock file, or takes over one whose run is no longer alive. The file appears
/// whole (a hard link to a file already holding the process id), so no run ever reads a lock
/// half-written; where the file system has no hard links, it is created in place.
fn take_lock(out: &Path) -> Result<Lock, PipelineError> {
    let path = out.join(LOCK);
    let me = std::process::id();
    let mine = out.join(format!("{LOCK}.{me}"));
    let line = my_line();
    std::fs::write(&mine, &line).map_err(|e| io_err(&mine, e))?;
    let taken = lock_loop(out, &path, &mine, &line);
    let _ = std::fs::remove_file(&mine);
    let stale_pid = taken?;
    held().push(path.clone());
    Ok(Lock { path, stale_pid })
}

fn lock_loop(
    out: &Path,
    path: &Path,
    mine: &Path,
    line: &str,
) -> Result<Option<u32>, PipelineError> {
    use std::io::ErrorKind::{AlreadyExists, NotFound};
    let mut stale_pid = None;
    for _ in 0..20 {
        let linked = std::fs::hard_link(mine, path).or_else(|e| match e.kind() {
            AlreadyExists => Err(e),
            _ => std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
                .and_then(|mut f| {
                    use std::io::Write;
                    f.write_all(line.as_bytes())
                }),
        });
        match linked {
            Ok(()) => return Ok(stale_pid),
            Err(e) if e.kind() != AlreadyExists => return Err(io_err(path, e)),
            Err(_) => {}
        }
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == NotFound => continue,
            Err(e) => return Err(io_err(path, e)),
        };
        match Holder::parse(&text) {
            Some(h) if !h.here() => {
                return Err(invalid(
                    out,
                    format!(
                        "another run (process {} on {}, another machine or container, whose processes this one cannot see) is writing into this folder; if none is, remove {}",
                        h.pid,
                        h.host.as_deref().unwrap_or("-"),
                        path.display()
                    ),
                ));
            }
            Some(h) if alive(h.pid) != Some(false) => {
                return Err(invalid(
                    out,
                    format!(
                        "another run (process {}) is writing into this folder; if none is, remove {}",
                        h.pid,
                        path.display()
                    ),
                ));
            }
            // Being written by a run on a file system without hard links.
            None if text.is_empty() => std::thread::sleep(std::time::Duration::from_millis(20)),
            None => {
                return Err(invalid(
                    path,
                    "is not an astroplate lock file (no process id): remove it if no run is writing here"
                        .into(),
                ));
            }
            Some(Holder { pid, .. }) => {
                // Its run died (kill -9, power cut). Moved aside first, so that of two runs
                // taking it over one does and the other finds the winner's lock.
                let aside = out.join(format!("{LOCK}.stale.{}", std::process::id()));
                match std::fs::rename(path, &aside) {
                    Ok(()) => {
                        if std::fs::read_to_string(&aside).unwrap_or_default() == text {
                            stale_pid = Some(pid);
                        } else {
                            // Another run's fresh lock was moved: put it back.
                            let _ = std::fs::hard_link(&aside, path);
                        }
                        let _ = std::fs::remove_file(&aside);
                    }
                    Err(e) if e.kind() == NotFound => {}
                    Err(e) => return Err(io_err(path, e)),
                }
            }
        }
    }
    Err(invalid(
        path,
        "could not be taken: other runs keep taking it".into(),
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
        std::fs::write(out.join("frames/f.fits/gauss.wcs.fits"), "").unwrap();
        std::fs::write(out.join("frame.fits"), "not a product").unwrap();
        // A folder of the user's named like the products' is not one of them.
        std::fs::create_dir_all(out.join("frames/raw")).unwrap();
        std::fs::write(out.join("frames/raw/n1_001.fits"), "a raw frame").unwrap();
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
        assert!(!out.join("centers.csv").exists() && !out.join("frames/f.fits").exists());
        // Not products: the frame kept beside them and the user's frames/raw/ stay.
        assert!(out.join("frame.fits").exists() && out.join("frames/raw/n1_001.fits").exists());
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
        // A second run from this very process is refused as any other.
        let e = prepare(out, OutputMode::Fresh, "", &[]).unwrap_err();
        assert!(e.to_string().contains("another run"), "{e}");
        // Another live process's lock (pid 1 lives wherever /proc is) is refused and kept.
        drop(held);
        std::fs::write(out.join(LOCK), "1\n").unwrap();
        let e = prepare(out, OutputMode::Fresh, "", &[]).unwrap_err();
        assert!(e.to_string().contains("process 1"), "{e}");
        assert_eq!(std::fs::read_to_string(out.join(LOCK)).unwrap(), "1\n");
        std::fs::remove_file(out.join(LOCK)).unwrap();
        // A process id that no process has (above Linux's pid_max).
        std::fs::write(out.join(LOCK), "4294967295\n").unwrap();
        let lock = prepare(out, OutputMode::Fresh, "", &[]).unwrap();
        assert_eq!(lock.stale_pid, Some(4294967295));
        let line = std::fs::read_to_string(out.join(LOCK)).unwrap();
        assert_eq!(line, my_line());
        drop(lock);
        assert!(!out.join(LOCK).exists());
        // The same dead id from this boot and namespace, in the current form, is taken over too.
        std::fs::write(out.join(LOCK), format!("4294967295 {} h\n", place())).unwrap();
        drop(prepare(out, OutputMode::Fresh, "", &[]).unwrap());
    }

    /// A lock written in another container or machine sharing the folder: its process id says
    /// nothing here (this process could even have the same one), so it is kept and named.
    #[test]
    fn a_lock_from_another_pid_namespace_is_never_taken_over() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path();
        let me = std::process::id();
        for pid in [4294967295, me] {
            let text = format!("{pid} 0000-other-boot/pid4026531836 node7\n");
            std::fs::write(out.join(LOCK), &text).unwrap();
            let e = prepare(out, OutputMode::Fresh, "", &[]).unwrap_err();
            assert!(
                e.to_string().contains(&format!("process {pid} on node7")),
                "{e}"
            );
            release(&out.join(LOCK));
            assert_eq!(std::fs::read_to_string(out.join(LOCK)).unwrap(), text);
        }
    }
}
