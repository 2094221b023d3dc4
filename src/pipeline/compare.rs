//! `astroplate compare`: the precision-premium curves of several finished runs side by side.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{PipelineError, products};
use crate::report::lines::{self, Labels, Series};

/// A row of `premium.csv`: only the interface's required columns, so that `compare` also reads
/// tables written by other tools or older runs (the run's own rows are `rows::PremiumRow`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PremiumRow {
    pub method: String,
    pub sep_lo_arcsec: f64,
    pub sep_hi_arcsec: f64,
    pub n_pairs: usize,
    pub std_mas: f64,
}

#[derive(Debug, Clone, Serialize)]
struct CompareRow<'a> {
    run: &'a str,
    method: &'a str,
    sep_lo_arcsec: f64,
    sep_hi_arcsec: f64,
    n_pairs: usize,
    std_mas: f64,
}

/// The run's name from its `pipeline.resolved.toml`, else the folder name.
fn run_name(dir: &Path) -> String {
    let from_file = std::fs::read_to_string(dir.join("pipeline.resolved.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("run")?.get("name")?.as_str().map(str::to_string));
    from_file.unwrap_or_else(|| {
        dir.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string())
    })
}

/// Reads every DIR/premium.csv and writes `compare.csv` and `compare.png`/`.svg` into `out`.
pub fn run(dirs: &[PathBuf], out: &Path) -> Result<(), PipelineError> {
    let mut runs = Vec::new();
    for dir in dirs {
        let path = dir.join("premium.csv");
        if !path.is_file() {
            return Err(PipelineError::Invalid {
                path: dir.clone(),
                message:
                    "no premium.csv: is this the output folder of a run with a `premium` stage?"
                        .into(),
            });
        }
        runs.push((run_name(dir), products::read_csv::<PremiumRow>(&path)?));
    }
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (name, table) in &runs {
        let mut methods: Vec<&str> = table.iter().map(|r| r.method.as_str()).collect();
        methods.dedup();
        for m in methods {
            let pts: Vec<(f64, f64)> = table
                .iter()
                .filter(|r| r.method == m)
                .map(|r| (0.5 * (r.sep_lo_arcsec + r.sep_hi_arcsec), r.std_mas))
                .collect();
            series.push(Series {
                label: format!("{name} {m}"),
                points: pts,
            });
        }
        rows.extend(table.iter().map(|r| CompareRow {
            run: name,
            method: &r.method,
            sep_lo_arcsec: r.sep_lo_arcsec,
            sep_hi_arcsec: r.sep_hi_arcsec,
            n_pairs: r.n_pairs,
            std_mas: r.std_mas,
        }));
    }
    products::write_csv(
        &out.join("compare.csv"),
        &[
            "run",
            "method",
            "sep_lo_arcsec",
            "sep_hi_arcsec",
            "n_pairs",
            "std_mas",
        ],
        &rows,
    )?;
    let labels = Labels {
        title: "precision premium",
        x: "pair separation (arcsec)",
        y: "std of separation residual (mas)",
    };
    lines::write(&out.join("compare"), &series, &labels).map_err(|e| PipelineError::Invalid {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    println!(
        "compare: {} runs -> {}",
        runs.len(),
        out.join("compare.csv").display()
    );
    Ok(())
}
