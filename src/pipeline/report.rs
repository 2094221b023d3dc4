//! `report.html`, the run at a glance (docs/products.md#report): the run's summary by method, a
//! table of the frames with links to their check plots, and the precision premium. Made from
//! the same rows as the tables, so a resumed run's report is the same page.

use std::collections::BTreeMap;
use std::path::Path;

use super::frames::FrameInput;
use super::job::FrameResult;
use super::rows::{CenterRow, PremiumRow};
use super::{PipelineError, products};
use crate::report::html::{Cell, escape, link, page, png_img, table};
use crate::stats::median;

/// What the report is made of.
pub(super) struct Run<'a> {
    pub name: &'a str,
    pub source: &'a Path,
    pub inputs: &'a [FrameInput],
    pub results: &'a [Option<FrameResult>],
    /// Why each failed frame failed, in frame order (None where it did not).
    pub errors: &'a [Option<String>],
}

fn fmt(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "-".into()
    }
}

/// The methods of the run, in the order the frames give them.
fn methods(results: &[Option<FrameResult>]) -> Vec<String> {
    let mut m: Vec<String> = Vec::new();
    for c in results.iter().flatten().flat_map(|r| &r.centers) {
        if !m.contains(&c.method) {
            m.push(c.method.clone());
        }
    }
    m
}

fn fitted(c: &CenterRow) -> bool {
    c.x.is_finite()
}

/// Writes `out/report.html`.
pub(super) fn write(out: &Path, run: &Run) -> Result<(), PipelineError> {
    let methods = methods(run.results);
    let ok = run.results.iter().flatten().count();
    let mut body = format!(
        "<h1>{}</h1>\n<p>astroplate {} run from <code>{}</code>: {} frames, {ok} reduced, {} failed.</p>\n",
        escape(run.name),
        env!("CARGO_PKG_VERSION"),
        escape(&run.source.display().to_string()),
        run.inputs.len(),
        run.inputs.len() - ok
    );
    body.push_str("<h2>Summary by method</h2>\n");
    body.push_str(&summary_table(run, &methods));
    body.push_str("<h2>Frames</h2>\n");
    body.push_str(&frames_table(out, run, &methods));
    body.push_str(&advice_section(run));
    body.push_str(&premium_section(out)?);
    let html = page(&format!("astroplate: {}", run.name), &body);
    products::write_atomic(&out.join("report.html"), html.as_bytes())
}

fn summary_table(run: &Run, methods: &[String]) -> String {
    let rows: Vec<Vec<Cell>> = methods
        .iter()
        .map(|m| {
            let centers: Vec<&CenterRow> = run
                .results
                .iter()
                .flatten()
                .flat_map(|r| &r.centers)
                .filter(|c| &c.method == m)
                .collect();
            let plates: Vec<_> = run
                .results
                .iter()
                .flatten()
                .flat_map(|r| &r.plates)
                .filter(|p| &p.method == m)
                .collect();
            let mut reasons: BTreeMap<&str, usize> = BTreeMap::new();
            for c in centers.iter().filter(|c| !fitted(c)) {
                *reasons
                    .entry(crate::flags::failure_reason(c.flags).unwrap_or("other"))
                    .or_default() += 1;
            }
            let reasons: Vec<String> = reasons.iter().map(|(r, n)| format!("{n} {r}")).collect();
            let col = |f: fn(&super::rows::PlateRow) -> f64| {
                median(&plates.iter().map(|p| f(p)).collect::<Vec<_>>())
            };
            vec![
                m.as_str().into(),
                plates.len().to_string().into(),
                centers
                    .iter()
                    .filter(|c| fitted(c))
                    .count()
                    .to_string()
                    .into(),
                fmt(
                    median(&centers.iter().map(|c| c.fwhm_px).collect::<Vec<_>>()),
                    2,
                )
                .into(),
                fmt(col(|p| p.n_matched as f64), 0).into(),
                fmt(col(|p| p.rms_xi_mas), 2).into(),
                fmt(col(|p| p.rms_eta_mas), 2).into(),
                fmt(col(|p| p.chi2_reduced), 3).into(),
                reasons.join(", ").into(),
            ]
        })
        .collect();
    table(
        "summary",
        &[
            "method",
            "frames with a plate",
            "stars fitted",
            "median FWHM (px)",
            "median matched",
            "median plate rms xi (mas)",
            "median plate rms eta (mas)",
            "median plate chi2/dof",
            "failed fits by reason",
        ],
        &rows,
    )
}

