//! Runs a validated pipeline file: run-level stages (simulate, premium) around one parallel pass
//! over the frames for the per-frame stages.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::config::{OnFrameError, Stage};
use super::error::{StageError, one_line};
use super::frames::{self, FrameInput};
use super::interrupt;
use super::job::{self, FrameResult};
use super::log::{FrameLog, RunLog};
use super::outdir::{self, OutputMode};
use super::plan::Plan;
use super::resume;
use super::rows::{ASTROMETRY_COLUMNS, CENTER_COLUMNS, PLATE_COLUMNS, PREMIUM_COLUMNS, PremiumRow};
use super::shard::{Failed, Merge, Part};
use super::{PipelineError, PipelineFile, products};
use crate::{catalog, premium};

/// Runs `file` with outputs in `out`; `mode` says what to do with an earlier run's products
/// there (docs/products.md#the-output-folder), `part` which of the run's work is this
/// process's (docs/cluster.md).
pub fn run(
    file: &PipelineFile,
    out: &Path,
    threads: Option<usize>,
    mode: OutputMode,
    part: &Part,
) -> Result<(), PipelineError> {
    let resolved = file.to_resolved_toml()?;
    let frames = if file.input.frames.is_empty() {
        (Vec::new(), 0)
    } else {
        frames::expand(file, out)?
    };
    let lock = outdir::prepare(out, mode, &resolved, &inputs_of(file, &frames.0))?;
    products::write_atomic(&out.join("pipeline.resolved.toml"), resolved.as_bytes())?;
    let log = RunLog::create(&out.join("run.log"))?;
    log.line(format!(
        "astroplate {} run `{}` from {}",
        env!("CARGO_PKG_VERSION"),
        file.run.name,
        file.source.display()
    ))?;
    if let Some(pid) = lock.stale_pid {
        log.line(format!(
            "lock: taken over from process {pid}, which no longer runs"
        ))?;
    }
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(asked) = threads {
        // More threads than cores only costs memory and stacks (100000 never started, issue 15).
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let n = asked.clamp(1, cores);
        if n != asked {
            log.line(format!(
                "threads: {asked} asked, {n} used (the machine has {cores} cores)"
            ))?;
        }
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|source| stage_err("run", StageError::Threads { threads, source }))?;
    let result = pool.install(|| execute(file, out, frames, (mode, part), &log));
    match &result {
        Err(e @ PipelineError::Interrupted { .. }) => {
            let _ = log.line(one_line(e));
        }
        Err(e) => {
            let _ = log.line(format!("failed: {}", one_line(e)));
        }
        Ok(()) => {}
    }
    if let Some(times) = crate::timing::report() {
        eprint!("{times}");
    }
    result
}

fn stage_err(stage: &str, source: impl Into<StageError>) -> PipelineError {
    PipelineError::Stage {
        stage: stage.into(),
        source: Box::new(source.into()),
    }
}

/// Every file the run reads, which its products must not be.
fn inputs_of(file: &PipelineFile, frames: &[FrameInput]) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = frames.iter().map(|f| f.path.clone()).collect();
    v.push(file.source.clone());
    v.extend(file.input.catalog.iter().map(|c| file.resolve(c)));
    v.extend(centroid_tables(file));
    v
}

/// The `load_centers` stage's tables (the centroids and the optional frame table), resolved.
fn centroid_tables(file: &PipelineFile) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for s in &file.stages {
        if let Stage::LoadCenters(p) = s {
            v.push(file.resolve(&p.path));
            v.extend(p.frames_path.iter().map(|f| file.resolve(f)));
        }
    }
    v
}

