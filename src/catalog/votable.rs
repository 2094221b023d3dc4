//! IVOA VOTable (1.1-1.4): the first TABLE, with TABLEDATA, BINARY or BINARY2 serialisation (base64
//! STREAM inside the file). Nulls: empty TD, NaN, the FIELD's `VALUES null`, and BINARY2's null bit mask.
//! The epoch of the positions comes from the COOSYS the `ra` FIELD references (or the only one), or from a
//! `RELEASE` PARAM/INFO ("Gaia DR3").

use std::path::Path;

use super::params::DataRelease;
use super::table::{self, Cell, ColumnInfo, Kind, RowSink};
use super::xml::{Event, Tokenizer};
use super::{Error, Syntax};

#[derive(Debug, Clone, Default)]
struct VoField {
    name: String,
    datatype: String,
    arraysize: Option<String>,
    unit: Option<String>,
    coosys_ref: Option<String>,
    null: Option<String>,
}

impl VoField {
    fn kind(&self) -> Kind {
        let scalar = self.arraysize.as_deref().is_none_or(|a| a.trim() == "1");
        match self.datatype.as_str() {
            "char" | "unicodeChar" => Kind::Text,
            "boolean" | "bit" => Kind::Bool,
            _ if !scalar => Kind::Array,
            "unsignedByte" | "short" | "int" | "long" => Kind::Integer,
            "float" | "double" => Kind::Float,
            _ => Kind::Array,
        }
    }

    fn null_int(&self) -> Option<i64> {
        self.null.as_deref().and_then(|n| n.trim().parse().ok())
    }
}

fn attr<'e>(attrs: &'e [(&str, String)], name: &str) -> Option<&'e str> {
    attrs
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case(name))
        .map(|(_, v)| v.as_str())
}

/// "J2016.0" or "2016.0" -> 2016.0; Besselian epochs are not Gaia's and give None.
fn parse_epoch(s: &str) -> Option<f64> {
    let t = s.trim();
    let t = t.strip_prefix('J').unwrap_or(t);
    if t.starts_with('B') {
        return None;
    }
    t.parse().ok()
}

fn parse_release(s: &str) -> Option<DataRelease> {
    let u = s.to_ascii_uppercase();
    if u.contains("EDR3") {
        Some(DataRelease::Edr3)
    } else if u.contains("DR3") {
        Some(DataRelease::Dr3)
    } else if u.contains("DR2") {
        Some(DataRelease::Dr2)
    } else {
        None
    }
}

