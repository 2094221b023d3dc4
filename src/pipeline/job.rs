//! The per-frame work: read, detect, center, then the one astrometry path (`astrometry`). A pure
//! function of the frame and the run's resolved parameters, so frames run in parallel and the
//! results do not depend on the thread count. Rows are made here, when the products are written.

use std::path::Path;

use super::context::FrameContext;
use super::error::{StageError, one_line};
use super::frames::FrameInput;
use super::log::FrameLog;
use super::plan::Plan;
use super::rows::{AstrometryRow, CenterRow, PlateRow, RADEC_PLATE, RADEC_WCS, fits};
use super::{PipelineError, products};
use crate::astrometry::{self, FrameInfo, FrameMatch, MethodPlate, Stars};
use crate::center::{self, Center, Method, SimulatedTruth};
use crate::crossmatch::Detection;
use crate::{detect, flags, load_centers, plate};

/// The label of centres read by `load_centers` in the products' method column.
pub const LOADED: &str = "loaded";

/// A finished frame's rows.
#[derive(Debug, Default, Clone)]
pub struct FrameResult {
    pub centers: Vec<CenterRow>,
    pub astrometry: Vec<AstrometryRow>,
    pub plates: Vec<PlateRow>,
    pub epoch_jyear: Option<f64>,
    /// What failed alone on this frame ("stage: reason"), each also a warning in its log: a
    /// method that could not run, a match or a method's plate that failed. The frame's other
    /// products are kept (docs/products.md#when-a-method-fails).
    pub failed_alone: Vec<String>,
    /// The advice of method `auto` on this frame (docs/advise.md).
    pub advice: Option<super::advise::Row>,
}

/// Logs and records a stage or method that failed alone on the frame.
fn failed_alone(
    stage: &str,
    what: &str,
    e: &(dyn std::error::Error + 'static),
    kept: &str,
    log: &mut FrameLog,
    result: &mut FrameResult,
) {
    let why = one_line(e);
    log.warn(stage, format!("{what}{why}; {kept}"));
    result.failed_alone.push(format!("{stage}: {what}{why}"));
}

pub(super) fn fail(
    frame: &FrameInput,
    stage: &str,
    source: impl Into<StageError>,
) -> PipelineError {
    PipelineError::Frame {
        frame: frame.name.clone(),
        stage: stage.to_string(),
        source: Box::new(source.into()),
    }
}

/// A frame's measured stars by method, aligned with its detections.
struct Measured<'a> {
    detected: &'a [Detection],
    methods: Vec<(&'static str, &'a [Center])>,
}

/// Reads a FITS frame with the run's `[instrument]` and `[input]` values applied: its pixels,
/// its facts and what the simulator's header keys say (stage `read`).
pub(super) fn read(
    plan: &Plan,
    frame: &FrameInput,
) -> Result<(crate::image::Image, FrameContext, SimulatedTruth), PipelineError> {
    let timed = crate::timing::span("read");
    let (image, header) = crate::image::read_image(&frame.path, plan.hdu.clone())
        .map_err(|e| fail(frame, "read", e))?;
    drop(timed);
    let ctx = FrameContext::new(&frame.path, &header, &image, plan)
        .map_err(|e| fail(frame, "read", e))?;
    let truth = SimulatedTruth::from_header(&header).map_err(|e| fail(frame, "read", e))?;
    Ok((image, ctx, truth))
}

