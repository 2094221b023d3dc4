//! `experiment.csv` and its plots (docs/experiments.md#products).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{Error, Params, Summary, ladder, phase};
use crate::report::lines::{self, Labels, Series};

/// Written beside its final name and renamed, so a cut-off run never leaves half a table.
fn write_file(path: &Path, text: &str) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = path.with_extension("csv.part");
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.6e}"))
}

/// Empty where a figure does not exist (no S/N for an explicit flux, no prediction without noise).
fn finite(v: f64, show: impl Fn(f64) -> String) -> String {
    if v.is_finite() {
        show(v)
    } else {
        String::new()
    }
}

/// `auto`'s settings at a level, most frequent first: "epsf 3.5 model x2; gauss 3.5 unit x1".
fn chosen(settings: &[(crate::advise::Setting, usize)]) -> String {
    settings
        .iter()
        .map(|(s, n)| {
            format!(
                "{} {} {} x{n}",
                s.method.name(),
                s.window_sigma,
                s.weights.name()
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

pub const LADDER_COLUMNS: &str = "set,profile_id,fwhm_px,sigma_p_px,sigma_b,r_f_sigma,sampling_stars,k,peak_adu,flux_adu,snr,method,weights,n,std_x_px,std_x_err_px,mean_x_px,mean_x_err_px,std_x_mapped_px,mean_x_after_mag_px,bound_x_px,lsq_x_px,chosen";

pub fn ladder(
    rows: &[ladder::Row],
    p: &Params,
    out: &Path,
    plots: bool,
    log: Vec<String>,
) -> Result<Summary, Error> {
    let mut t = format!("{LADDER_COLUMNS}\n");
    for r in rows {
        let _ = writeln!(
            t,
            "{},{},{:.4},{:.6},{},{},{},{},{:.6e},{:.6e},{},{},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{},{},{},{},{}",
            r.set,
            r.profile_id,
            r.fwhm_px,
            r.sigma_p_px,
            r.sigma_b,
            r.r_f_sigma,
            r.sampling_stars,
            r.k.map_or(String::new(), |k| k.to_string()),
            r.peak_adu,
            r.flux_adu,
            finite(r.snr, |v| format!("{v:.3}")),
            r.method.name(),
            r.weights.name(),
            r.n,
            r.std_x,
            r.std_x_err,
            r.mean_x,
            r.mean_x_err,
            opt(r.std_x_mapped),
            opt(r.mean_x_after_mag),
            finite(r.bound_x, |v| format!("{v:.6e}")),
            finite(r.lsq_x, |v| format!("{v:.6e}")),
            chosen(&r.chosen),
        );
    }
    let table = out.join("experiment.csv");
    write_file(&table, &t)?;
    let mut plot_paths = Vec::new();
    if plots {
        let mut panels: Vec<(u8, usize, f64, usize)> = Vec::new();
        for r in rows {
            let key = (r.set, r.profile_id, r.r_f_sigma, r.sampling_stars);
            if !panels.contains(&key) {
                panels.push(key);
            }
        }
        for (set, pid, rf, ns) in panels {
            let of: Vec<&ladder::Row> = rows
                .iter()
                .filter(|r| {
                    (r.set, r.profile_id, r.r_f_sigma, r.sampling_stars) == (set, pid, rf, ns)
                })
                .collect();
            let mut stem = format!("experiment_set{set}_p{pid}");
            if p.r_f_sigma.len() > 1 {
                stem += &format!("_rf{rf}");
            }
            if p.sampling_stars_per_ovs.len() > 1 {
                stem += &format!("_n{ns}");
            }
            let path = out.join(&stem);
            ladder_plot(&of, p, &path, set, rf)?;
            plot_paths.push(path.with_extension("png"));
            if !p.magnitude_term {
                let ratio = out.join(format!("{stem}_over_bound"));
                bound_ratio_plot(&of, p, &ratio, set, rf)?;
                plot_paths.push(ratio.with_extension("png"));
            }
        }
    }
    Ok(Summary {
        table,
        plots: plot_paths,
        rows: rows.len(),
        log,
    })
}

fn ladder_plot(
    rows: &[&ladder::Row],
    p: &Params,
    stem: &Path,
    set: u8,
    rf: f64,
) -> Result<(), Error> {
    let mut sigma_bs: Vec<f64> = Vec::new();
    for r in rows {
        if !sigma_bs.contains(&r.sigma_b) {
            sigma_bs.push(r.sigma_b);
        }
    }
    let one_sb = sigma_bs.len() == 1;
    let lg = |v: f64| v.log10();
    let mut series = Vec::new();
    let fwhm = rows.first().map_or(f64::NAN, |r| r.fwhm_px);
    for &sb in &sigma_bs {
        for &m in &p.methods {
            let of: Vec<&&ladder::Row> = rows
                .iter()
                .filter(|r| r.sigma_b == sb && r.method == m)
                .collect();
            let tag = if one_sb {
                m.name().to_string()
            } else {
                format!("{} sB {sb}", m.name())
            };
            if p.magnitude_term {
                series.push(Series {
                    label: tag.clone(),
                    points: of.iter().map(|r| (lg(r.flux_adu), r.mean_x)).collect(),
                    errors: of.iter().map(|r| r.mean_x_err).collect(),
                    line_only: false,
                });
                series.push(Series {
                    label: format!("{tag} after mag term"),
                    points: of
                        .iter()
                        .filter_map(|r| r.mean_x_after_mag.map(|v| (lg(r.flux_adu), v)))
                        .collect(),
                    errors: Vec::new(),
                    line_only: true,
                });
                continue;
            }
            // std errors in log10: d log10(s) = ds / (s ln 10).
            series.push(Series {
                label: tag.clone(),
                points: of.iter().map(|r| (lg(r.flux_adu), lg(r.std_x))).collect(),
                errors: of
                    .iter()
                    .map(|r| r.std_x_err / (r.std_x * std::f64::consts::LN_10))
                    .collect(),
                line_only: false,
            });
            if p.mapping {
                series.push(Series {
                    label: format!("{tag} mapped"),
                    points: of
                        .iter()
                        .filter_map(|r| r.std_x_mapped.map(|v| (lg(r.flux_adu), lg(v))))
                        .collect(),
                    errors: Vec::new(),
                    line_only: false,
                });
            }
            if one_sb {
                series.push(Series {
                    label: format!("{} LSQ prediction", m.name()),
                    points: of.iter().map(|r| (lg(r.flux_adu), lg(r.lsq_x))).collect(),
                    errors: Vec::new(),
                    line_only: true,
                });
            }
        }
        if !p.magnitude_term {
            let of: Vec<&&ladder::Row> = rows
                .iter()
                .filter(|r| r.sigma_b == sb && r.method == p.methods[0])
                .collect();
            series.push(Series {
                label: format!("Cramer-Rao bound sB {sb}"),
                points: of.iter().map(|r| (lg(r.flux_adu), lg(r.bound_x))).collect(),
                errors: Vec::new(),
                line_only: true,
            });
        }
    }
    let title = format!("paper set {set}, FWHM {fwhm:.2} px, R_f {rf} sigma_P");
    let labels = Labels {
        title: &title,
        x: "log10 F (ADU)",
        y: if p.magnitude_term {
            "mean x residual (px)"
        } else {
            "log10 std of x residuals (px)"
        },
    };
    lines::write(stem, &series, &labels).map_err(|e| Error::Plot {
        path: stem.to_path_buf(),
        message: e.to_string(),
    })
}

/// std / Cramer-Rao bound against flux: how far each method stays from the bound, level by level.
fn bound_ratio_plot(
    rows: &[&ladder::Row],
    p: &Params,
    stem: &Path,
    set: u8,
    rf: f64,
) -> Result<(), Error> {
    let mut series = Vec::new();
    let mut sigma_bs: Vec<f64> = Vec::new();
    for r in rows {
        if !sigma_bs.contains(&r.sigma_b) {
            sigma_bs.push(r.sigma_b);
        }
    }
    for &sb in &sigma_bs {
        for &m in &p.methods {
            let of: Vec<&&ladder::Row> = rows
                .iter()
                .filter(|r| r.sigma_b == sb && r.method == m)
                .collect();
            series.push(Series {
                label: format!("{} sB {sb}", m.name()),
                points: of
                    .iter()
                    .map(|r| (r.flux_adu.log10(), r.std_x / r.bound_x))
                    .collect(),
                errors: of.iter().map(|r| r.std_x_err / r.bound_x).collect(),
                line_only: false,
            });
        }
    }
    let title = format!("paper set {set}, R_f {rf} sigma_P: std over the Cramer-Rao bound");
    let labels = Labels {
        title: &title,
        x: "log10 F (ADU)",
        y: "std(x) / bound",
    };
    lines::write(stem, &series, &labels).map_err(|e| Error::Plot {
        path: stem.to_path_buf(),
        message: e.to_string(),
    })
}

pub const PHASE_COLUMNS: &str = "fwhm_px,sigma_p_px,method,phase,bias_px,offset_px";

pub fn phase(
    rows: &[phase::Row],
    out: &Path,
    plots: bool,
    log: Vec<String>,
) -> Result<Summary, Error> {
    let mut t = format!("{PHASE_COLUMNS}\n");
    for r in rows {
        let _ = writeln!(
            t,
            "{},{:.6},{},{:.6},{:.6e},{:.6e}",
            r.fwhm_px,
            r.sigma_p_px,
            r.method.name(),
            r.phase,
            r.bias_px,
            r.offset_px
        );
    }
    let table = out.join("experiment.csv");
    write_file(&table, &t)?;
    let mut plot_paths: Vec<PathBuf> = Vec::new();
    if plots {
        let mut keys: Vec<(f64, crate::center::Method)> = Vec::new();
        for r in rows {
            if !keys.contains(&(r.fwhm_px, r.method)) {
                keys.push((r.fwhm_px, r.method));
            }
        }
        let series: Vec<Series> = keys
            .iter()
            .map(|&(f, m)| Series {
                label: format!("{} FWHM {f}", m.name()),
                points: rows
                    .iter()
                    .filter(|r| r.fwhm_px == f && r.method == m)
                    .map(|r| (r.phase, r.bias_px))
                    .collect(),
                errors: Vec::new(),
                line_only: true,
            })
            .collect();
        let stem = out.join("experiment");
        lines::write(
            &stem,
            &series,
            &Labels {
                title: "pixel-phase bias, noise-free Moffat beta 1.2",
                x: "x pixel phase (px)",
                y: "x_meas - x_true, less the mean (px)",
            },
        )
        .map_err(|e| Error::Plot {
            path: stem.clone(),
            message: e.to_string(),
        })?;
        plot_paths.push(stem.with_extension("png"));
    }
    Ok(Summary {
        table,
        plots: plot_paths,
        rows: rows.len(),
        log,
    })
}
