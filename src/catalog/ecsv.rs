//! ECSV (astropy's Enhanced CSV, format 1.0): `# `-prefixed YAML header, then delimited text.
//!
//! Only the parts of the YAML that matter here are read: `delimiter` and the `datatype` list (name,
//! datatype, unit), in block or flow style, flow mappings wrapped over lines included; the rest
//! (`meta`, `schema`, a column's `description`, `subtype`, `format`) is passed over. Empty fields are masked values and `nan` is a float null.

use std::path::Path;

use super::csv_reader::read_delimited;
use super::table::RowSink;
use super::table::{ColumnInfo, Kind, read_text};
use super::{Error, Syntax};

/// One entry of the `datatype` list.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct EcsvColumn {
    pub name: String,
    pub datatype: String,
    pub unit: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EcsvHeader {
    pub delimiter: u8,
    pub columns: Vec<EcsvColumn>,
}

pub(crate) fn read_ecsv(path: &Path, sink: &mut dyn RowSink) -> Result<(), Error> {
    let text = read_text(path)?;
    let (header, body_offset, header_lines) =
        split_header(&text).map_err(|message| Error::Format {
            path: path.to_path_buf(),
            message: message.0,
        })?;
    let header = parse_header(&header).map_err(|message| Error::Format {
        path: path.to_path_buf(),
        message: format!("ECSV header: {message}"),
    })?;
    let declared: Vec<ColumnInfo> = header
        .columns
        .iter()
        .map(|c| ColumnInfo {
            name: c.name.clone(),
            unit: c.unit.clone(),
            kind: Kind::from_ecsv(&c.datatype),
        })
        .collect();
    read_delimited(
        path,
        sink,
        &text.as_bytes()[body_offset..],
        header.delimiter,
        header_lines as u64,
        declared,
    )
}

/// The YAML text (prefix removed), the byte offset of the first non-header line and the header's line count.
fn split_header(text: &str) -> Result<(String, usize, usize), Syntax> {
    let mut yaml = String::new();
    let mut offset = 0;
    let mut lines = 0;
    for line in text.split_inclusive('\n') {
        let l = line.trim_end_matches(['\n', '\r']);
        if !l.starts_with('#') {
            break;
        }
        if lines == 0 && !l.starts_with("# %ECSV") {
            return Err(Syntax::new("first line is not '# %ECSV <version>'"));
        }
        if lines > 0 {
            let body = l
                .strip_prefix("# ")
                .unwrap_or_else(|| l.trim_start_matches('#'));
            yaml.push_str(body);
            yaml.push('\n');
        }
        offset += line.len();
        lines += 1;
    }
    if lines == 0 {
        return Err(Syntax::new("no '# %ECSV' header"));
    }
    Ok((yaml, offset, lines))
}

fn indent_of(s: &str) -> usize {
    s.len() - s.trim_start_matches(' ').len()
}

/// Removes YAML single or double quotes.
fn unquote(v: &str) -> String {
    let v = v.trim();
    if v.len() >= 2 && v.starts_with('\'') && v.ends_with('\'') {
        v[1..v.len() - 1].replace("''", "'")
    } else if v.len() >= 2 && v.starts_with('"') && v.ends_with('"') {
        v[1..v.len() - 1].replace("\\\"", "\"")
    } else {
        v.to_string()
    }
}

/// Splits `key: value` (value may be empty).
fn key_value(s: &str) -> Option<(&str, &str)> {
    let (k, v) = s.split_once(':')?;
    let k = k.trim();
    if k.is_empty() || k.contains(' ') && !k.starts_with(['\'', '"']) {
        return None;
    }
    Some((k, v.trim()))
}

/// The characters of `s` outside YAML quoted scalars, with their byte offsets. A quote opens a
/// scalar only where one can start (after `{`, `[`, `,`, `:` or at the beginning), so the
/// apostrophe of a plain `RefCat2's name` opens nothing; `''` inside single quotes is one quote.
fn unquoted(s: &str) -> Vec<(usize, char)> {
    let mut out = Vec::new();
    let mut quote = None::<char>;
    let mut prev = None::<char>;
    let mut it = s.char_indices().peekable();
    while let Some((i, c)) = it.next() {
        match quote {
            Some('\'') if c == '\'' => {
                if it.peek().is_some_and(|&(_, n)| n == '\'') {
                    it.next();
                } else {
                    quote = None;
                }
            }
            Some('"') if c == '\\' => {
                it.next();
            }
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if (c == '\'' || c == '"')
                && matches!(prev, None | Some('{' | '[' | ',' | ':')) =>
            {
                quote = Some(c)
            }
            None => out.push((i, c)),
        }
        if quote.is_none() && !c.is_whitespace() {
            prev = Some(c);
        }
    }
    out
}

/// Bracket depth left open at the end of `s`, outside quotes.
fn open_depth(s: &str) -> i32 {
    unquoted(s).iter().fold(0, |d, &(_, c)| match c {
        '{' | '[' => d + 1,
        '}' | ']' => d - 1,
        _ => d,
    })
}