/// Runs the per-frame stages on one FITS frame and writes its part files.
pub fn process(
    plan: &Plan,
    frame: &FrameInput,
    log: &mut FrameLog,
) -> Result<FrameResult, PipelineError> {
    let (image, ctx, truth) = read(plan, frame)?;
    log.info(
        "read",
        format!(
            "{} x {} px, epoch J{:.4}",
            image.width,
            image.height,
            ctx.epoch_jyear.unwrap_or(f64::NAN)
        ),
    );
    if let Some(why) = &ctx.wcs_unused {
        log.warn(
            "read",
            format!("header WCS not used ({why}): the frame is reduced in pixels, RA/Dec only through a plate"),
        );
    }
    let mut result = FrameResult {
        epoch_jyear: ctx.epoch_jyear,
        ..Default::default()
    };
    let Some(dp) = plan.detect else {
        return Ok(result);
    };
    let timed = crate::timing::span("detect");
    let det = detect::run(&image, ctx.saturation_adu, dp).map_err(|e| fail(frame, "detect", e))?;
    drop(timed);
    let n_flagged = det
        .detections
        .iter()
        .filter(|d| d.flags & flags::UNUSABLE != 0)
        .count();
    log.info(
        "detect",
        format!(
            "{} stars ({n_flagged} flagged), FWHM {:.3} px from {} of {} stars, background rms {:.3}",
            det.detections.len(),
            det.fwhm_px,
            det.fwhm_source.describe(),
            det.fwhm_stars,
            det.background.sigma_bg
        ),
    );
    for n in &det.notes {
        log.info("detect", n.clone());
    }
    for w in &det.warnings {
        log.warn("detect", w.clone());
    }
    let Some(cp) = plan.center else {
        return Ok(result);
    };
    let noise = center::FrameNoise {
        gain_e_per_adu: ctx.gain_e_per_adu,
        read_noise_e: ctx.read_noise_e,
        truth: Some(&truth),
    };
    // `auto` is a choice among the other methods: advised and run after them.
    let plain = center::Params {
        methods: cp
            .methods
            .iter()
            .copied()
            .filter(|&m| m != Method::Auto)
            .collect(),
        ..cp.clone()
    };
    let mut measured = match plain.methods.is_empty() {
        true => center::FrameCenters::default(),
        false => center::run(&image, &det, &noise, &plain).map_err(|e| fail(frame, "center", e))?,
    };
    let (mut chosen, mut auto_failed) = (None, None);
    if plain.methods.len() < cp.methods.len() {
        let known = (!plain.methods.is_empty()).then_some(&measured);
        let timed = crate::timing::span("center: auto");
        let auto = crate::advise::centre(&image, &det, &noise, cp, known);
        drop(timed);
        match auto {
            Ok(crate::advise::Chosen {
                advice,
                centres,
                report,
            }) => {
                let row = super::advise::Row::new(frame.name.clone(), &advice);
                log.info("center", describe_choice(&row));
                chosen = Some(row.method.clone());
                result.advice = Some(row);
                measured.centers.insert(Method::Auto, centres);
                measured.reports.push(report);
            }
            Err(e) => {
                auto_failed = Some(format!("auto: {}", one_line(&e)));
                let kept = "the other methods' centres are kept";
                failed_alone("center", "method auto: ", &e, kept, log, &mut result);
            }
        }
    }
    for r in &measured.reports {
        for w in &r.warnings {
            log.warn("center", format!("epsf: {w}"));
        }
        let name = r.method.name();
        match &r.unavailable {
            Some(e) => {
                let what = format!("method {name} cannot run on this frame: ");
                let kept = "the other methods' centres are kept";
                failed_alone("center", &what, e, kept, log, &mut result);
            }
            None => {
                let centres = measured.centers.get(r.method).unwrap_or_default();
                let reasons = flags::count_failures(centres.iter().map(|c| c.flags));
                let by_reason = if reasons.is_empty() {
                    String::new()
                } else {
                    format!(" ({reasons})")
                };
                log.info(
                    "center",
                    format!(
                        "{name}: {} fitted, {} failed{by_reason}",
                        r.fitted, r.failed
                    ),
                )
            }
        }
    }
    // The frame fails only when no method gave a single centre (docs/products.md).
    let any_centre = measured
        .centers
        .iter()
        .any(|(_, cs)| cs.iter().any(|c| c.flags & flags::FIT_FAILED == 0));
    if !any_centre {
        let methods = measured
            .reports
            .iter()
            .map(|r| match &r.unavailable {
                Some(e) => format!("{}: {}", r.method.name(), one_line(e)),
                None => format!("{}: 0 of {} fitted", r.method.name(), r.failed),
            })
            .chain(auto_failed)
            .collect::<Vec<_>>()
            .join("; ");
        let e = center::Error::NothingMeasured {
            detections: det.detections.len(),
            methods,
        };
        return Err(fail(frame, "center", e));
    }
    if let Some(field) = &measured.epsf {
        let dir = plan.parts_dir.join(&frame.name);
        std::fs::create_dir_all(&dir).map_err(|source| {
            let path = dir.clone();
            fail(frame, "center", StageError::Io { path, source })
        })?;
        center::epsf::products::write_products(&dir, center::Method::Epsf.name(), field)
            .map_err(|e| fail(frame, "center", e))?;
    }
    let detected: Vec<Detection> = det
        .detections
        .iter()
        .map(|d| Detection {
            x: d.x,
            y: d.y,
            flux: d.flux,
        })
        .collect();
    // In the order of the `methods` key, `auto` wherever it stands.
    let stars = Measured {
        detected: &detected,
        methods: cp
            .methods
            .iter()
            .enumerate()
            .filter(|&(k, m)| !cp.methods[..k].contains(m))
            .filter_map(|(_, &m)| measured.centers.get(m).map(|c| (m.name(), c)))
            .collect(),
    };
    let info = FrameInfo {
        fwhm_px: Some(det.fwhm_px),
        ..ctx.info()
    };
    let timed = crate::timing::span("match + plate");
    solve(plan, frame, &info, &stars, log, &mut result)?;
    drop(timed);
    if let Some(chosen) = &chosen {
        let auto = Method::Auto.name();
        for r in result.centers.iter_mut().filter(|r| r.method == auto) {
            r.chosen_method.clone_from(chosen);
        }
        for r in result.plates.iter_mut().filter(|r| r.method == auto) {
            r.chosen_method.clone_from(chosen);
        }
    }
    let _timed = crate::timing::span("write");
    write_parts(&plan.parts_dir, frame, &result)?;
    Ok(result)
}