fn execute(
    file: &PipelineFile,
    out: &Path,
    (mut inputs, left_out): (Vec<FrameInput>, usize),
    (mode, part): (OutputMode, &Part),
    log: &RunLog,
) -> Result<(), PipelineError> {
    if left_out > 0 {
        log.line(format!(
            "[input] frames: {left_out} matching files left out: products of an earlier run (the output folder's frames/ and sim/)"
        ))?;
    }
    let mut catalog_path = file.input.catalog.as_ref().map(|c| file.resolve(c));
    let find = |name: &str| file.stages.iter().find(|s| s.name() == name);

    if let Some(Stage::Experiment(p)) = find("experiment") {
        let s = crate::experiment::run(p, out, file.output.plots)
            .map_err(|e| stage_err("experiment", e))?;
        for line in &s.log {
            log.line(format!("experiment: {line}"))?;
        }
        return log.line(format!(
            "done: experiment, {} rows -> {}, {} plots",
            s.rows,
            s.table.display(),
            s.plots.len()
        ));
    }

    if let Some(Stage::Simulate(p)) = find("simulate") {
        // Alone (`astroplate simulate`) it writes into the output folder itself; before other
        // stages into `sim/` beside their products.
        let dir = if file.stages.len() == 1 {
            out.to_path_buf()
        } else {
            out.join("sim")
        };
        let summary = crate::simulate::run(p, &dir).map_err(|e| stage_err("simulate", e))?;
        log.line(format!(
            "simulate: {} frames, {} truth rows -> {}",
            summary.frames.len(),
            summary.truth_rows,
            dir.display()
        ))?;
        inputs = frames::from_paths(summary.frames.clone());
        catalog_path = catalog_path.or(summary.catalog.clone());
    }

    let catalog = match (find("match"), &catalog_path) {
        (Some(_), Some(path)) => {
            let c = catalog::read(path, &file.catalog).map_err(|e| stage_err("match", e))?;
            log.line(format!(
                "catalogue {}: {} stars{}",
                path.display(),
                c.stars.len(),
                c.stats.dropped()
            ))?;
            let no_pm = c.without_pm();
            if no_pm > 0 {
                log.warn(format!(
                    "catalogue {}: {no_pm} of {} stars have no proper motion: they are used at the catalogue \
                     epoch, with {} mas/yr of unknown motion in their errors where the catalogue gives \
                     position errors",
                    path.display(),
                    c.stars.len(),
                    catalog::UNKNOWN_PM_MAS_YR
                ))?;
            }
            Some(c)
        }
        _ => None,
    };
    let loaded = match find("load_centers") {
        Some(Stage::LoadCenters(p)) => {
            let l = crate::load_centers::run(p, &file.base_dir)
                .map_err(|e| stage_err("load_centers", e))?;
            log.line(format!(
                "load_centers: {} frames, {} stars, frame {} x {} px",
                l.frames.len(),
                l.frames.iter().map(|f| f.stars.len()).sum::<usize>(),
                l.width_px,
                l.height_px
            ))?;
            inputs = l
                .frames
                .iter()
                .enumerate()
                .map(|(index, f)| FrameInput {
                    index,
                    name: f.name.clone(),
                    path: Default::default(),
                })
                .collect();
            Some(l)
        }
        _ => None,
    };
    let plan = Plan::resolve(file, catalog.as_ref(), out.join("frames"))?;
    if plan.detect.is_none() && loaded.is_none() {
        return Ok(());
    }
    // Besides its own file, what a frame's products are made from (for --resume).
    let mut tables: Vec<PathBuf> = catalog_path.iter().cloned().collect();
    tables.extend(centroid_tables(file));
    let key = resume::run_key(&tables)?;
    let shard_frames;
    let mine: &[FrameInput] = match part {
        Part::Shard(s) => {
            shard_frames = s.take(&inputs);
            &shard_frames
        }
        Part::Merge(m) => {
            log.line(m.describe())?;
            m.gather(&inputs, &plan.parts_dir)?;
            &inputs
        }
        Part::Whole => &inputs,
    };
    let (results, failures) = run_frames(
        &plan,
        mine,
        loaded.as_ref(),
        (mode == OutputMode::Resume, &key),
        (part, file.run.on_frame_error),
        log,
    )?;
    if let Part::Shard(s) = part {
        let failed: Vec<Failed> = failures.into_iter().flatten().collect();
        let n_failed = failed.len();
        super::shard::record(out, file, *s, mine, failed)?;
        return log.line(format!(
            "done: shard {s}, {} frames reduced, {n_failed} failed; `astroplate merge` makes the run's products of the shards",
            mine.len() - n_failed
        ));
    }
    let errors: Vec<Option<String>> = failures.into_iter().map(|f| f.map(|f| f.error)).collect();
    write_products(out, &results)?;
    if let Some(Stage::Premium(p)) = find("premium") {
        let order = file.method_names();
        run_premium(out, &inputs, &results, catalog.as_ref(), (p, &order), log)?;
    }
    let failed = results.iter().filter(|r| r.is_none()).count();
    // A frame on which a method, the match or a plate failed alone is reduced, with warnings
    // (docs/products.md#when-a-method-fails); the summary counts them apart.
    let partial = results
        .iter()
        .flatten()
        .filter(|r| !r.failed_alone.is_empty())
        .count();
    let partial = match partial {
        0 => String::new(),
        n => format!(" ({n} without a method or stage that failed alone, see the warnings)"),
    };
    log.line(format!(
        "done: {} frames reduced{partial}, {failed} failed",
        results.len() - failed
    ))?;
    super::report::write(
        out,
        &super::report::Run {
            name: &file.run.name,
            source: &file.source,
            inputs: &inputs,
            results: &results,
            errors: &errors,
        },
    )
}

