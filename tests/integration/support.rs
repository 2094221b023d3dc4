use std::path::{Path, PathBuf};
use std::process::Output;

/// The crate root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the built `astroplate` binary with `args` in `dir`.
pub fn astroplate(dir: &Path, args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_astroplate"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the astroplate binary runs")
}

/// The shipped demo (`pipelines/demo.toml`) run once per test binary, on two threads, into
/// `target/tmp/demo-run`: the golden test and the shard test both compare with it.
pub fn demo_run() -> &'static Path {
    static RUN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo-run");
        let _ = std::fs::remove_dir_all(&out);
        let o = astroplate(
            &root(),
            &[
                "run",
                "pipelines/demo.toml",
                "--out",
                out.to_str().unwrap(),
                "--threads",
                "2",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        out
    })
}

/// Every file below `dir`, by its path relative to `dir`.
pub fn files(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                v.push((rel, p));
            }
        }
    }
    v.sort();
    v
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts a failure with exactly one line on stderr that contains every one of `parts`.
pub fn assert_one_line_failure(o: &Output, parts: &[&str]) {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr: {err}"
    );
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line on stderr, got: {err}");
    for p in parts {
        assert!(
            lines[0].contains(p),
            "stderr line lacks {p:?}: {}",
            lines[0]
        );
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// Asserts a failed run whose last stderr line (the cause) contains every one of `parts`;
/// per-frame progress and warning lines may precede it.
pub fn assert_run_failure(o: &Output, parts: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "expected failure; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let last = err.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
    for p in parts {
        assert!(last.contains(p), "last stderr line lacks {p:?}: {last}");
    }
}

/// The rows of a CSV product, each as column name -> text.
pub fn read_csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            h.iter()
                .zip(rec.unwrap().iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}
