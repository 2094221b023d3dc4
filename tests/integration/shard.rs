//! Issue 16, runs larger than one machine: `run --shard K/N` and `merge` give the products of
//! the unsharded run (docs/cluster.md), and a merge of shards that do not belong together is
//! refused in one line.

use std::path::{Path, PathBuf};

use crate::support::*;

/// Every file below `dir` by its path relative to `dir`, run.log with `dir` replaced by `OUT`
/// and without the line that names the shards.
fn products(dir: &Path) -> Vec<(String, Vec<u8>)> {
    files(dir)
        .into_iter()
        .map(|(rel, p)| {
            let mut bytes = std::fs::read(&p).unwrap();
            if rel == "run.log" {
                let text = String::from_utf8(bytes).unwrap();
                bytes = text
                    .replace(dir.to_str().unwrap(), "OUT")
                    .lines()
                    .filter(|l| !l.starts_with("merge: "))
                    .map(|l| format!("{l}\n"))
                    .collect::<String>()
                    .into_bytes();
            }
            (rel, bytes)
        })
        .collect()
}

fn assert_same_products(whole: &Path, merged: &Path) {
    let (a, b) = (products(whole), products(merged));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b));
    for ((rel, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{rel} differs from the unsharded run's:\n{}",
            String::from_utf8_lossy(y)
        );
    }
}

/// `argv` run in `dir`, successfully.
fn ok(dir: &Path, argv: &[&str]) {
    let o = astroplate(dir, argv);
    assert!(o.status.success(), "{argv:?}: {}", stderr(&o));
}

/// The acceptance: the demo night in three shards, run at once as an array job's tasks would
/// be, then merged: every product byte-identical to the unsharded run's.
#[test]
fn the_demo_night_in_three_shards_merges_to_the_unsharded_products() {
    let whole = demo_run();
    let dir = tempfile::tempdir().unwrap();
    let parts: Vec<PathBuf> = (1..=3).map(|k| dir.path().join(format!("p{k}"))).collect();
    let tasks: Vec<std::process::Child> = parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            std::process::Command::new(env!("CARGO_BIN_EXE_astroplate"))
                .current_dir(root())
                .args(["run", "pipelines/demo.toml", "--threads", "1", "--shard"])
                .arg(format!("{}/3", i + 1))
                .arg("--out")
                .arg(p)
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for t in tasks {
        let o = t.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for p in &parts {
        assert!(p.join("shard.toml").is_file());
        assert!(
            !p.join("centers.csv").exists(),
            "a shard writes no run product"
        );
    }
    let merged = dir.path().join("merged");
    let mut argv = vec!["merge".to_string()];
    argv.extend(parts.iter().rev().map(|p| p.to_string_lossy().into_owned()));
    argv.extend(["--out".into(), merged.to_string_lossy().into_owned()]);
    ok(
        &root(),
        &argv.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert_same_products(whole, &merged);
    let log = std::fs::read_to_string(merged.join("run.log")).unwrap();
    assert!(log.contains("merge: 8 frames from 3 shards"), "{log}");
}

/// Three small frames, the last not a FITS file, reduced by detection and Gaussian centres.
fn three_frames(d: &Path) {
    std::fs::write(
        d.join("sim.toml"),
        "[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\nframes = 3\nwidth = 256\n\
         height = 256\nn_stars = 30\nseed = 4\n",
    )
    .unwrap();
    ok(d, &["simulate", "sim.toml", "--out", "s"]);
    std::fs::create_dir(d.join("raw")).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(d.join("s"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".fits"))
        .collect();
    names.sort();
    for n in &names[..2] {
        std::fs::copy(d.join("s").join(n), d.join("raw").join(n)).unwrap();
    }
    std::fs::write(d.join("raw").join(&names[2]), "not a FITS file").unwrap();
    std::fs::write(
        d.join("reduce.toml"),
        "[run]\nname = \"three\"\non_frame_error = \"skip\"\n[input]\nframes = [\"raw/*.fits\"]\n\
         [[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gauss\"]\n",
    )
    .unwrap();
}

/// A frame that failed in its shard is failed in the merged run as in the unsharded one; shards
/// that are missing, repeated, unfinished, from other inputs or under the output folder are
/// refused, naming the folder.
#[test]
fn a_merge_keeps_failed_frames_and_refuses_shards_that_do_not_belong() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    three_frames(d);
    ok(d, &["run", "reduce.toml", "--out", "whole"]);
    ok(d, &["run", "reduce.toml", "--shard", "1/2", "--out", "p1"]);
    ok(d, &["run", "reduce.toml", "--shard", "2/2", "--out", "p2"]);
    let record = std::fs::read_to_string(d.join("p2/shard.toml")).unwrap();
    assert!(record.contains("[[failed]]"), "{record}");
    ok(d, &["merge", "p1", "p2", "--out", "m"]);
    assert_same_products(&d.join("whole"), &d.join("m"));

    let o = astroplate(d, &["merge", "p1", "--out", "m1"]);
    assert_one_line_failure(&o, &["p1", "shard 2/2 is missing"]);
    let o = astroplate(d, &["merge", "p1", "p1", "p2", "--out", "m1"]);
    assert_one_line_failure(&o, &["shard 1/2 is also in p1"]);
    let o = astroplate(d, &["merge", "p1", "p2", "--out", "p2", "--force"]);
    assert_one_line_failure(&o, &["p2", "holds shard 2/2"]);
    assert!(d.join("p2/shard.toml").is_file());
    let o = astroplate(d, &["merge", "p1", "p2", "--out", "m"]);
    assert_one_line_failure(&o, &["m: holds the products of an earlier run", "--force"]);
    let o = astroplate(d, &["run", "reduce.toml", "--shard", "3/2"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("K/N"), "{}", stderr(&o));

    // A frame changed since its shard ran: its products no longer vouch for it.
    let first = std::fs::read_dir(d.join("raw"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .min()
        .unwrap();
    let mut bytes = std::fs::read(&first).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&first, bytes).unwrap();
    let o = astroplate(d, &["merge", "p1", "p2", "--out", "m2"]);
    assert_run_failure(&o, &["merge: frame", "run shard 1/2 again"]);

    std::fs::remove_file(d.join("p2/shard.toml")).unwrap();
    let o = astroplate(d, &["merge", "p1", "p2", "--out", "m3"]);
    assert_one_line_failure(&o, &["p2", "no finished shard", "--resume"]);
}