/// The frames' results in frame order (None for a failed frame), and why each failed frame failed.
type FrameOutcomes = (Vec<Option<FrameResult>>, Vec<Option<Failed>>);

/// The per-frame pass, in parallel; results in frame order (None for a failed frame), and why
/// each failed frame failed. With `resume`, a frame whose checkpoint matches its input is taken
/// from its products; a merge takes every frame so, or as it failed in its shard.
fn run_frames(
    plan: &Plan,
    inputs: &[FrameInput],
    loaded: Option<&crate::load_centers::LoadedCenters>,
    (resume, key): (bool, &str),
    (part, policy): (&Part, OnFrameError),
    log: &RunLog,
) -> Result<FrameOutcomes, PipelineError> {
    let merge: Option<&Merge> = match part {
        Part::Merge(m) => Some(m),
        _ => None,
    };
    if resume {
        // A frame that has left the frame list leaves no products behind, as in a new run.
        let names: Vec<&str> = inputs.iter().map(|f| f.name.as_str()).collect();
        let stale = outdir::stale_frames(&plan.parts_dir, &names);
        for d in &stale {
            outdir::clear_frame(d)?;
            let _ = std::fs::remove_dir(d);
        }
        if !stale.is_empty() {
            log.line(format!(
                "resume: removed the products of {} frames no longer among the inputs",
                stale.len()
            ))?;
        }
    }
    let _pass = interrupt::FramePass::start();
    let progress = super::progress::Progress::new(inputs.len());
    let reused = std::sync::atomic::AtomicUsize::new(0);
    // None: not started, a stop having been asked for.
    type Outcome = Option<Result<FrameResult, Failed>>;
    let outcomes: Vec<Result<Outcome, PipelineError>> = inputs
        .par_iter()
        .map(|f| {
            if interrupt::requested() {
                return Ok(None);
            }
            if let Some(failed) = merge.and_then(|m| m.failed(&f.name)) {
                progress.done(&f.name, false);
                log.frame(f.index, &f.name, &failed.log(), Some(&failed.error))?;
                return Ok(Some(Err(failed.clone())));
            }
            let hashing = crate::timing::span("checkpoint hash");
            let input = resume::fingerprint(f, key);
            drop(hashing);
            let earlier = match (resume || merge.is_some(), &input) {
                (true, Some(input)) => resume::load(&plan.parts_dir, f, input),
                _ => None,
            };
            let (r, flog) = match earlier {
                Some((r, flog)) => {
                    reused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    (Ok(r), flog)
                }
                None => {
                    if let Some(m) = merge {
                        return Err(m.stale(&f.name));
                    }
                    if resume {
                        outdir::clear_frame(&plan.parts_dir.join(&f.name))?;
                    }
                    let mut flog = FrameLog::default();
                    let r = match loaded {
                        Some(l) => job::process_loaded(
                            plan,
                            f,
                            &l.frames[f.index],
                            (l.width_px, l.height_px),
                            &mut flog,
                        ),
                        None => job::process(plan, f, &mut flog),
                    };
                    if let (Ok(r), Some(input)) = (&r, input) {
                        resume::save(&plan.parts_dir, f, input, r, &flog)?;
                    }
                    (r, flog)
                }
            };
            progress.done(&f.name, r.is_ok());
            let r = r.map_err(|e| one_line(&e));
            log.frame(
                f.index,
                &f.name,
                &flog,
                r.as_ref().err().map(String::as_str),
            )?;
            Ok(Some(r.map_err(|e| Failed::new(&f.name, &e, &flog))))
        })
        .collect();
    progress.finish();
    log.order_frames()?;
    if resume {
        log.line(format!(
            "resume: {} of {} frames taken from the earlier run's products",
            reused.into_inner(),
            inputs.len()
        ))?;
    }
    let outcomes = outcomes.into_iter().collect::<Result<Vec<Outcome>, _>>()?;
    if outcomes.iter().any(Option::is_none) {
        return Err(PipelineError::Interrupted {
            finished: outcomes.iter().flatten().filter(|r| r.is_ok()).count(),
            total: inputs.len(),
            out: plan
                .parts_dir
                .parent()
                .unwrap_or(&plan.parts_dir)
                .to_path_buf(),
        });
    }
    let (results, errors): (Vec<_>, Vec<_>) = outcomes
        .into_iter()
        .flatten()
        .map(|r| match r {
            Ok(res) => (Some(res), None),
            Err(failed) => (None, Some(failed)),
        })
        .unzip();
    let failures: Vec<&Failed> = errors.iter().flatten().collect();
    // A shard whose frames all failed is not a run that did: the merge judges the whole.
    let all_failed = failures.len() == inputs.len() && !matches!(part, Part::Shard(_));
    if !failures.is_empty() && (policy == OnFrameError::Fail || all_failed) {
        return Err(PipelineError::FramesFailed {
            failed: failures.len(),
            total: inputs.len(),
            first: failures[0].error.clone(),
        });
    }
    Ok((results, errors))
}

