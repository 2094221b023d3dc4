//! Issue 15, lost or mixed work: the output folder's guard, and a run killed half-way and
//! finished with `--resume` (docs/products.md#the-output-folder).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::support::*;

const NIGHT: &str = "[run]\nname = \"resume\"\n\
    [[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 6\nwidth = 384\nheight = 384\nn_stars = 60\nseed = 3\n\
    [[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\", \"epsf\"]\n\
    [[stage]]\nstage = \"match\"\n[[stage]]\nstage = \"plate\"\norder = 2\n\
    [[stage]]\nstage = \"premium\"\ng_max = 18.0\n\
    [instrument]\nscale_arcsec_per_px = 0.209\n";

fn finished_frames(out: &Path) -> usize {
    std::fs::read_dir(out.join("frames")).map_or(0, |d| {
        d.filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().join("frame.done.toml").is_file())
        })
        .count()
    })
}

/// `night.toml` run on one thread into `dir/out`, returned once `frames` frames are finished
/// (the run still going: else the test could not stop it half-way).
fn start_night(dir: &Path, out: &str, frames: usize) -> std::process::Child {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_astroplate"))
        .current_dir(dir)
        .args(["run", "night.toml", "--out", out, "--threads", "1"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while finished_frames(&dir.join(out)) < frames {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be stopped"
        );
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no frame finished"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

/// The acceptance: kill -9 half-way, then `--resume`: every product is byte-identical to an
/// uninterrupted run's; run.log too, but for the lines that say a lock was taken over and how
/// many frames were reused.
#[test]
fn a_run_killed_half_way_resumes_to_the_products_of_an_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("night.toml"), NIGHT).unwrap();
    let o = astroplate(dir.path(), &["run", "night.toml", "--out", "run_whole"]);
    assert!(o.status.success(), "{}", stderr(&o));

    let cut = dir.path().join("run_cut");
    let mut child = start_night(dir.path(), "run_cut", 2);
    child.kill().unwrap(); // SIGKILL: nothing is cleaned up.
    child.wait().unwrap();
    let done = finished_frames(&cut);
    assert!((2..6).contains(&done), "{done} frames done when killed");
    assert!(!cut.join("premium.csv").exists());

    let o = astroplate(
        dir.path(),
        &["run", "night.toml", "--out", "run_cut", "--resume"],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    let whole = dir.path().join("run_whole");
    let (a, b) = (files(&whole), files(&cut));
    let names = |v: &[(String, PathBuf)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b));
    for ((rel, pa), (_, pb)) in a.iter().zip(&b) {
        let (x, y) = (std::fs::read(pa).unwrap(), std::fs::read(pb).unwrap());
        if rel == "run.log" {
            let text = |b: Vec<u8>, name: &str| String::from_utf8(b).unwrap().replace(name, "OUT");
            let (x, y) = (text(x, "run_whole"), text(y, "run_cut"));
            let kept: String = y
                .lines()
                .filter(|l| !l.starts_with("lock: ") && !l.starts_with("resume: "))
                .map(|l| format!("{l}\n"))
                .collect();
            assert_eq!(x, kept, "run.log");
            let reused =
                format!("resume: {done} of 6 frames taken from the earlier run's products");
            assert!(y.contains(&reused), "{y}");
            assert!(y.contains("lock: taken over from process"), "{y}");
        } else {
            assert!(x == y, "{rel} differs from the uninterrupted run's");
        }
    }
    assert!(!cut.join(".astroplate.lock").exists());
    let o = astroplate(dir.path(), &["run", "night.toml", "--out", "run_cut"]);
    assert_one_line_failure(&o, &["run_cut", "--resume"]);
}

/// A rerun into a folder with products is refused unless `--force`; `--force` keeps what is no
/// product; an input among the products is refused even then; `--resume` of another
/// configuration is refused.
#[test]
fn the_output_folder_is_never_overwritten_unasked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("p.toml"),
        "[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 1\nwidth = 64\nheight = 64\nn_stars = 5\n",
    )
    .unwrap();
    let o = astroplate(d, &["simulate", "p.toml", "--out", "o"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(d.join("o/notes.txt"), "mine").unwrap();
    let o = astroplate(d, &["simulate", "p.toml", "--out", "o"]);
    assert_one_line_failure(&o, &["o: holds the products of an earlier run", "--force"]);
    let o = astroplate(d, &["simulate", "p.toml", "--out", "o", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(d.join("o/notes.txt")).unwrap(),
        "mine"
    );

    let changed = std::fs::read_to_string(d.join("p.toml")).unwrap() + "seed = 9\n";
    std::fs::write(d.join("p.toml"), changed).unwrap();
    let o = astroplate(d, &["run", "p.toml", "--out", "o", "--resume"]);
    assert_one_line_failure(&o, &["pipeline.resolved.toml", "another configuration"]);

    // A centroid table named like a product, in the output folder: never overwritten.
    std::fs::write(
        d.join("l.toml"),
        "[[stage]]\nstage = \"load_centers\"\npath = \"o/centers.csv\"\n[output]\ndir = \"o\"\n",
    )
    .unwrap();
    std::fs::write(d.join("o/centers.csv"), "frame,x,y,flux\n1,10,10,100\n").unwrap();
    let o = astroplate(d, &["run", "l.toml", "--force"]);
    assert_one_line_failure(&o, &["o/centers.csv", "the run's product `centers.csv`"]);
    assert!(d.join("o/centers.csv").is_file());
}

/// SIGINT: the frames in progress finish, no new one starts, the run says what it kept and how
/// to go on (exit status 130), leaves no lock or temporary file, and `--resume` finishes it.
#[test]
fn an_interrupted_run_keeps_its_finished_frames_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("night.toml"), NIGHT).unwrap();
    let out = dir.path().join("o");
    let child = start_night(dir.path(), "o", 1);
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let last = err.lines().last().unwrap_or("");
    let done = finished_frames(&out);
    assert!((1..6).contains(&done), "{done} frames done");
    let want = format!(
        "interrupted: {done} of 6 frames finished and kept in o; `--resume` finishes the run"
    );
    assert!(last.ends_with(&want), "{err}");
    let log = std::fs::read_to_string(out.join("run.log")).unwrap();
    assert!(log.trim_end().ends_with(&want), "{log}");
    let litter: Vec<_> = files(&out)
        .into_iter()
        .filter(|(rel, _)| rel.contains(".tmp") || rel.ends_with(".lock"))
        .collect();
    assert!(litter.is_empty(), "{litter:?}");
    let o = astroplate(dir.path(), &["run", "night.toml", "--out", "o", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("premium.csv").is_file());
}

/// A frame removed from under the frame list's glob since the earlier run leaves no products
/// behind on `--resume`: its folder goes, the others are reused, and the log says so.
#[test]
fn a_frame_that_left_the_frame_list_leaves_no_products_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    let sim = "[run]\nname = \"sim\"\n[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\n\
               frames = 3\nwidth = 256\nheight = 256\nn_stars = 30\nseed = 4\n";
    std::fs::write(dir.path().join("sim.toml"), sim).unwrap();
    let o = astroplate(dir.path(), &["run", "sim.toml", "--out", "s"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::create_dir(dir.path().join("raw")).unwrap();
    let mut names = Vec::new();
    // A run of simulate alone writes the frames at the top of its folder.
    for e in std::fs::read_dir(dir.path().join("s")).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.ends_with(".fits") {
            std::fs::copy(e.path(), dir.path().join("raw").join(&n)).unwrap();
            names.push(n);
        }
    }
    names.sort();
    assert_eq!(names.len(), 3);
    let reduce = "[run]\nname = \"reduce\"\n[input]\nframes = [\"raw/*.fits\"]\n\
                  [[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\"]\n";
    std::fs::write(dir.path().join("reduce.toml"), reduce).unwrap();
    let o = astroplate(dir.path(), &["run", "reduce.toml", "--out", "o"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let gone = dir.path().join("o/frames").join(&names[2]);
    assert!(gone.join("centers.csv").is_file());
    std::fs::remove_file(dir.path().join("raw").join(&names[2])).unwrap();
    let o = astroplate(
        dir.path(),
        &["run", "reduce.toml", "--out", "o", "--resume"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!gone.exists(), "{} is still there", gone.display());
    for n in &names[..2] {
        assert!(
            dir.path()
                .join("o/frames")
                .join(n)
                .join("centers.csv")
                .is_file()
        );
    }
    let log = std::fs::read_to_string(dir.path().join("o/run.log")).unwrap();
    assert!(
        log.contains("resume: removed the products of 1 frames no longer among the inputs"),
        "{log}"
    );
    assert!(
        log.contains("resume: 2 of 2 frames taken from the earlier run's products"),
        "{log}"
    );
    let centers = std::fs::read_to_string(dir.path().join("o/centers.csv")).unwrap();
    assert!(
        !centers.contains(names[2].as_str()),
        "the removed frame's rows stay"
    );
}
