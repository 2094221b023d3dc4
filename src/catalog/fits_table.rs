//! FITS binary (or ASCII) tables through cfitsio: columns read by name, nulls as NaN or TNULLn.

use std::path::Path;

use fitsio::FitsFile;
use fitsio::hdu::HduInfo;
use fitsio::tables::{ColumnDataType, ConcreteColumnDescription};

use super::Error;
use super::table::{Cell, ColumnInfo, Kind, RowSink};

enum Column {
    Int { values: Vec<i64>, null: Option<i64> },
    Float(Vec<f64>),
    Text(Vec<String>),
}

fn kind_of(desc: &ConcreteColumnDescription) -> Kind {
    use ColumnDataType::*;
    let base = match desc.data_type.typ {
        Byte | SignedByte | Short | UnsignedShort | Int | Long | UnsignedLong | LongLong
        | UnsignedLongLong => Kind::Integer,
        Float | Double => Kind::Float,
        Text | String => return Kind::Text,
        Logical | Bit => Kind::Bool,
    };
    if desc.data_type.repeat > 1 {
        Kind::Array
    } else {
        base
    }
}

/// Reads table HDU `hdu` (None: the first table HDU) into `sink`.
pub(crate) fn read_fits(
    path: &Path,
    hdu: Option<usize>,
    sink: &mut dyn RowSink,
) -> Result<(), Error> {
    let fits_err = |e: fitsio::errors::Error| Error::Format {
        path: path.to_path_buf(),
        message: format!("FITS: {e}"),
    };
    // Held until `f` is closed at the end of the function: see `cfitsio_lock`.
    let _lock = crate::image::fits::cfitsio_lock();
    let mut f = FitsFile::open(path).map_err(fits_err)?;
    let n_hdus = f.num_hdus().map_err(fits_err)?;
    let index = match hdu {
        Some(i) if i < n_hdus => i,
        Some(i) => {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: format!("fits_hdu = {i} but the file has {n_hdus} HDUs"),
            });
        }
        None => {
            let mut found = None;
            for i in 0..n_hdus {
                if matches!(f.hdu(i).map_err(fits_err)?.info, HduInfo::TableInfo { .. }) {
                    found = Some(i);
                    break;
                }
            }
            found.ok_or_else(|| Error::Format {
                path: path.to_path_buf(),
                message: "no table HDU".into(),
            })?
        }
    };
    let hdu = f.hdu(index).map_err(fits_err)?;
    let (descs, num_rows) = match &hdu.info {
        HduInfo::TableInfo {
            column_descriptions,
            num_rows,
        } => (column_descriptions.clone(), *num_rows),
        _ => {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: format!("HDU {index} is not a table"),
            });
        }
    };
    let columns: Vec<ColumnInfo> = descs
        .iter()
        .enumerate()
        .map(|(i, d)| ColumnInfo {
            name: d.name.clone(),
            unit: hdu
                .read_key::<String>(&mut f, &format!("TUNIT{}", i + 1))
                .ok()
                .map(|u| u.trim().to_string())
                .filter(|u| !u.is_empty()),
            kind: kind_of(d),
        })
        .collect();
    let slots = sink.columns(path, &columns, &|_| None)?;

    let mut data: Vec<Option<Column>> = Vec::with_capacity(slots.len());
    for col in slots {
        let Some(i) = col else {
            data.push(None);
            continue;
        };
        let name = descs[i].name.as_str();
        let col_err = |e: fitsio::errors::Error| Error::Format {
            path: path.to_path_buf(),
            message: format!("HDU {index}, column '{name}': {e}"),
        };
        let column = match columns[i].kind {
            Kind::Integer => {
                let values = hdu.read_col::<i64>(&mut f, name).map_err(col_err)?;
                // cfitsio returns scaled values when no null value is passed, so scale TNULL too.
                let tnull = hdu.read_key::<i64>(&mut f, &format!("TNULL{}", i + 1)).ok();
                let scale = hdu
                    .read_key::<f64>(&mut f, &format!("TSCAL{}", i + 1))
                    .unwrap_or(1.0);
                let zero = hdu
                    .read_key::<f64>(&mut f, &format!("TZERO{}", i + 1))
                    .unwrap_or(0.0);
                let null = tnull.map(|t| (t as f64 * scale + zero).round() as i64);
                Column::Int { values, null }
            }
            Kind::Text => Column::Text(hdu.read_col::<String>(&mut f, name).map_err(col_err)?),
            _ => Column::Float(hdu.read_col::<f64>(&mut f, name).map_err(col_err)?),
        };
        data.push(Some(column));
    }

    let mut cells = Vec::with_capacity(data.len());
    for r in 0..num_rows {
        cells.clear();
        for col in &data {
            cells.push(match col {
                None => Cell::Null,
                Some(Column::Int { values, null }) => match values.get(r) {
                    Some(&v) if Some(v) != *null => Cell::Int(v),
                    _ => Cell::Null,
                },
                Some(Column::Float(values)) => {
                    values.get(r).map_or(Cell::Null, |&v| Cell::Float(v))
                }
                Some(Column::Text(values)) => {
                    values.get(r).map_or(Cell::Null, |v| Cell::Text(v.as_str()))
                }
            });
        }
        sink.push(&cells, &|| format!("HDU {index}, row {}", r + 1))?;
    }
    Ok(())
}
