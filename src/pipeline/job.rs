//! The per-frame work: read, detect, center, then the one astrometry path (`astrometry`). A pure
//! function of the frame and the run's resolved parameters, so frames run in parallel and the
//! results do not depend on the thread count. Rows are made here, when the products are written.

use std::path::Path;

use super::context::FrameContext;
use super::error::StageError;
use super::frames::FrameInput;
use super::log::FrameLog;
use super::plan::Plan;
use super::rows::{AstrometryRow, CenterRow, PlateRow, fits};
use super::{PipelineError, products};
use crate::astrometry::{self, FrameInfo, FrameMatch, MethodPlate, Stars};
use crate::center::{self, Center, SimulatedTruth};
use crate::crossmatch::Detection;
use crate::{detect, flags, load_centers, plate};

/// The label of centres read by `load_centers` in the products' method column.
const LOADED: &str = "loaded";

/// A finished frame's rows.
#[derive(Debug, Default, Clone)]
pub struct FrameResult {
    pub centers: Vec<CenterRow>,
    pub astrometry: Vec<AstrometryRow>,
    pub plates: Vec<PlateRow>,
    pub epoch_jyear: Option<f64>,
}

fn fail(frame: &FrameInput, stage: &str, source: impl Into<StageError>) -> PipelineError {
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

/// Runs the per-frame stages on one FITS frame and writes its part files.
pub fn process(
    plan: &Plan,
    frame: &FrameInput,
    log: &mut FrameLog,
) -> Result<FrameResult, PipelineError> {
    let (image, header) = crate::image::read_image(&frame.path, plan.hdu.clone())
        .map_err(|e| fail(frame, "read", e))?;
    let ctx = FrameContext::new(&frame.path, &header, &image, plan)
        .map_err(|e| fail(frame, "read", e))?;
    let truth = SimulatedTruth::from_header(&header).map_err(|e| fail(frame, "read", e))?;
    log.info(
        "read",
        format!(
            "{} x {} px, epoch J{:.4}",
            image.width,
            image.height,
            ctx.epoch_jyear.unwrap_or(f64::NAN)
        ),
    );
    let mut result = FrameResult {
        epoch_jyear: ctx.epoch_jyear,
        ..Default::default()
    };
    let Some(dp) = plan.detect else {
        return Ok(result);
    };
    let det = detect::run(&image, ctx.saturation_adu, dp).map_err(|e| fail(frame, "detect", e))?;
    let n_flagged = det
        .detections
        .iter()
        .filter(|d| d.flags & flags::UNUSABLE != 0)
        .count();
    log.info(
        "detect",
        format!(
            "{} stars ({n_flagged} flagged), FWHM {:.3} px from {} stars, background rms {:.3}",
            det.detections.len(),
            det.fwhm_px,
            det.fwhm_stars,
            det.background.sigma_bg
        ),
    );
    let Some(cp) = plan.center else {
        return Ok(result);
    };
    let noise = center::FrameNoise {
        gain_e_per_adu: ctx.gain_e_per_adu,
        read_noise_e: ctx.read_noise_e,
        truth: Some(&truth),
    };
    let measured = center::run(&image, &det, &noise, cp).map_err(|e| fail(frame, "center", e))?;
    for r in &measured.reports {
        for w in &r.warnings {
            log.warn("center", format!("epsf: {w}"));
        }
        log.info(
            "center",
            format!(
                "{}: {} fitted, {} failed",
                r.method.name(),
                r.fitted,
                r.failed
            ),
        );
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
    let stars = Measured {
        detected: &detected,
        methods: measured
            .centers
            .iter()
            .map(|(m, c)| (m.name(), c))
            .collect(),
    };
    solve(plan, frame, &ctx.info(), &stars, log, &mut result)?;
    write_parts(&plan.parts_dir, frame, &result)?;
    Ok(result)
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
        let matched = astrometry::match_frame(info, &input, &catalog.stars, mp)
            .map_err(|e| fail(frame, e.stage(), e))?;
        log_match(&matched, log);
        if let Some(pp) = plan.plate {
            for (k, &(label, centers)) in stars.methods.iter().enumerate() {
                let p = matched.plate(centers, pp).map_err(|source| {
                    let method = label.to_string();
                    fail(frame, "plate", StageError::MethodPlate { method, source })
                })?;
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
    for (&(label, centers), plate) in stars.methods.iter().zip(&plates) {
        result
            .centers
            .extend(centers.iter().enumerate().map(|(i, c)| {
                let mut row = CenterRow::new(&frame.name, label, c);
                if let Some(p) = plate {
                    (row.ra, row.dec) = p.sky_deg[i];
                }
                row
            }));
    }
    Ok(())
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
                flags: c.flags,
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