fn write_products(out: &Path, results: &[Option<FrameResult>]) -> Result<(), PipelineError> {
    let ok = || results.iter().flatten();
    let centers: Vec<_> = ok().flat_map(|r| r.centers.iter()).collect();
    products::write_csv(&out.join("centers.csv"), CENTER_COLUMNS, &centers)?;
    if !ok().any(|r| !r.plates.is_empty()) {
        // None of an earlier attempt's (a resumed run whose frames changed) is left.
        for name in ["astrometry.csv", "plates.csv"] {
            let _ = std::fs::remove_file(out.join(name));
        }
    } else {
        let astrometry: Vec<_> = ok().flat_map(|r| r.astrometry.iter()).collect();
        let plates: Vec<_> = ok().flat_map(|r| r.plates.iter()).collect();
        products::write_csv(&out.join("astrometry.csv"), ASTROMETRY_COLUMNS, &astrometry)?;
        products::write_csv(&out.join("plates.csv"), PLATE_COLUMNS, &plates)?;
    }
    // No advice.csv of an earlier run may outlive a run without `auto` (docs/advise.md).
    let advice: Vec<_> = ok().filter_map(|r| r.advice.as_ref()).collect();
    match advice.is_empty() {
        true => {
            let _ = std::fs::remove_file(out.join(ADVICE_FILE));
        }
        false => products::write_csv(&out.join(ADVICE_FILE), &super::advise::HEADER, &advice)?,
    }
    Ok(())
}

/// The run's table of method `auto`'s advice.
pub const ADVICE_FILE: &str = "advice.csv";

