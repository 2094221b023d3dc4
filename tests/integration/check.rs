use crate::support::*;

#[test]
fn every_shipped_pipeline_checks() {
    let dir = root().join("pipelines");
    let mut files: Vec<_> = walk(&dir);
    files.sort();
    assert!(!files.is_empty());
    for f in files {
        let o = astroplate(&root(), &["check", f.to_str().unwrap()]);
        assert!(o.status.success(), "{}: {}", f.display(), stderr(&o));
        let listing = String::from_utf8_lossy(&o.stdout);
        assert!(listing.contains("[[stage]] 1 = "), "{listing}");
    }
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
    out
}

fn check_text(text: &str) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("p.toml");
    std::fs::write(&f, text).unwrap();
    astroplate(dir.path(), &["check", "p.toml"])
}

#[test]
fn misspelt_key_is_one_line_naming_it() {
    let o =
        check_text("[input]\nframes = [\"a.fits\"]\n\n[[stage]]\nstage = \"premium\"\ng_mx = 14\n");
    assert_one_line_failure(&o, &["p.toml", "g_mx", "line"]);
}

#[test]
fn unknown_stage_is_one_line_naming_it() {
    let o = check_text("[[stage]]\nstage = \"centre\"\n");
    assert_one_line_failure(&o, &["p.toml", "unknown stage `centre`"]);
}

#[test]
fn stage_out_of_order_is_one_line_saying_what_to_do() {
    let o = check_text("[input]\nframes = [\"a.fits\"]\n\n[[stage]]\nstage = \"premium\"\n");
    assert_one_line_failure(
        &o,
        &["p.toml", "`premium` needs plates: put `plate` before it"],
    );
}