pub(crate) fn read_votable(path: &Path, sink: &mut dyn RowSink) -> Result<(), Error> {
    let text = table::read_text(path)?;
    let fmt = |message: String| Error::Format {
        path: path.to_path_buf(),
        message: format!("VOTable: {message}"),
    };
    let mut tok = Tokenizer::new(&text);
    let mut coosys: Vec<(Option<String>, Option<f64>)> = Vec::new();
    let mut release: Option<DataRelease> = None;
    let mut fields: Vec<VoField> = Vec::new();
    let mut tables_seen = 0;
    let mut in_table = false;
    let mut in_field = false;
    // The sink's slots once the first TABLE's DATA has begun; `done` once that TABLE has ended.
    let mut slots: Option<Vec<Option<usize>>> = None;
    let mut done = false;

    while let Some(ev) = tok.next_event().map_err(|e| fmt(e.0))? {
        let (name, attrs, is_start) = match &ev {
            Event::Start { name, attrs } => (*name, attrs.as_slice(), true),
            Event::Empty { name, attrs } => (*name, attrs.as_slice(), false),
            Event::End { name } => {
                match *name {
                    "FIELD" => in_field = false,
                    "TABLE" if in_table => {
                        in_table = false;
                        done = slots.is_some();
                    }
                    _ => {}
                }
                continue;
            }
            Event::Text(_) => continue,
        };
        match name {
            "COOSYS" => coosys.push((
                attr(attrs, "ID").map(String::from),
                attr(attrs, "epoch").and_then(parse_epoch),
            )),
            "PARAM" | "INFO"
                if attr(attrs, "name").is_some_and(|n| n.eq_ignore_ascii_case("RELEASE")) =>
            {
                release = release.or(attr(attrs, "value").and_then(parse_release));
            }
            "TABLE" if is_start => {
                tables_seen += 1;
                if tables_seen == 1 {
                    in_table = true;
                } else if done {
                    break;
                }
            }
            "FIELD" if in_table => {
                fields.push(VoField {
                    name: attr(attrs, "name")
                        .or(attr(attrs, "ID"))
                        .unwrap_or("")
                        .to_string(),
                    datatype: attr(attrs, "datatype").unwrap_or("").to_string(),
                    arraysize: attr(attrs, "arraysize").map(String::from),
                    unit: attr(attrs, "unit")
                        .map(String::from)
                        .filter(|u| !u.trim().is_empty()),
                    coosys_ref: attr(attrs, "ref").map(String::from),
                    null: None,
                });
                in_field = is_start;
            }
            "VALUES" if in_field => {
                if let Some(f) = fields.last_mut() {
                    f.null = attr(attrs, "null").map(String::from);
                }
            }
            "DATA" if in_table && is_start => {
                let columns: Vec<ColumnInfo> = fields
                    .iter()
                    .map(|f| ColumnInfo {
                        name: f.name.clone(),
                        unit: f.unit.clone(),
                        kind: f.kind(),
                    })
                    .collect();
                let declared = |ra: Option<usize>| {
                    declared_epoch(&fields, ra, &coosys)
                        .or(release.map(DataRelease::ref_epoch_jyear))
                };
                slots = Some(sink.columns(path, &columns, &declared)?);
            }
            "TABLEDATA" if is_start => {
                let s = slots
                    .as_deref()
                    .ok_or_else(|| fmt("TABLEDATA outside DATA".into()))?;
                read_tabledata(path, &mut tok, &fields, s, sink)?;
            }
            "BINARY" | "BINARY2" if is_start => {
                let s = slots
                    .as_deref()
                    .ok_or_else(|| fmt(format!("{name} outside DATA")))?;
                let bytes = read_stream(&mut tok, name).map_err(|e| fmt(e.0))?;
                read_binary(path, &bytes, &fields, name == "BINARY2", s, sink)?;
            }
            "FITS" if in_table => {
                return Err(fmt("FITS serialisation inside a VOTable is not supported; use TABLEDATA or BINARY2".into()));
            }
            _ => {}
        }
    }
    match (slots, tables_seen) {
        (Some(_), _) => Ok(()),
        (None, 0) => Err(fmt("no TABLE".into())),
        (None, _) => Err(fmt("the first TABLE has no DATA".into())),
    }
}

/// The epoch of the COOSYS that the `ra` column references, or of all COOSYS if they agree.
fn declared_epoch(
    fields: &[VoField],
    ra: Option<usize>,
    coosys: &[(Option<String>, Option<f64>)],
) -> Option<f64> {
    let ra = ra.map(|i| &fields[i]);
    if let Some(r) = ra.and_then(|f| f.coosys_ref.as_deref())
        && let Some((_, e)) = coosys.iter().find(|(id, _)| id.as_deref() == Some(r))
    {
        return *e;
    }
    let epochs: Vec<f64> = coosys.iter().filter_map(|(_, e)| *e).collect();
    let first = *epochs.first()?;
    epochs.iter().all(|&e| e == first).then_some(first)
}

fn read_tabledata(
    path: &Path,
    tok: &mut Tokenizer<'_>,
    fields: &[VoField],
    slots: &[Option<usize>],
    sink: &mut dyn RowSink,
) -> Result<(), Error> {
    let fmt = |message: String| Error::Format {
        path: path.to_path_buf(),
        message: format!("VOTable: {message}"),
    };
    // For each file column, the field slot it feeds (None: not read).
    let mut slot_of: Vec<Option<usize>> = vec![None; fields.len()];
    for (k, c) in slots.iter().enumerate() {
        if let Some(i) = *c {
            slot_of[i] = Some(k);
        }
    }
    let mut texts: Vec<String> = vec![String::new(); slots.len()];
    let mut row = 0usize;
    let mut row_line = 0usize;
    let mut td = 0usize;
    let mut in_td = false;
    while let Some(ev) = tok.next_event().map_err(|e| fmt(e.0))? {
        match ev {
            Event::Start { name: "TR", .. } => {
                row += 1;
                row_line = tok.line();
                td = 0;
                texts.iter_mut().for_each(String::clear);
            }
            Event::Start { name: "TD", .. } => {
                in_td = true;
            }
            Event::Empty { name: "TD", .. } => td += 1,
            Event::End { name: "TD" } => {
                in_td = false;
                td += 1;
            }
            Event::Text(t) if in_td => {
                if let Some(Some(k)) = slot_of.get(td) {
                    texts[*k].push_str(&t);
                }
            }
            Event::End { name: "TR" } => {
                if td != fields.len() {
                    return Err(Error::Row {
                        path: path.to_path_buf(),
                        at: format!("TABLEDATA row {row} (line {row_line})"),
                        message: format!(
                            "{td} TD cells where the table has {} FIELDs",
                            fields.len()
                        ),
                    });
                }
                let cells: Vec<Cell<'_>> = slots
                    .iter()
                    .zip(&texts)
                    .map(|(c, text)| match *c {
                        None => Cell::Null,
                        Some(i) => {
                            let t = text.trim();
                            let is_null = fields[i].null.as_deref().is_some_and(|n| n.trim() == t);
                            if is_null { Cell::Null } else { Cell::Text(t) }
                        }
                    })
                    .collect();
                let (r, l) = (row, row_line);
                sink.push(&cells, &|| format!("TABLEDATA row {r} (line {l})"))?;
            }
            Event::End { name: "TABLEDATA" } => return Ok(()),
            _ => {}
        }
    }
    Err(fmt("TABLEDATA is not closed".into()))
}