fn run_premium(
    out: &Path,
    inputs: &[FrameInput],
    results: &[Option<FrameResult>],
    catalog: Option<&catalog::Catalog>,
    (params, order): (&premium::Params, &[&str]),
    log: &RunLog,
) -> Result<(), PipelineError> {
    let catalog = catalog.ok_or_else(|| stage_err("premium", premium::Error::NoCatalogue))?;
    let epochs: Vec<f64> = results
        .iter()
        .flatten()
        .filter_map(|r| r.epoch_jyear)
        .collect();
    if epochs.is_empty() {
        return Err(stage_err("premium", premium::Error::NoEpoch));
    }
    let mean_epoch = epochs.iter().sum::<f64>() / epochs.len() as f64;
    let stars = premium::catalogue_at_epoch(&catalog.stars, mean_epoch);
    // The methods with a plate on some frame, in the order the pipeline asks for them, so that
    // the default reference does not depend on which frame a method failed on.
    let mut methods: Vec<String> = Vec::new();
    for r in results.iter().flatten() {
        for p in &r.plates {
            if !methods.contains(&p.method) {
                methods.push(p.method.clone());
            }
        }
    }
    methods.sort_by_key(|m| order.iter().position(|o| o == m).unwrap_or(order.len()));
    let n_frames = inputs.len();
    let premiums: Vec<premium::Premium> = methods
        .iter()
        .map(|m| {
            premium::run(
                &method_residuals(m, inputs, results),
                &stars,
                n_frames,
                params,
            )
        })
        .collect();
    let names: Vec<&str> = methods.iter().map(String::as_str).collect();
    // A reference that got no plate on any frame leaves the differences out, not the premium.
    let reference = match premium::reference_index(params, &names) {
        Ok(k) => Some(k),
        Err(e) if !names.is_empty() => {
            log.warn(format!("premium: no paired differences: {e}"))?;
            None
        }
        Err(_) => None,
    };
    let d_vs = |r: Option<usize>| r.map(|r| methods[r].clone()).unwrap_or_default();
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    let mut series = Vec::new();
    for (i, (m, p)) in methods.iter().zip(&premiums).enumerate() {
        if let Ok(f) = &p.curve {
            let e = p.curve_errors.as_ref();
            let err = |g: fn(&premium::CurveErrors) -> f64| e.map_or(f64::NAN, g);
            curves.push(super::rows::CurveRow {
                method: m.clone(),
                s_0_mas: f.curve.s_0_mas,
                s_0_err_mas: err(|e| e.s_0_mas),
                s_inf_mas: f.curve.s_inf_mas,
                s_inf_err_mas: err(|e| e.s_inf_mas),
                s0_arcsec: f.curve.s0_arcsec,
                s0_err_arcsec: err(|e| e.s0_arcsec),
                w_arcsec: f.curve.w_arcsec,
                w_err_arcsec: err(|e| e.w_arcsec),
                chi2: f.chi2,
                n_bins: f.n_bins,
                replicates_fitted: e.map_or(0, |e| e.fitted),
                replicates: e.map_or(0, |e| e.drawn),
            });
        }
        log_premium(log, m, p, params)?;
        let diffs = match reference {
            Some(r) if r != i => premium::paired(&premiums[r], p, n_frames, params),
            _ => Vec::new(),
        };
        if let Some(d) = diffs.iter().find(|d| d.d2_mas2.is_finite()) {
            log.line(format!(
                "premium: {m} against {}: d_center {:.2} +- {:.2} mas per star at {:.0}-{:.0}\" ({} pairs, z {:.1})",
                d_vs(reference),
                d.d_center_mas(),
                d.d_err_mas,
                d.sep_lo_arcsec,
                d.sep_lo_arcsec + params.bin_width_arcsec,
                d.n_pairs,
                d.z()
            ))?;
        }
        series.extend(plot_series(m, p));
        rows.extend(p.bins.iter().enumerate().map(|(b, bin)| {
            let d = diffs.get(b);
            let nan = f64::NAN;
            PremiumRow {
                method: m.clone(),
                sep_lo_arcsec: bin.sep_lo_arcsec,
                sep_hi_arcsec: bin.sep_hi_arcsec,
                n_pairs: bin.n_pairs,
                std_mas: bin.median_mas,
                mean_mas: bin.mean_mas,
                std_xi_mas: bin.median_xi_mas,
                std_eta_mas: bin.median_eta_mas,
                std_err_mas: bin.err_mas,
                vs_method: d.map(|_| d_vs(reference)).unwrap_or_default(),
                d_center_mas: d.map_or(nan, premium::Difference::d_center_mas),
                d_center_err_mas: d.map_or(nan, |d| d.d_err_mas),
                d_center_z: d.map_or(nan, premium::Difference::z),
                std_rho_mas: bin.median_rho_mas,
                n_rejected: bin.n_rejected,
            }
        }));
    }
    products::write_csv(&out.join("premium.csv"), PREMIUM_COLUMNS, &rows)?;
    products::write_csv(
        &out.join("premium_curve.csv"),
        super::rows::CURVE_COLUMNS,
        &curves,
    )?;
    let labels = crate::report::lines::Labels {
        title: "precision premium",
        x: "pair separation (arcsec)",
        y: "std of separation residual (mas)",
    };
    crate::report::lines::write(&out.join("premium"), &series, &labels)
        .map_err(|e| stage_err("premium", e))
}

