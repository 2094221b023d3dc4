//! Which key of which `[[stage]]` a parse error is about. The stages are an internally tagged
//! enum, whose deserializer buffers each table: its errors lose the key's span and name and point
//! at the stage's first line. Each key is tried alone with the stage's name to find the culprit.

use super::config::Stage;

/// `line L: stage `name`, key `key`: message` for the first key of the first stage that does
/// not deserialize; None when no single key explains the error (it is then reported as is).
pub(super) fn explain(text: &str) -> Option<String> {
    let doc: toml::Table = text.parse().ok()?;
    let stages = doc.get("stage")?.as_array()?;
    for (k, st) in stages.iter().enumerate() {
        let t = st.as_table()?;
        if toml::Value::Table(t.clone()).try_into::<Stage>().is_ok() {
            continue;
        }
        let name = t.get("stage")?.as_str()?;
        for (key, value) in t.iter().filter(|(key, _)| key.as_str() != "stage") {
            // A sub-table (`[stage.epsf]`) key by key, so that the inner key is named.
            let inner: Vec<(Option<&str>, toml::Value)> = match value.as_table() {
                Some(sub) => sub
                    .iter()
                    .map(|(s, v)| {
                        let mut one = toml::Table::new();
                        one.insert(s.clone(), v.clone());
                        (Some(s.as_str()), toml::Value::Table(one))
                    })
                    .collect(),
                None => vec![(None, value.clone())],
            };
            for (sub, v) in inner {
                let mut one = toml::Table::new();
                one.insert("stage".into(), toml::Value::String(name.into()));
                one.insert(key.clone(), v);
                if let Err(e) = toml::Value::Table(one).try_into::<Stage>() {
                    let shown = sub.map_or(key.clone(), |s| format!("{key}.{s}"));
                    let line = key_line(text, k, key, sub)
                        .map_or(String::new(), |l| format!("line {l}: "));
                    let message = e.message().replace('\n', " ");
                    return Some(format!("{line}stage `{name}`, key `{shown}`: {message}"));
                }
            }
        }
    }
    None
}

/// The 1-based line of `key` (or of `sub` in the `[stage.key]` table) in the `k`-th `[[stage]]`.
fn key_line(text: &str, k: usize, key: &str, sub: Option<&str>) -> Option<usize> {
    let is_key = |line: &str, name: &str| {
        line.strip_prefix(name)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
    };
    let mut stage = None;
    let mut in_sub = false;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with("[[stage]]") {
            stage = Some(stage.map_or(0, |s: usize| s + 1));
            in_sub = false;
            continue;
        }
        if stage != Some(k) {
            continue;
        }
        if line.starts_with('[') {
            in_sub =
                line.trim_start_matches('[').trim_end_matches(']').trim() == format!("stage.{key}");
            continue;
        }
        match sub {
            None if !in_sub && is_key(line, key) => return Some(n + 1),
            Some(s) if in_sub && is_key(line, s) => return Some(n + 1),
            Some(s) if !in_sub && is_key(line, key) && line.contains(s) => return Some(n + 1),
            _ => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_and_its_line_are_named() {
        let text = "[run]\nname = \"x\"\n\n[[stage]]\nstage = \"simulate\"\npreset = \"ynao-1m-m35\"\n\
                    [[stage]]\nstage = \"detect\"\nthreshold_sigma = \"x\"\n";
        let m = explain(text).unwrap();
        assert!(
            m.starts_with("line 9: stage `detect`, key `threshold_sigma`: invalid type"),
            "{m}"
        );
        let text = "[[stage]]\nstage = \"center\"\nmethods = [\"gaus\"]\n";
        let m = explain(text).unwrap();
        assert!(
            m.starts_with("line 3: stage `center`, key `methods`: unknown variant `gaus`"),
            "{m}"
        );
        let text =
            "[[stage]]\nstage = \"center\"\nmethods = [\"epsf\"]\n[stage.epsf]\novs = \"four\"\n";
        let m = explain(text).unwrap();
        assert!(
            m.starts_with("line 5: stage `center`, key `epsf.ovs`: invalid type"),
            "{m}"
        );
        assert!(explain("[[stage]]\nstage = \"detect\"\n").is_none());
    }
}