/// The frame's log line of `auto`'s choice: what was chosen and what the others would lose.
fn describe_choice(r: &super::advise::Row) -> String {
    format!(
        "auto: {} (R_f {} sigma, weights {}), predicted {:.4} px; the others' predicted losses: {}",
        r.method,
        r.window_sigma,
        r.weights,
        r.predicted_std_px(&r.method).unwrap_or(f64::NAN),
        r.losses_text()
    )
}

/// The per-frame stages after `load_centers`: the frame's centroids were measured elsewhere, so
/// only matching and the plate run, with method `loaded`.
pub fn process_loaded(
    plan: &Plan,
    frame: &FrameInput,
    loaded: &load_centers::LoadedFrame,
    size_px: (f64, f64),
    log: &mut FrameLog,
) -> Result<FrameResult, PipelineError> {
    let epoch = loaded
        .epoch_jyear
        .or_else(|| plan.epoch.and_then(|e| e.julian_year_tt()));
    let pointing = match (loaded.ra_deg, loaded.dec_deg) {
        (Some(a), Some(d)) => Some((a, d)),
        _ => plan.instrument_pointing_deg().or(plan.default_pointing_deg),
    };
    let info = FrameInfo {
        width_px: size_px.0.ceil(),
        height_px: size_px.1.ceil(),
        epoch_jyear: epoch,
        pointing_rad: pointing.map(|(a, d)| (a.to_radians(), d.to_radians())),
        scale_arcsec_per_px: plan.overrides.scale_arcsec_per_px,
        orientation: None,
        wcs: None,
        fwhm_px: None,
    };
    log.info(
        "load_centers",
        format!(
            "{} stars, epoch J{:.4}",
            loaded.stars.len(),
            epoch.unwrap_or(f64::NAN)
        ),
    );
    let detected = loaded.detections();
    let centers = loaded.centers();
    let stars = Measured {
        detected: &detected,
        methods: vec![(LOADED, &centers)],
    };
    let mut result = FrameResult {
        epoch_jyear: epoch,
        ..Default::default()
    };
    solve(plan, frame, &info, &stars, log, &mut result)?;
    write_parts(&plan.parts_dir, frame, &result)?;
    Ok(result)
}

