//! The listing `astroplate check` prints: every section and stage with its resolved values,
//! units and meanings.

use std::fmt::Write;

use super::{PipelineError, PipelineFile, keys};

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

fn section(out: &mut String, title: &str, doc_section: &str, value: &toml::Value) {
    let mut rows = Vec::new();
    flatten("", value, &mut rows);
    let _ = writeln!(out, "{title}");
    let unit_of = |unit: &str| {
        if unit.is_empty() {
            String::new()
        } else {
            format!(" [{unit}]")
        }
    };
    for (k, v) in &rows {
        if k == "stage" {
            continue;
        }
        match keys::describe(doc_section, k) {
            Some((unit, meaning)) => {
                let _ = writeln!(out, "  {k} = {v}{}  # {meaning}", unit_of(unit));
            }
            None => {
                let _ = writeln!(out, "  {k} = {v}");
            }
        }
    }
    // Optional keys without a value (no limit, the built-in column names, ...) are listed too,
    // except the simulator's, whose keys depend on the preset.
    if doc_section == "simulate" {
        return;
    }
    for (_, k, unit, meaning) in keys::KEYS.iter().filter(|(s, ..)| *s == doc_section) {
        let given = |r: &str| r == *k || r.strip_prefix(*k).is_some_and(|t| t.starts_with('.'));
        if !rows.iter().any(|(r, _)| given(r)) {
            let _ = writeln!(out, "  {k} (not set){}  # {meaning}", unit_of(unit));
        }
    }
}

/// The listing, in file order.
pub fn describe(file: &PipelineFile) -> Result<String, PipelineError> {
    let err = |e: toml::ser::Error| PipelineError::Invalid {
        path: file.source.clone(),
        message: format!("cannot list the resolved file: {e}"),
    };
    let mut out = String::new();
    let _ = writeln!(out, "{}: valid", file.source.display());
    for (key, value) in [
        ("run", toml::Value::try_from(&file.run)),
        ("input", toml::Value::try_from(&file.input)),
        ("instrument", toml::Value::try_from(&file.instrument)),
        ("catalog", toml::Value::try_from(&file.catalog)),
    ] {
        section(&mut out, &format!("[{key}]"), key, &value.map_err(err)?);
    }
    for (k, stage) in file.stages.iter().enumerate() {
        let title = format!("[[stage]] {} = {}", k + 1, stage.name());
        section(
            &mut out,
            &title,
            stage.name(),
            &toml::Value::try_from(stage).map_err(err)?,
        );
    }
    section(
        &mut out,
        "[output]",
        "output",
        &toml::Value::try_from(&file.output).map_err(err)?,
    );
    Ok(out)
}
