use std::path::Path;

use super::*;

fn parse(text: &str) -> Result<PipelineFile, PipelineError> {
    let f = PipelineFile::parse(text, Path::new("test.toml"))?;
    validate::validate(&f)?;
    Ok(f)
}

/// The message `parse` refuses `text` with.
fn refusal(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

fn keys_of(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    if let toml::Value::Table(t) = v {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(_) => keys_of(v, &key, out),
                _ => out.push(key),
            }
        }
    }
}

/// Every key of every section and stage, with its default value.
pub(crate) fn all_default_keys() -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut push = |section: &str, v: toml::Value| {
        let mut ks = Vec::new();
        keys_of(&v, "", &mut ks);
        for k in ks {
            if k != "stage" {
                out.push((section.to_string(), k));
            }
        }
    };
    push(
        "run",
        toml::Value::try_from(config::RunSection::default()).unwrap(),
    );
    push(
        "output",
        toml::Value::try_from(config::OutputSection::default()).unwrap(),
    );
    for stage in config::Stage::defaults() {
        push(stage.name(), toml::Value::try_from(&stage).unwrap());
    }
    out
}

#[test]
fn every_key_is_documented() {
    for (section, key) in all_default_keys() {
        assert!(
            keys::describe(&section, &key).is_some(),
            "undocumented key {section}.{key}: add it to pipeline/keys.rs"
        );
    }
}

const BEGIN: &str = "<!-- keys: generated from src/pipeline/keys.rs -->";
const END: &str = "<!-- end of keys -->";

/// docs/pipeline-format.md carries the generated key tables between two markers; run the tests
/// with ASTROPLATE_BLESS=1 to rewrite them after changing keys.rs.
#[test]
fn docs_page_has_the_current_key_tables() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/pipeline-format.md");
    let page = std::fs::read_to_string(path).unwrap();
    let (head, rest) = page.split_once(BEGIN).expect("begin marker");
    let (_, tail) = rest.split_once(END).expect("end marker");
    let fresh = format!("{head}{BEGIN}\n{}{END}{tail}", keys::markdown());
    if std::env::var_os("ASTROPLATE_BLESS").is_some() {
        std::fs::write(path, &fresh).unwrap();
    } else {
        assert!(
            page == fresh,
            "docs/pipeline-format.md is stale: rerun the tests with ASTROPLATE_BLESS=1"
        );
    }
}

#[test]
fn unknown_key_names_the_key_and_line() {
    let e = refusal("[run]\nname = \"x\"\nnmae = 3\n");
    assert!(
        e.contains("test.toml") && e.contains("nmae") && e.contains("line 3"),
        "{e}"
    );
    assert!(!e.contains('\n'));
}

#[test]
fn unknown_stage_is_named() {
    let e = refusal("[[stage]]\nstage = \"centre\"\n");
    assert!(e.contains("centre"), "{e}");
    assert!(!e.contains('\n'));
}

#[test]
fn a_bad_enum_value_inside_a_stage_is_not_called_an_unknown_stage() {
    let e = refusal("[[stage]]\nstage = \"plate\"\nweights = \"inverse\"\n");
    assert!(
        e.contains("inverse") && e.contains("`inverse_variance`") && !e.contains("stage `"),
        "{e}"
    );
    let e = refusal("[[stage]]\nstage = \"centre\"\n");
    assert!(e.contains("unknown stage `centre`"), "{e}");
}

#[test]
fn stage_out_of_order_says_what_to_do() {
    let e = refusal("[input]\nframes = [\"a.fits\"]\n[[stage]]\nstage = \"premium\"\n");
    assert!(
        e.contains("`premium` needs plates: put `plate` before it"),
        "{e}"
    );
}
