//! `astroplate compare`: the precision-premium curves of several finished runs side by side, and
//! which of their differences are significant.

mod differences;

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::rows::PremiumRow;
use super::{PipelineError, products};
use crate::report::lines::{self, Labels, Series};
use differences::{DIFF_COLUMNS, differences, summary};

#[derive(Debug, Clone, Serialize)]
struct CompareRow<'a> {
    run: &'a str,
    method: &'a str,
    sep_lo_arcsec: f64,
    sep_hi_arcsec: f64,
    n_pairs: usize,
    std_mas: f64,
    std_err_mas: f64,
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
    // Runs of the same name are told apart by their folders.
    let names: Vec<String> = runs.iter().map(|r| r.0.clone()).collect();
    for ((name, _), dir) in runs.iter_mut().zip(dirs) {
        if names.iter().filter(|n| *n == name).count() > 1 {
            *name = dir.display().to_string();
        }
    }
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (name, table) in &runs {
        let mut methods: Vec<&str> = table.iter().map(|r| r.method.as_str()).collect();
        methods.dedup();
        for m in methods {
            let rows = || table.iter().filter(|r| r.method == m);
            series.push(Series {
                label: format!("{name} {m}"),
                points: rows()
                    .map(|r| (0.5 * (r.sep_lo_arcsec + r.sep_hi_arcsec), r.std_mas))
                    .collect(),
                errors: rows().map(|r| r.std_err_mas).collect(),
                line_only: false,
            });
        }
        rows.extend(table.iter().map(|r| CompareRow {
            run: name,
            method: &r.method,
            sep_lo_arcsec: r.sep_lo_arcsec,
            sep_hi_arcsec: r.sep_hi_arcsec,
            n_pairs: r.n_pairs,
            std_mas: r.std_mas,
            std_err_mas: r.std_err_mas,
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
            "std_err_mas",
        ],
        &rows,
    )?;
    let diffs = differences(&runs);
    products::write_csv(&out.join("compare_differences.csv"), DIFF_COLUMNS, &diffs)?;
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
    let lines = summary(&diffs);
    for line in &lines {
        println!("compare: {line}");
    }
    write_report(out, &runs, &diffs, &lines, dirs)
}

/// `out/compare_report.html` (not `report.html`, which a run's folder holds): the curves and every tested difference, the significant ones marked.
fn write_report(
    out: &Path,
    runs: &[(String, Vec<PremiumRow>)],
    diffs: &[differences::DiffRow],
    lines: &[String],
    dirs: &[PathBuf],
) -> Result<(), PipelineError> {
    use crate::report::html::{Cell, escape, page, png_img, table};
    let mut body = String::from("<h1>Precision premium compared</h1>\n<ul>\n");
    for ((name, _), dir) in runs.iter().zip(dirs) {
        body.push_str(&format!(
            "<li>{} (<code>{}</code>)</li>\n",
            escape(name),
            escape(&dir.display().to_string())
        ));
    }
    body.push_str("</ul>\n");
    if let Ok(png) = std::fs::read(out.join("compare.png")) {
        body.push_str(&png_img(&png, "precision premium curves", "compare-plot"));
    }
    body.push_str("<h2>Differences</h2>\n<ul>\n");
    for l in lines {
        body.push_str(&format!("<li>{}</li>\n", escape(l)));
    }
    body.push_str("</ul>\n");
    let rows: Vec<Vec<Cell>> = diffs
        .iter()
        .map(|d| {
            let z = format!("{:.1}", d.z);
            vec![
                d.kind.into(),
                format!("{} {}", d.run_a, d.method_a).into(),
                format!("{} {}", d.run_b, d.method_b).into(),
                format!("{:.0}-{:.0}", d.sep_lo_arcsec, d.sep_hi_arcsec).into(),
                format!("{:.2} +- {:.2}", d.d_center_mas, d.d_center_err_mas).into(),
                if d.significant {
                    Cell::Html(format!("<span class=\"bad\">{z} significant</span>"))
                } else {
                    z.into()
                },
            ]
        })
        .collect();
    body.push_str(&table(
        "differences",
        &["kind", "a", "b", "bin (arcsec)", "d_center (mas)", "z"],
        &rows,
    ));
    let html = page("astroplate compare", &body);
    products::write_atomic(&out.join("compare_report.html"), html.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table with only the required columns (another tool's) and one with the run's full set
    /// both read; the rows come out in run order with their values.
    #[test]
    fn reads_tables_with_and_without_the_optional_columns() {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b, out) = (
            tmp.path().join("a"),
            tmp.path().join("b"),
            tmp.path().join("c"),
        );
        std::fs::create_dir_all(&a).unwrap();
        std::fs::create_dir_all(&b).unwrap();
        std::fs::write(
            a.join("premium.csv"),
            "method,sep_lo_arcsec,sep_hi_arcsec,n_pairs,std_mas\ngauss,0,10,40,5.5\n",
        )
        .unwrap();
        std::fs::write(
            b.join("premium.csv"),
            "method,sep_lo_arcsec,sep_hi_arcsec,n_pairs,std_mas,mean_mas,std_xi_mas,std_eta_mas,std_err_mas\n\
             epsf,10,20,90,4.25,0.1,3.0,3.0,0.4\n",
        )
        .unwrap();
        run(&[a, b], &out).unwrap();
        let text = std::fs::read_to_string(out.join("compare.csv")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert_eq!(lines[1], "a,gauss,0.0,10.0,40,5.5,NaN");
        assert_eq!(lines[2], "b,epsf,10.0,20.0,90,4.25,0.4");
        assert!(out.join("compare.png").is_file());
    }

    /// Two runs named alike (the same pipeline file on two nights) are told apart by folder.
    #[test]
    fn runs_of_the_same_name_are_named_by_their_folders() {
        let tmp = tempfile::tempdir().unwrap();
        let dirs: Vec<PathBuf> = ["n1", "n2"].iter().map(|d| tmp.path().join(d)).collect();
        for d in &dirs {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join("pipeline.resolved.toml"), "[run]\nname = \"m35\"\n").unwrap();
            std::fs::write(
                d.join("premium.csv"),
                "method,sep_lo_arcsec,sep_hi_arcsec,n_pairs,std_mas,std_err_mas\ngauss,0,10,40,5.5,0.2\n",
            )
            .unwrap();
        }
        let out = tmp.path().join("c");
        run(&dirs, &out).unwrap();
        let text = std::fs::read_to_string(out.join("compare.csv")).unwrap();
        for d in &dirs {
            assert!(text.contains(&format!("{},gauss", d.display())), "{text}");
        }
        let diffs = std::fs::read_to_string(out.join("compare_differences.csv")).unwrap();
        assert_eq!(diffs.lines().count(), 2, "{diffs}");
        assert!(
            diffs.lines().nth(1).unwrap().starts_with("unpaired,"),
            "{diffs}"
        );
    }

    #[test]
    fn a_folder_without_premium_csv_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let err = run(&[tmp.path().to_path_buf()], &tmp.path().join("o")).unwrap_err();
        assert!(err.to_string().contains("no premium.csv"), "{err}");
    }
}