fn frames_table(out: &Path, run: &Run, methods: &[String]) -> String {
    let mut head: Vec<String> = ["frame", "epoch", "stars", "FWHM (px)", "background (ADU)"]
        .map(String::from)
        .to_vec();
    for m in methods {
        head.push(format!("{m} fitted"));
        head.push(format!("{m} rms xi / eta (mas)"));
    }
    head.extend(["plots".to_string(), "notes".to_string()]);
    let rows: Vec<Vec<Cell>> = run
        .inputs
        .iter()
        .zip(run.results)
        .zip(run.errors)
        .map(|((f, r), err)| {
            let mut row: Vec<Cell> = vec![f.name.as_str().into()];
            let Some(r) = r else {
                row.extend((0..4 + 2 * methods.len() + 1).map(|_| Cell::from("")));
                row.push(Cell::Html(format!(
                    "<span class=\"bad\">failed: {}</span>",
                    escape(err.as_deref().unwrap_or("see run.log"))
                )));
                return row;
            };
            let first = methods.first().map(String::as_str).unwrap_or("");
            let own: Vec<&CenterRow> = r.centers.iter().filter(|c| c.method == first).collect();
            row.push(
                r.epoch_jyear
                    .map_or("-".into(), |e| format!("{e:.4}"))
                    .into(),
            );
            row.push(own.len().to_string().into());
            row.push(
                fmt(
                    median(&own.iter().map(|c| c.fwhm_px).collect::<Vec<_>>()),
                    2,
                )
                .into(),
            );
            row.push(
                fmt(
                    median(&own.iter().map(|c| c.background).collect::<Vec<_>>()),
                    1,
                )
                .into(),
            );
            for m in methods {
                let n = r
                    .centers
                    .iter()
                    .filter(|c| &c.method == m && fitted(c))
                    .count();
                row.push(n.to_string().into());
                row.push(
                    match r.plates.iter().find(|p| &p.method == m) {
                        Some(p) => format!("{} / {}", fmt(p.rms_xi_mas, 2), fmt(p.rms_eta_mas, 2)),
                        None => "no plate".into(),
                    }
                    .into(),
                );
            }
            row.push(plot_links(out, &f.name, methods));
            row.push(r.failed_alone.join("; ").into());
            row
        })
        .collect();
    let head: Vec<&str> = head.iter().map(String::as_str).collect();
    table("frames", &head, &rows)
}

/// Method `auto`'s choice per frame with the others' predicted losses (docs/advise.md); empty
/// when the run has no `auto`.
fn advice_section(run: &Run) -> String {
    let rows: Vec<Vec<Cell>> = run
        .results
        .iter()
        .flatten()
        .filter_map(|r| r.advice.as_ref())
        .map(|a| {
            vec![
                a.frame.as_str().into(),
                format!("{} ({} sigma, {})", a.method, a.window_sigma, a.weights).into(),
                fmt(a.predicted_std_px(&a.method).unwrap_or(f64::NAN), 4).into(),
                a.losses_text().into(),
                fmt(a.fwhm_px, 2).into(),
                a.beta.map_or("-".into(), |b| fmt(b, 2)).into(),
                a.sampling_stars.to_string().into(),
                a.note.as_str().into(),
            ]
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let head = [
        "frame",
        "auto chose",
        "predicted (px)",
        "the others' predicted losses",
        "FWHM (px)",
        "beta",
        "sampling stars",
        "notes",
    ];
    format!(
        "<h2>Centering advice (method auto)</h2>\n{}",
        table("advice", &head, &rows)
    )
}

/// Links to the frame's check plots and ePSF images that the run wrote, a line per method.
fn plot_links(out: &Path, frame: &str, methods: &[String]) -> Cell {
    let mut lines = Vec::new();
    for m in methods {
        let mut links = Vec::new();
        for (file, text) in [
            (format!("{m}_vectors.png"), "O-C"),
            (format!("{m}_mag.png"), "mag"),
            (format!("{m}_epsf.png"), "ePSF"),
        ] {
            let rel = format!("frames/{frame}/{file}");
            if let (true, Cell::Html(h)) = (out.join(&rel).is_file(), link(&rel, text)) {
                links.push(h);
            }
        }
        if !links.is_empty() {
            lines.push(format!(
                "<span class=\"plots\">{}: {}</span>",
                escape(m),
                links.join(" ")
            ));
        }
    }
    Cell::Html(lines.join("<br>"))
}

fn premium_section(out: &Path) -> Result<String, PipelineError> {
    let csv = out.join("premium.csv");
    if !csv.is_file() {
        return Ok(String::new());
    }
    let rows = products::read_csv::<PremiumRow>(&csv)?;
    let mut s = String::from("<h2>Precision premium</h2>\n");
    if let Ok(png) = std::fs::read(out.join("premium.png")) {
        s.push_str(&png_img(&png, "precision premium curves", "premium-plot"));
        s.push('\n');
    }
    // Each method's first bin: the small-separation level, where the centering shows.
    let mut first: Vec<&PremiumRow> = Vec::new();
    for r in &rows {
        if !first.iter().any(|f| f.method == r.method) {
            first.push(r);
        }
    }
    let cells: Vec<Vec<Cell>> = first
        .iter()
        .map(|r| {
            vec![
                r.method.as_str().into(),
                format!("{:.0}-{:.0}", r.sep_lo_arcsec, r.sep_hi_arcsec).into(),
                r.n_pairs.to_string().into(),
                format!("{} +- {}", fmt(r.std_mas, 2), fmt(r.std_err_mas, 2)).into(),
                if r.vs_method.is_empty() {
                    "reference".into()
                } else {
                    format!(
                        "{} +- {} (z {}) against {}",
                        fmt(r.d_center_mas, 2),
                        fmt(r.d_center_err_mas, 2),
                        fmt(r.d_center_z, 1),
                        r.vs_method
                    )
                    .into()
                },
            ]
        })
        .collect();
    s.push_str(&table(
        "premium",
        &[
            "method",
            "first bin (arcsec)",
            "pairs",
            "std (mas)",
            "d_center per star (mas)",
        ],
        &cells,
    ));
    Ok(s)
}