/// Decodes the base64 STREAM of a BINARY/BINARY2 element.
fn read_stream(tok: &mut Tokenizer<'_>, parent: &str) -> Result<Vec<u8>, Syntax> {
    let mut text = String::new();
    let mut in_stream = false;
    while let Some(ev) = tok.next_event()? {
        match ev {
            Event::Start {
                name: "STREAM",
                attrs,
            }
            | Event::Empty {
                name: "STREAM",
                attrs,
            } => {
                if attr(&attrs, "href").is_some() {
                    return Err(Syntax::new(
                        "STREAM with href (external data) is not supported",
                    ));
                }
                let enc = attr(&attrs, "encoding").unwrap_or("none");
                if !enc.eq_ignore_ascii_case("base64") {
                    return Err(Syntax::new(format!(
                        "STREAM encoding '{enc}' is not supported (base64 only)"
                    )));
                }
                in_stream = true;
            }
            Event::Text(t) if in_stream => text.push_str(&t),
            Event::End { name: "STREAM" } => in_stream = false,
            Event::End { name } if name == parent => return decode_base64(&text),
            _ => {}
        }
    }
    Err(Syntax::new(format!("{parent} is not closed")))
}

/// Standard base64 (RFC 4648), whitespace ignored, '=' padding optional.
pub(crate) fn decode_base64(s: &str) -> Result<Vec<u8>, Syntax> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    let mut padding = false;
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => {
                padding = true;
                continue;
            }
            c if c.is_ascii_whitespace() => continue,
            c => {
                return Err(Syntax::new(format!(
                    "invalid base64 character '{}'",
                    c as char
                )));
            }
        };
        if padding {
            return Err(Syntax::new("base64 data after '=' padding"));
        }
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

/// Bytes of one primitive of a VOTable datatype.
fn primitive_size(datatype: &str) -> Option<usize> {
    Some(match datatype {
        "boolean" | "unsignedByte" | "char" => 1,
        "short" | "unicodeChar" => 2,
        "int" | "float" => 4,
        "long" | "double" | "floatComplex" => 8,
        "doubleComplex" => 16,
        _ => return None,
    })
}

