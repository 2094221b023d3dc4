//! Gaia archive CSV: one header row, comma-separated, empty fields (or `nan`, `null`) are nulls.

use std::path::Path;

use super::Error;
use super::table::{Cell, ColumnInfo, RowSink};

pub(crate) fn read_csv(path: &Path, sink: &mut dyn RowSink) -> Result<(), Error> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let reader = std::io::BufReader::new(file);
    read_delimited(path, sink, reader, b',', 0, Vec::new())
}

/// Shared by CSV and ECSV. `first_line` is the 1-based file line of the header row minus one, so that
/// error messages give file lines; `declared` are the column declarations of an ECSV header (names, units)
/// that the header row must repeat.
pub(crate) fn read_delimited<R: std::io::Read>(
    path: &Path,
    sink: &mut dyn RowSink,
    input: R,
    delimiter: u8,
    lines_before: u64,
    declared: Vec<ColumnInfo>,
) -> Result<(), Error> {
    let mut rdr = csv::ReaderBuilder::new()
        .delimiter(delimiter)
        .has_headers(true)
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(input);
    let header_line = lines_before + 1;
    let headers = rdr.headers().map_err(|e| Error::Row {
        path: path.to_path_buf(),
        at: format!("line {header_line} (header)"),
        message: e.to_string(),
    })?;
    let columns: Vec<ColumnInfo> = if declared.is_empty() {
        headers
            .iter()
            .map(|h| ColumnInfo {
                name: h.to_string(),
                unit: None,
                kind: Default::default(),
            })
            .collect()
    } else {
        let names: Vec<&str> = headers.iter().collect();
        let expected: Vec<&str> = declared.iter().map(|c| c.name.as_str()).collect();
        if names != expected {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: format!(
                    "line {header_line}: the header row does not repeat the {} columns the ECSV header declares",
                    expected.len()
                ),
            });
        }
        declared
    };
    let slots = sink.columns(path, &columns, &|_| None)?;
    let mut record = csv::StringRecord::new();
    let mut data_row = 0usize;
    loop {
        let more = rdr.read_record(&mut record).map_err(|e| {
            let line = e
                .position()
                .map(|p| p.line() + lines_before)
                .unwrap_or(header_line + data_row as u64 + 1);
            Error::Row {
                path: path.to_path_buf(),
                at: format!("line {line} (data row {})", data_row + 1),
                message: csv_message(&e),
            }
        })?;
        if !more {
            break;
        }
        data_row += 1;
        let line = record
            .position()
            .map(|p| p.line() + lines_before)
            .unwrap_or(0);
        let cells: Vec<Cell<'_>> = slots
            .iter()
            .map(|col| {
                col.and_then(|i| record.get(i))
                    .map_or(Cell::Null, Cell::Text)
            })
            .collect();
        let row = data_row;
        sink.push(&cells, &|| format!("line {line} (data row {row})"))?;
    }
    Ok(())
}

fn csv_message(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields where the header has {expected_len}"),
        csv::ErrorKind::Utf8 { .. } => "not valid UTF-8".into(),
        _ => e.to_string(),
    }
}