/// Match (once, shared by the methods) and plate (per method); fills the rows of `result`.
fn solve(
    plan: &Plan,
    frame: &FrameInput,
    info: &FrameInfo,
    stars: &Measured,
    log: &mut FrameLog,
    result: &mut FrameResult,
) -> Result<(), PipelineError> {
    let mut plates: Vec<Option<MethodPlate>> = vec![None; stars.methods.len()];
    if let (Some(mp), Some(catalog)) = (plan.matching, plan.catalog) {
        // The first method's centres are matched (all methods fit the same detections).
        let reference = stars.methods.first().map_or(&[][..], |m| m.1);
        let input = Stars {
            detected: stars.detected,
            reference,
        };
        // A match or a plate that fails leaves the centres without plate RA/Dec (the header
        // WCS gives them where the frame has one), not the frame without products.
        let kept = match info.wcs {
            Some(_) => "the centres are kept, RA/Dec from the header WCS",
            None => "the centres are kept without RA/Dec (no header WCS)",
        };
        match astrometry::match_frame(info, &input, &catalog.stars, mp) {
            Err(e) => failed_alone(e.stage(), "", &e, kept, log, result),
            Ok(matched) => {
                log_match(&matched, log);
                if let Some(pp) = plan.plate {
                    for (k, &(label, centers)) in stars.methods.iter().enumerate() {
                        let p = match matched.plate(centers, pp) {
                            Ok(p) => p,
                            Err(e) => {
                                let what = format!("{label}: ");
                                failed_alone("plate", &what, &e, kept, log, result);
                                continue;
                            }
                        };
                        log_plate(label, &p.solution, log);
                        result
                            .plates
                            .push(plate_row(frame, label, &p, &matched, info, pp));
                        let rows = astrometry_rows(frame, label, centers, &p, &matched);
                        write_plate_products(plan, frame, label, &p, &matched, info, centers)?;
                        result.astrometry.extend(rows);
                        plates[k] = Some(p);
                    }
                }
            }
        }
    }
    for (&(label, centers), plate) in stars.methods.iter().zip(&plates) {
        result
            .centers
            .extend(centers.iter().enumerate().map(|(i, c)| {
                let mut row = CenterRow::new(&frame.name, label, c);
                sky_position(&mut row, c, plate.as_ref().map(|p| p.sky_deg[i]), info);
                row
            }));
    }
    Ok(())
}

/// A centre's (ra, dec) and where it comes from: the method's plate, else the frame's header
/// WCS (0-based pixels, as `Center` holds them), else none (docs/products.md).
fn sky_position(row: &mut CenterRow, c: &Center, plate: Option<(f64, f64)>, info: &FrameInfo) {
    if !(c.x.is_finite() && c.y.is_finite()) {
        return;
    }
    let (sky, source) = match (plate, info.wcs) {
        (Some(p), _) => (p, RADEC_PLATE),
        (None, Some(w)) => (w.pixel_to_world(c.x, c.y), RADEC_WCS),
        (None, None) => return,
    };
    if sky.0.is_finite() && sky.1.is_finite() {
        (row.ra, row.dec) = sky;
        row.radec_source = source.to_string();
    }
}

fn log_match(m: &FrameMatch, log: &mut FrameLog) {
    let r = &m.matching;
    log.info(
        "match",
        format!(
            "{} matches ({:?}), scale {:.5}\"/px, rotation {:.3} deg, parity {:?}, centre offset ({:.1}\", {:.1}\"), false-match probability {:.1e}",
            r.pairs.len(),
            r.found,
            r.scale_arcsec_per_px,
            r.rotation_deg,
            r.parity,
            r.offset_xi_arcsec,
            r.offset_eta_arcsec,
            r.false_match_probability
        ),
    );
}

fn log_plate(label: &str, sol: &plate::PlateSolution, log: &mut FrameLog) {
    log.info(
        "plate",
        format!(
            "{label}: order {} ({} constants), {} used, {} rejected, rms {:.2} / {:.2} mas, sigma_extra {:.2} mas, chi2/dof {:.3}",
            sol.order,
            sol.n_constants(),
            sol.n_used,
            sol.n_rejected,
            sol.rms_xi_mas,
            sol.rms_eta_mas,
            sol.errors.sigma_extra_mas,
            sol.errors.chi2_reduced
        ),
    );
    if let Some(fb) = sol.fallback {
        log.warn(
            "plate",
            format!(
                "{label}: only {} stars for order {} (needs {}): fell back to order {}",
                fb.n_stars, fb.requested_order, fb.needed, fb.used_order
            ),
        );
    }
}

