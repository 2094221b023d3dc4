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

/// (key, value) of every non-table value in `v`, tables flattened with dots.
fn leaves_of(v: &toml::Value, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
    if let toml::Value::Table(t) = v {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(_) => leaves_of(v, &key, out),
                _ => out.push((key, v.clone())),
            }
        }
    }
}

/// Every key of every section and stage, with its default value.
pub(crate) fn all_default_keys() -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut push = |section: &str, v: toml::Value| {
        let mut leaves = Vec::new();
        leaves_of(&v, "", &mut leaves);
        for (k, _) in leaves {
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
        e.contains("inverse")
            && e.contains("`inverse_variance`")
            && e.contains("stage `plate`, key `weights`")
            && !e.contains("unknown stage"),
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

/// A premium reference that the center stage does not run is refused by `check`, naming the
/// methods it does run.
#[test]
fn premium_reference_must_be_a_method_of_the_run() {
    let text = |reference: &str| {
        format!(
            "[input]\nframes = [\"a.fits\"]\ncatalog = \"Cargo.toml\"\n[[stage]]\nstage = \"detect\"\n\
             [[stage]]\nstage = \"center\"\nmethods = [\"gauss\", \"wgauss\"]\n[[stage]]\nstage = \"match\"\n\
             [[stage]]\nstage = \"plate\"\n[[stage]]\nstage = \"premium\"\nreference = \"{reference}\"\n"
        )
    };
    let e = refusal(&text("epsf"));
    assert!(
        e.contains(
            "stage `premium`: reference \"epsf\" is not a method of this run (gauss, wgauss)"
        ),
        "{e}"
    );
    parse(&text("wgauss")).unwrap();
    // load_centers' method is `loaded`.
    let loaded = |reference: &str| {
        format!(
            "[input]\nframes = [\"a.fits\"]\ncatalog = \"Cargo.toml\"\n[[stage]]\nstage = \"load_centers\"\n\
             path = \"Cargo.toml\"\n[[stage]]\nstage = \"match\"\n[[stage]]\nstage = \"plate\"\n\
             [[stage]]\nstage = \"premium\"\nreference = \"{reference}\"\n"
        )
    };
    let e = refusal(&loaded("gauss"));
    assert!(
        e.contains("reference \"gauss\" is not a method of this run (loaded)"),
        "{e}"
    );
    parse(&loaded("loaded")).unwrap();
}

/// Issue 15: the keys that size an allocation, a loop count or a window have a range in
/// params_check::RANGES, every range names a documented key, and every default lies in it.
#[test]
fn range_table_covers_the_sizing_keys() {
    use crate::params_check::{RANGES, range};
    for (section, key, lo, hi) in RANGES {
        assert!(
            keys::describe(section, key).is_some(),
            "range of an undocumented key {section}.{key}"
        );
        assert!(lo <= hi, "{section}.{key}");
    }
    // Integer keys of the reducing stages are counts: each needs a range unless listed here
    // with why it cannot size anything.
    let not_sizes = [
        ("match", "plate_order"),         // 1..=4, refused by the match's own check
        ("plate", "order"),               // 1..=4, refused by the plate's own check
        ("premium", "min_pairs_per_bin"), // a threshold on counts
        ("premium", "min_frames"),        // a threshold on counts
        ("detect", "min_area_px"),        // a threshold on a segment's area
        ("center", "epsf.min_stars"),     // a threshold on the sampling stars
        ("match", "min_matches"),         // a threshold on the matches
        ("experiment", "seed"),           // a seed
    ];
    let mut missing = Vec::new();
    for stage in config::Stage::defaults() {
        let section = stage.name();
        let mut leaves = Vec::new();
        leaves_of(&toml::Value::try_from(&stage).unwrap(), "", &mut leaves);
        for (key, value) in leaves {
            let v = match value {
                toml::Value::Integer(n) => n as f64,
                toml::Value::Float(x) => x,
                _ => continue,
            };
            if let Some((lo, hi)) = range(section, &key) {
                assert!(
                    v >= lo && v <= hi,
                    "default {section}.{key} = {v} outside its range"
                );
            }
            if section != "simulate"
                && value.is_integer()
                && range(section, &key).is_none()
                && !not_sizes.contains(&(section, key.as_str()))
            {
                missing.push(format!("{section}.{key}"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "integer keys without a range: {missing:?}"
    );
    for (section, key) in [
        ("detect", "mesh_px"),
        ("detect", "mesh_filter"),
        ("center", "epsf.ovs"),
        ("center", "epsf.fit_radius_sigma"),
        ("center", "fit_radius_sigma"),
        ("center", "max_iter"),
        ("center", "max_rebuilds"),
        ("match", "n_brightest"),
    ] {
        assert!(
            range(section, key).is_some(),
            "{section}.{key}: a crash of issue 15"
        );
    }
}

/// The smallest input and stage list a pipeline file needs.
const DETECT: &str = "[input]\nframes = [\"f.fits\"]\n[[stage]]\nstage = \"detect\"\n";

#[test]
fn instrument_pointing_is_refused_off_the_sky() {
    for (text, key) in [
        ("[instrument]\ndec_deg = 120.0\n", "dec_deg"),
        ("[instrument]\nra_deg = 361.0\n", "ra_deg"),
        ("[instrument]\ndec_deg = \"-91:00:00\"\n", "dec_deg"),
        ("[instrument]\nra_deg = \"99:99:99\"\n", "ra_deg"),
    ] {
        let e = refusal(&format!("{text}{DETECT}"));
        assert!(e.contains("[instrument]") && e.contains(key), "{text}: {e}");
    }
    let f = parse(&format!(
        "[instrument]\nra_deg = \"06:09:00\"\ndec_deg = \"+24:20:00\"\n{DETECT}"
    ))
    .unwrap();
    let (a, d) = f.instrument_pointing_deg().unwrap();
    assert!((a.unwrap() - 92.25).abs() < 1e-12 && (d.unwrap() - (24.0 + 1.0 / 3.0)).abs() < 1e-12);
}

/// `[instrument]` ra_deg/dec_deg override the header's pointing (a header's RA/DEC can be the
/// object's, not the frame's), as the key table says.
#[test]
fn instrument_pointing_overrides_the_header() {
    use crate::image::{Card, CardValue, Header, Image};
    let header = Header::from_cards(vec![
        Card::new("RA", CardValue::Float(10.0), ""),
        Card::new("DEC", CardValue::Float(20.0), ""),
    ]);
    let image = Image {
        width: 16,
        height: 16,
        data: vec![0.0; 256],
        mask: Vec::new(),
    };
    let context = |text: &str| {
        let f = parse(&format!("{text}{DETECT}")).unwrap();
        let plan = plan::Plan::resolve(&f, None, std::path::PathBuf::from("parts")).unwrap();
        context::FrameContext::new(Path::new("f.fits"), &header, &image, &plan).unwrap()
    };
    let deg = |c: &context::FrameContext| {
        let (a, d) = c.pointing_rad.unwrap();
        (a.to_degrees(), d.to_degrees())
    };
    let (a, d) = deg(&context(""));
    assert!(
        (a - 10.0).abs() < 1e-9 && (d - 20.0).abs() < 1e-9,
        "{a} {d}"
    );
    let (a, d) = deg(&context("[instrument]\nra_deg = 30.0\ndec_deg = -5.0\n"));
    assert!((a - 30.0).abs() < 1e-9 && (d + 5.0).abs() < 1e-9, "{a} {d}");
}