fn read_binary(
    path: &Path,
    data: &[u8],
    fields: &[VoField],
    binary2: bool,
    slots: &[Option<usize>],
    sink: &mut dyn RowSink,
) -> Result<(), Error> {
    let kind = if binary2 { "BINARY2" } else { "BINARY" };
    let mut slot_of: Vec<Option<usize>> = vec![None; fields.len()];
    for (k, c) in slots.iter().enumerate() {
        if let Some(i) = *c {
            slot_of[i] = Some(k);
        }
    }
    // Per field: element count (None = variable, prefixed by a 4-byte count) and primitive size.
    let mut shapes = Vec::with_capacity(fields.len());
    for f in fields {
        let count = match f.arraysize.as_deref().map(str::trim) {
            None => Some(1),
            Some(a) if a.ends_with('*') => None,
            Some(a) => {
                let mut n = 1usize;
                for d in a.split('x') {
                    n *= d.trim().parse::<usize>().map_err(|_| Error::Format {
                        path: path.to_path_buf(),
                        message: format!("VOTable: FIELD '{}' has arraysize '{a}'", f.name),
                    })?;
                }
                Some(n)
            }
        };
        let size = if f.datatype == "bit" {
            0
        } else {
            primitive_size(&f.datatype).ok_or_else(|| Error::Format {
                path: path.to_path_buf(),
                message: format!(
                    "VOTable: FIELD '{}' has unknown datatype '{}'",
                    f.name, f.datatype
                ),
            })?
        };
        shapes.push((count, size));
    }
    let mask_len = if binary2 { fields.len().div_ceil(8) } else { 0 };
    let mut pos = 0usize;
    let mut row = 0usize;
    let mut texts: Vec<String> = vec![String::new(); slots.len()];
    while pos < data.len() {
        row += 1;
        let truncated = |row: usize| Error::Row {
            path: path.to_path_buf(),
            at: format!("{kind} row {row}"),
            message: "the stream ends inside the row".into(),
        };
        let mask = data
            .get(pos..pos + mask_len)
            .ok_or_else(|| truncated(row))?;
        pos += mask_len;
        let mut values: Vec<Option<Value>> = vec![None; slots.len()];
        for (i, f) in fields.iter().enumerate() {
            let (count, size) = shapes[i];
            let n = match count {
                Some(n) => n,
                None => {
                    let c = data.get(pos..pos + 4).ok_or_else(|| truncated(row))?;
                    pos += 4;
                    u32::from_be_bytes([c[0], c[1], c[2], c[3]]) as usize
                }
            };
            let bytes = if f.datatype == "bit" {
                n.div_ceil(8)
            } else {
                n * size
            };
            let raw = data.get(pos..pos + bytes).ok_or_else(|| truncated(row))?;
            pos += bytes;
            let Some(k) = slot_of[i] else { continue };
            let is_null = binary2 && mask[i / 8] & (0x80 >> (i % 8)) != 0;
            if is_null {
                continue;
            }
            values[k] = decode_scalar(&f.datatype, raw, &mut texts[k]);
            if let (Some(Value::Int(v)), Some(null)) = (values[k], f.null_int())
                && v == null
            {
                values[k] = None;
            }
        }
        let cells: Vec<Cell<'_>> = values
            .iter()
            .zip(&texts)
            .map(|(v, text)| match v {
                None => Cell::Null,
                Some(Value::Int(v)) => Cell::Int(*v),
                Some(Value::Float(v)) => Cell::Float(*v),
                Some(Value::Text) => Cell::Text(text.as_str()),
            })
            .collect();
        let r = row;
        sink.push(&cells, &|| format!("{kind} row {r}"))?;
    }
    Ok(())
}

#[derive(Debug, Clone, Copy)]
enum Value {
    Int(i64),
    Float(f64),
    /// The text is in the row's text buffer.
    Text,
}

/// One scalar (numbers), or the whole array for char columns; None for an empty value.
fn decode_scalar(datatype: &str, raw: &[u8], text: &mut String) -> Option<Value> {
    let be = |n: usize| -> Option<[u8; 8]> {
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(raw.get(..n)?);
        Some(b)
    };
    Some(match datatype {
        "unsignedByte" => Value::Int(*raw.first()? as i64),
        "short" => {
            let b = be(2)?;
            Value::Int(i16::from_be_bytes([b[0], b[1]]) as i64)
        }
        "int" => {
            let b = be(4)?;
            Value::Int(i32::from_be_bytes([b[0], b[1], b[2], b[3]]) as i64)
        }
        "long" => Value::Int(i64::from_be_bytes(be(8)?)),
        "float" => {
            let b = be(4)?;
            Value::Float(f32::from_be_bytes([b[0], b[1], b[2], b[3]]) as f64)
        }
        "double" => Value::Float(f64::from_be_bytes(be(8)?)),
        "char" => {
            text.clear();
            text.push_str(String::from_utf8_lossy(raw).trim_end_matches('\0').trim());
            if text.is_empty() {
                return None;
            }
            Value::Text
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_rfc4648_vectors() {
        for (enc, dec) in [
            ("", ""),
            ("Zg==", "f"),
            ("Zm8=", "fo"),
            ("Zm9v", "foo"),
            ("Zm9vYg==", "foob"),
            ("Zm9vYmE=", "fooba"),
            ("Zm9v\n YmFy", "foobar"),
        ] {
            assert_eq!(decode_base64(enc).unwrap(), dec.as_bytes(), "{enc}");
        }
        assert!(decode_base64("Zm9v!").is_err());
        assert!(decode_base64("Zg==Zg").is_err());
    }

    #[test]
    fn epochs_and_releases() {
        assert_eq!(parse_epoch("J2016.0"), Some(2016.0));
        assert_eq!(parse_epoch("2015.5"), Some(2015.5));
        assert_eq!(parse_epoch("B1950"), None);
        assert_eq!(parse_release("Gaia DR3"), Some(DataRelease::Dr3));
        assert_eq!(parse_release("Gaia EDR3"), Some(DataRelease::Edr3));
        assert_eq!(parse_release("gaiadr2"), Some(DataRelease::Dr2));
    }
}