fn plate_row(
    frame: &FrameInput,
    label: &str,
    p: &MethodPlate,
    m: &FrameMatch,
    info: &FrameInfo,
    pp: &plate::Params,
) -> PlateRow {
    let sol = &p.solution;
    let (tangent_ra, tangent_dec) = m.tangent_deg();
    PlateRow {
        frame: frame.name.clone(),
        method: label.into(),
        order: sol.order,
        magnitude_term: sol.magnitude_term,
        n_used: sol.n_used,
        n_rejected: sol.n_rejected,
        rms_xi_mas: sol.rms_xi_mas,
        rms_eta_mas: sol.rms_eta_mas,
        requested_order: pp.order,
        n_matched: m.matching.pairs.len(),
        epoch_jyear: info.epoch_jyear.unwrap_or(f64::NAN),
        tangent_ra,
        tangent_dec,
        found: format!("{:?}", m.matching.found).to_lowercase(),
        false_match_probability: m.matching.false_match_probability,
        scale_arcsec_per_px: m.matching.scale_arcsec_per_px,
        rotation_deg: m.matching.rotation_deg,
        parity: format!("{:?}", m.matching.parity).to_lowercase(),
        sigma_extra_mas: sol.errors.sigma_extra_mas,
        chi2_reduced: sol.errors.chi2_reduced,
        chosen_method: label.into(),
    }
}

fn astrometry_rows(
    frame: &FrameInput,
    label: &str,
    centers: &[Center],
    p: &MethodPlate,
    m: &FrameMatch,
) -> Vec<AstrometryRow> {
    p.fitted
        .iter()
        .zip(&p.solution.residuals)
        .map(|(f, res)| {
            let c = &centers[f.star];
            let s = &m.catalogue.stars[f.catalog_index];
            AstrometryRow {
                frame: frame.name.clone(),
                star: c.star,
                method: label.into(),
                source_id: s.source_id,
                x: fits(c.x),
                y: fits(c.y),
                g: s.g_mag.unwrap_or(f64::NAN),
                ra: f.ra_deg,
                dec: f.dec_deg,
                dxi_mas: res.dxi_mas,
                deta_mas: res.deta_mas,
                used: res.used,
                mag_inst: c.instrumental_mag(),
                flags: c.flags | f.flags,
                ra_err_mas: f.ra_err_mas,
                dec_err_mas: f.dec_err_mas,
            }
        })
        .collect()
}

/// The frame's rows, written as soon as it is done, so a run that stops keeps its finished frames.
fn write_parts(dir: &Path, frame: &FrameInput, r: &FrameResult) -> Result<(), PipelineError> {
    use super::rows::{ASTROMETRY_COLUMNS, CENTER_COLUMNS, PLATE_COLUMNS};
    let d = dir.join(&frame.name);
    products::write_csv(&d.join("centers.csv"), CENTER_COLUMNS, &r.centers)?;
    if !r.plates.is_empty() {
        products::write_csv(&d.join("astrometry.csv"), ASTROMETRY_COLUMNS, &r.astrometry)?;
        products::write_csv(&d.join("plates.csv"), PLATE_COLUMNS, &r.plates)?;
    }
    Ok(())
}

