use crate::support::*;

#[test]
fn missing_pipeline_file_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let o = astroplate(dir.path(), &["run", "nope.toml"]);
    assert_one_line_failure(&o, &["nope.toml", "cannot read"]);
}
