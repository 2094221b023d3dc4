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

/// Issue 15, unclear: `check` reads the catalogue and the centroid tables, so what `run` would
/// refuse at once is refused here, one line naming the file and row; `[instrument]` numbers
/// must be finite.
#[test]
fn check_reads_the_catalogue_and_centroid_tables_and_refuses_infinite_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("empty.csv"), "source_id,ra,dec,ref_epoch\n").unwrap();
    std::fs::write(d.join("c.csv"), "frame,x,y,flux\na,1,2,3\na,1,oops,3\n").unwrap();
    let check = |text: &str| {
        std::fs::write(d.join("p.toml"), text).unwrap();
        astroplate(d, &["check", "p.toml"])
    };
    let stage = "[[stage]]\nstage = \"load_centers\"\npath = \"c.csv\"\n";
    let o = check(stage);
    assert_one_line_failure(&o, &["stage `load_centers`", "c.csv line 3", "`y`", "oops"]);
    std::fs::write(d.join("c.csv"), "frame,x,y,flux\na,1,2,3\n").unwrap();
    let o = check(&format!(
        "[input]\ncatalog = \"empty.csv\"\n{stage}[[stage]]\nstage = \"match\"\n"
    ));
    assert_one_line_failure(&o, &["[input] catalog", "empty.csv", "no data rows"]);
    let o = check(&format!("[instrument]\nscale_arcsec_per_px = inf\n{stage}"));
    assert_one_line_failure(
        &o,
        &["[instrument] scale_arcsec_per_px must be a finite number > 0, got inf"],
    );
    let o = check(stage);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("# load_centers: 1 frames, 1 stars"));
}

/// Issue 15, unclear: an error inside a `[[stage]]` names the stage, the key and the key's line
/// (it pointed at the stage's first line); an unknown method is no "unknown stage".
#[test]
fn an_error_inside_a_stage_names_its_key_and_line() {
    let o = check_text("[[stage]]\nstage = \"detect\"\n\nthreshold_sigma = \"x\"\n");
    assert_one_line_failure(
        &o,
        &["p.toml: line 4: stage `detect`, key `threshold_sigma`: invalid type"],
    );
    let o = check_text(
        "[input]\nframes = [\"a.fits\"]\n[[stage]]\nstage = \"detect\"\n[[stage]]\nstage = \"center\"\nmethods = [\"gaus\"]\n",
    );
    assert_one_line_failure(
        &o,
        &["line 7: stage `center`, key `methods`: unknown variant `gaus`"],
    );
}