/// Splits a flow mapping body on top-level commas, respecting quotes and nested brackets.
fn split_flow(body: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0i32, 0);
    for (i, c) in unquoted(body) {
        match c {
            '{' | '[' => depth += 1,
            '}' | ']' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&body[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&body[start..]);
    parts
}

fn set_key(col: &mut EcsvColumn, k: &str, v: &str) {
    match k {
        "name" => col.name = unquote(v),
        "datatype" => col.datatype = unquote(v),
        "unit" => col.unit = Some(unquote(v)).filter(|u| !u.is_empty()),
        _ => {}
    }
}

/// The header's lines with each flow collection that YAML's dumper wrapped over several lines
/// (astropy does so past 120 characters, mostly in long descriptions) joined into its first line;
/// each with its first line's index.
fn logical_lines(yaml: &str) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut open = 0;
    for (n, raw) in yaml.lines().enumerate() {
        match out.last_mut() {
            Some((_, line)) if open > 0 => {
                line.push(' ');
                line.push_str(raw.trim());
            }
            _ => out.push((n, raw.to_string())),
        }
        open = open_depth(&out.last().expect("just pushed").1);
    }
    out
}

pub(crate) fn parse_header(yaml: &str) -> Result<EcsvHeader, Syntax> {
    let mut delimiter = b' ';
    let mut columns: Vec<EcsvColumn> = Vec::new();
    let mut in_datatype = false;
    // Indentation of the keys of the current block-style entry.
    let mut item_key_indent: Option<usize> = None;
    for (n, raw) in logical_lines(yaml) {
        let raw = raw.as_str();
        if raw.trim().is_empty() || raw.trim_start().starts_with('#') {
            continue;
        }
        let ind = indent_of(raw);
        let line = raw.trim();
        if ind == 0 && !line.starts_with('-') {
            in_datatype = false;
            item_key_indent = None;
            if let Some((k, v)) = key_value(line) {
                match k {
                    "delimiter" => {
                        let d = unquote(v);
                        delimiter = match d.as_str() {
                            "," => b',',
                            " " => b' ',
                            _ => {
                                return Err(Syntax::new(format!(
                                    "line {}: unsupported delimiter '{d}'",
                                    n + 2
                                )));
                            }
                        };
                    }
                    "datatype" => in_datatype = true,
                    _ => {}
                }
            }
            continue;
        }
        if !in_datatype {
            continue;
        }
        if let Some(rest) = line.strip_prefix('-') {
            let rest = rest.trim();
            let mut col = EcsvColumn::default();
            item_key_indent = None;
            if let Some(body) = rest.strip_prefix('{') {
                let body = body.strip_suffix('}').ok_or_else(|| {
                    Syntax::new(format!("line {}: unterminated flow mapping", n + 2))
                })?;
                for part in split_flow(body) {
                    if let Some((k, v)) = key_value(part) {
                        set_key(&mut col, k, v);
                    }
                }
            } else if !rest.is_empty() {
                if let Some((k, v)) = key_value(rest) {
                    set_key(&mut col, k, v);
                }
                item_key_indent = Some(ind + (line.len() - rest.len()));
            }
            columns.push(col);
            continue;
        }
        let Some(col) = columns.last_mut() else {
            continue;
        };
        let key_indent = *item_key_indent.get_or_insert(ind);
        if ind == key_indent
            && let Some((k, v)) = key_value(line)
        {
            set_key(col, k, v);
        }
    }
    if columns.is_empty() {
        return Err(Syntax::new("no 'datatype' column list"));
    }
    if let Some((i, _)) = columns.iter().enumerate().find(|(_, c)| c.name.is_empty()) {
        return Err(Syntax::new(format!("datatype entry {} has no name", i + 1)));
    }
    Ok(EcsvHeader { delimiter, columns })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_and_flow_styles() {
        let yaml = "---\ndatatype:\n- {name: source_id, datatype: int64}\n- {name: ra, unit: deg, datatype: float64, \
                    description: 'Right ascension, ICRS'}\n-\n  name: pmra\n  datatype: float64\n  unit: mas / yr\n  \
                    meta:\n    name: not_me\n- name: g\n  datatype: float32\nmeta: {epoch: 1}\nschema: astropy-2.0\n";
        let h = parse_header(yaml).unwrap();
        assert_eq!(h.delimiter, b' ');
        let names: Vec<&str> = h.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["source_id", "ra", "pmra", "g"]);
        assert_eq!(h.columns[1].unit.as_deref(), Some("deg"));
        assert_eq!(h.columns[2].unit.as_deref(), Some("mas / yr"));
        assert_eq!(h.columns[3].datatype, "float32");
        assert!(parse_header("delimiter: ','\n").is_err());
        assert!(parse_header("delimiter: ';'\ndatatype:\n- {name: a, datatype: int64}\n").is_err());
    }
}