/// One method's plate residuals of its unflagged matched stars, by frame: those the plate's
/// clipping left out too, since the premium's own per-pair rejection judges them pair by pair.
fn method_residuals(
    m: &str,
    inputs: &[FrameInput],
    results: &[Option<FrameResult>],
) -> Vec<premium::Residual> {
    inputs
        .iter()
        .zip(results)
        .filter_map(|(f, r)| r.as_ref().map(|r| (f.index, r)))
        .flat_map(|(k, r)| {
            r.astrometry
                .iter()
                .filter(|a| a.method == m && a.flags & crate::flags::UNUSABLE == 0)
                .map(move |a| premium::Residual {
                    frame: k,
                    source_id: a.source_id,
                    dxi_mas: a.dxi_mas,
                    deta_mas: a.deta_mas,
                })
        })
        .collect()
}

fn log_premium(
    log: &RunLog,
    m: &str,
    p: &premium::Premium,
    params: &premium::Params,
) -> Result<(), PipelineError> {
    log.line(format!(
        "premium: {m}: {} pairs, {} bins{}",
        p.pairs.len(),
        p.bins.len(),
        match (&p.curve, p.bins.first()) {
            (Ok(f), _) => {
                let c = &f.curve;
                let e = |v: Option<f64>| {
                    v.filter(|v| v.is_finite())
                        .map_or(String::new(), |v| format!(" +- {v:.2}"))
                };
                let ce = p.curve_errors.as_ref();
                format!(
                    ", curve S_0 {:.2}{} mas, S_inf {:.2}{} mas, s_0 {:.1}{}\", w {:.1}{}\", chi2 {:.2} over {} bins",
                    c.s_0_mas,
                    e(ce.map(|e| e.s_0_mas)),
                    c.s_inf_mas,
                    e(ce.map(|e| e.s_inf_mas)),
                    c.s0_arcsec,
                    e(ce.map(|e| e.s0_arcsec)),
                    c.w_arcsec,
                    e(ce.map(|e| e.w_arcsec)),
                    f.chi2,
                    f.n_bins
                ) + &ce.map_or(String::new(), |e| {
                    format!(", errors from the {} of {} bootstrap draws that give a curve", e.fitted, e.drawn)
                })
            }
            (Err(why), Some(b)) => format!(", first bin {:.2} mas, no curve: {why}", b.median_mas),
            _ => String::new(),
        }
    ))?;
    if p.bins.is_empty() {
        log.warn(format!(
            "premium: {m}: no separation bin has {} pairs (stars brighter than G = {} measured on enough frames)",
            params.min_pairs_per_bin, params.g_max
        ))?;
    }
    Ok(())
}

/// The method's bins as a line, and its fitted curve as another over the bins' range.
fn plot_series(m: &str, p: &premium::Premium) -> Vec<crate::report::lines::Series> {
    let mut series = vec![crate::report::lines::Series {
        label: m.to_string(),
        points: p
            .bins
            .iter()
            .map(|b| (0.5 * (b.sep_lo_arcsec + b.sep_hi_arcsec), b.median_mas))
            .collect(),
        errors: p.bins.iter().map(|b| b.err_mas).collect(),
        line_only: false,
    }];
    if let (Ok(f), Some(first), Some(last)) = (&p.curve, p.bins.first(), p.bins.last()) {
        let (lo, hi) = (
            0.5 * (first.sep_lo_arcsec + first.sep_hi_arcsec),
            0.5 * (last.sep_lo_arcsec + last.sep_hi_arcsec),
        );
        series.push(crate::report::lines::Series {
            label: format!("{m} fit"),
            points: (0..=100)
                .map(|k| lo + (hi - lo) * k as f64 / 100.0)
                .map(|s| (s, f.curve.eval(s)))
                .collect(),
            errors: Vec::new(),
            line_only: true,
        });
    }
    // The band the bootstrap's curves span (16-84 %), as two thin lines named once.
    if let Some(e) = p.curve_errors.as_ref().filter(|e| !e.band.is_empty()) {
        for (k, pick) in [
            |b: &(f64, f64, f64)| (b.0, b.1),
            |b: &(f64, f64, f64)| (b.0, b.2),
        ]
        .into_iter()
        .enumerate()
        {
            series.push(crate::report::lines::Series {
                label: if k == 0 {
                    format!("{m} fit 68 % band")
                } else {
                    String::new()
                },
                points: e.band.iter().map(pick).collect(),
                errors: Vec::new(),
                line_only: true,
            });
        }
    }
    series
}