/// The plate as a TAN-SIP WCS header (`<method>.wcs.fits`, a 1 x 1 image carrying the cards,
/// IMAGEW/IMAGEH giving the frame size) and, with `[output] plots`, the check plots.
fn write_plate_products(
    plan: &Plan,
    frame: &FrameInput,
    label: &str,
    p: &MethodPlate,
    m: &FrameMatch,
    info: &FrameInfo,
    centers: &[Center],
) -> Result<(), PipelineError> {
    let dir = plan.parts_dir.join(&frame.name);
    std::fs::create_dir_all(&dir).map_err(|source| PipelineError::Write {
        path: dir.clone(),
        source,
    })?;
    let (ra, dec) = m.tangent_deg();
    let sip = plate::to_wcs(&p.solution, ra, dec).map_err(|e| fail(frame, "plate", e))?;
    let mut cards = sip.wcs.to_cards();
    let size = |v: f64, key: &str, what: &str| crate::image::Card::int(key, v as i64, what);
    cards.push(size(info.width_px, "IMAGEW", "frame width (px)"));
    cards.push(size(info.height_px, "IMAGEH", "frame height (px)"));
    let path = dir.join(format!("{label}.wcs.fits"));
    crate::image::write_image(&path, &crate::image::Image::filled(1, 1, 0.0), &cards)
        .map_err(|e| fail(frame, "plate", e))?;
    if plan.plots {
        let stars: Vec<crate::report::plate_plots::PlotStar> = p
            .fitted
            .iter()
            .zip(&p.solution.residuals)
            .map(|(f, r)| {
                let c = &centers[f.star];
                let g = m.catalogue.stars[f.catalog_index].g_mag;
                crate::report::plate_plots::PlotStar {
                    x: c.x,
                    y: c.y,
                    mag: g.filter(|g| g.is_finite()).unwrap_or(c.instrumental_mag()),
                    dxi_mas: r.dxi_mas,
                    deta_mas: r.deta_mas,
                    used: r.used,
                }
            })
            .collect();
        let title = format!("{} {label}", frame.name);
        crate::report::plate_plots::check_plots(
            &dir.join(label),
            &title,
            &stars,
            info.width_px,
            info.height_px,
        )
        .map_err(|e| fail(frame, "plate", e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::pipeline::{PipelineFile, runner, validate};
    use crate::psf::FWHM_PER_SIGMA;
    use crate::simulate::profile::PixelGaussian;
    use crate::testkit::grid_frame;

    /// A frame of 4 stars (too few for an ePSF, `min_stars` = 5) and a catalogue of another part
    /// of the sky: epsf and the match fail alone, with their reasons in run.log, and gauss's
    /// centres are written, within 0.05 px of the truth, without RA/Dec (the frame has no WCS).
    #[test]
    fn a_failed_epsf_and_a_failed_match_keep_the_gauss_centres() {
        let dir = tempfile::tempdir().expect("temp dir");
        let sigma = 1.5;
        let (img, truth) = grid_frame(&PixelGaussian::new(sigma), 2e5, 5.0, 2, 30.0, 7, true);
        crate::image::write_image(&dir.path().join("f.fits"), &img, &[]).expect("frame");
        let mut cat =
            String::from("source_id,ref_epoch,ra,dec,pmra,pmdec,parallax,phot_g_mean_mag\n");
        for k in 0..30 {
            let (ra, dec) = (200.0 + 0.01 * (k % 6) as f64, -40.0 + 0.01 * (k / 6) as f64);
            cat.push_str(&format!(
                "{k},2016.0,{ra},{dec},0,0,0,{}\n",
                12.0 + 0.1 * k as f64
            ));
        }
        std::fs::write(dir.path().join("cat.csv"), cat).expect("catalogue");
        let text = format!(
            r#"
[run]
name = "alone"
[input]
frames = ["f.fits"]
catalog = "cat.csv"
epoch = "2020-01-01T00:00:00"
[instrument]
scale_arcsec_per_px = 0.5
ra_deg = 10.0
dec_deg = 20.0
[[stage]]
stage = "detect"
fwhm_px = {}
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 1
"#,
            FWHM_PER_SIGMA * sigma
        );
        let toml = dir.path().join("p.toml");
        std::fs::write(&toml, &text).expect("pipeline file");
        let file = PipelineFile::parse(&text, &toml).expect("parses");
        validate::validate(&file).expect("valid");
        let out = dir.path().join("out");
        runner::run(
            &file,
            &out,
            Some(1),
            Default::default(),
            &Default::default(),
        )
        .expect("the frame is reduced");
        let log = std::fs::read_to_string(out.join("run.log")).expect("run.log");
        assert!(
            log.contains("center: warning: method epsf cannot run on this frame")
                && log.contains("4 sampling stars survive"),
            "{log}"
        );
        assert!(log.contains("match: warning: "), "{log}");
        assert!(
            log.contains("done: 1 frames reduced (1 without a method or stage that failed alone"),
            "{log}"
        );
        assert!(!out.join("plates.csv").exists());
        let mut r = csv::Reader::from_path(out.join("centers.csv")).expect("centers.csv");
        let h = r.headers().expect("header").clone();
        let col = |k: &str| h.iter().position(|c| c == k).expect(k);
        let (m, x, y, src) = (col("method"), col("x"), col("y"), col("radec_source"));
        let rows: Vec<csv::StringRecord> = r.records().map(|x| x.expect("row")).collect();
        assert_eq!(rows.len(), 4, "gauss rows only");
        for row in &rows {
            assert_eq!(&row[m], "gauss");
            assert_eq!(&row[src], "none");
            // FITS 1-based in the file.
            let (cx, cy) = (
                row[x].parse::<f64>().expect("x") - 1.0,
                row[y].parse::<f64>().expect("y") - 1.0,
            );
            let d = truth
                .iter()
                .map(|t| (cx - t.0).hypot(cy - t.1))
                .fold(f64::INFINITY, f64::min);
            assert!(d < 0.05, "{d} px from the truth");
        }
        assert!(out.join("frames/f.fits/centers.csv").exists());
    }
}
