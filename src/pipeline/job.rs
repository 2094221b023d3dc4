//! The per-frame work: read, detect, center, match, plate. A pure function of the frame and the
//! parameters, so frames run in parallel and the results do not depend on the thread count.

use std::path::{Path, PathBuf};

use super::context::FrameContext;
use super::frames::FrameInput;
use super::log::FrameLog;
use super::rows::{AstrometryRow, CenterRow, PlateRow, fits};
use super::{PipelineError, PipelineFile, products};
use crate::catalog::{Catalog, projection};
use crate::center::{self, Center, Method};
use crate::plate::instrumental_mag;
use crate::{crossmatch, detect, flags, plate};

/// What the per-frame stages of a run are, with their parameters.
pub struct Plan<'a> {
    pub file: &'a PipelineFile,
    pub detect: Option<&'a detect::Params>,
    pub center: Option<&'a center::Params>,
    pub matching: Option<&'a crossmatch::Params>,
    pub plate: Option<&'a plate::Params>,
    pub catalog: Option<&'a Catalog>,
    /// Folder of the per-frame part files.
    pub parts_dir: PathBuf,
}

/// A finished frame's rows.
#[derive(Debug, Default, Clone)]
pub struct FrameResult {
    pub centers: Vec<CenterRow>,
    pub astrometry: Vec<AstrometryRow>,
    pub plates: Vec<PlateRow>,
    pub epoch_jyear: Option<f64>,
}

fn fail(frame: &FrameInput, stage: &str, message: impl std::fmt::Display) -> PipelineError {
    PipelineError::Frame {
        frame: frame.name.clone(),
        stage: stage.to_string(),
        message: message.to_string(),
    }
}

/// Runs the per-frame stages on one frame and writes its part files.
pub fn process(
    plan: &Plan,
    frame: &FrameInput,
    log: &mut FrameLog,
) -> Result<FrameResult, PipelineError> {
    let (image, header) = crate::image::read_image(
        &frame.path,
        plan.file.input.hdu.as_ref().map(|h| h.selector()),
    )
    .map_err(|e| fail(frame, "read", e))?;
    let ctx = FrameContext::new(&frame.path, &header, &image, plan.file)
        .map_err(|e| fail(frame, "read", e))?;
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
    let centers = super::methods::center_all(
        &image,
        &det,
        &ctx,
        cp,
        &plan.parts_dir.join(&frame.name),
        log,
    )
    .map_err(|e| fail(frame, "center", e))?;

    let sources: Vec<Source> = det
        .detections
        .iter()
        .map(|d| Source {
            id: d.id,
            x: d.x,
            y: d.y,
            flux: d.flux,
        })
        .collect();
    astrometry(
        plan,
        frame,
        &ctx,
        &sources,
        &centers,
        &cp.methods,
        log,
        &mut result,
    )?;
    write_parts(&plan.parts_dir, frame, &result)?;
    Ok(result)
}

/// A detected star as matching sees it.
#[derive(Debug, Clone, Copy)]
pub struct Source {
    pub id: usize,
    pub x: f64,
    pub y: f64,
    pub flux: f64,
}

/// Match (once, shared by the methods) and plate (per method); fills the rows of `result`.
#[allow(clippy::too_many_arguments)]
pub fn astrometry(
    plan: &Plan,
    frame: &FrameInput,
    ctx: &FrameContext,
    sources: &[Source],
    centers: &[Center],
    methods: &[Method],
    log: &mut FrameLog,
    result: &mut FrameResult,
) -> Result<(), PipelineError> {
    let mut plates: Vec<(Method, plate::PlateSolution, (f64, f64))> = Vec::new();
    if let (Some(mp), Some(catalog)) = (plan.matching, plan.catalog) {
        let matched = match_frame(
            sources,
            centers,
            methods.first().copied(),
            catalog,
            ctx,
            mp,
            log,
        )
        .map_err(|e| fail(frame, "match", e))?;
        if let Some(pp) = plan.plate {
            for &method in methods {
                let (sol, rows) = plate_frame(frame, method, centers, &matched, catalog, ctx, pp)
                    .map_err(|e| {
                    fail(frame, "plate", format!("method {}: {e}", method.name()))
                })?;
                log.info(
                    "plate",
                    format!(
                        "{}: order {} ({} constants), {} used, {} rejected, rms {:.2} / {:.2} mas",
                        method.name(),
                        sol.order,
                        sol.n_constants(),
                        sol.n_used,
                        sol.n_rejected,
                        sol.rms_xi_mas,
                        sol.rms_eta_mas
                    ),
                );
                if let Some(fb) = sol.fallback {
                    log.warn(
                        "plate",
                        format!(
                            "{}: only {} stars for order {} (needs {}): fell back to order {}",
                            method.name(),
                            fb.n_stars,
                            fb.requested_order,
                            fb.needed,
                            fb.used_order
                        ),
                    );
                }
                result.plates.push(PlateRow {
                    frame: frame.name.clone(),
                    method: method.name().into(),
                    order: sol.order,
                    magnitude_term: sol.magnitude_term,
                    n_used: sol.n_used,
                    n_rejected: sol.n_rejected,
                    rms_xi_mas: sol.rms_xi_mas,
                    rms_eta_mas: sol.rms_eta_mas,
                    requested_order: pp.order,
                    n_matched: matched.pairs.len(),
                    epoch_jyear: ctx.epoch_jyear.unwrap_or(f64::NAN),
                    tangent_ra: matched.tangent_deg.0,
                    tangent_dec: matched.tangent_deg.1,
                    found: matched.found.clone(),
                    false_match_probability: matched.false_match_probability,
                    scale_arcsec_per_px: matched.scale_arcsec_per_px,
                    rotation_deg: matched.rotation_deg,
                    parity: matched.parity.clone(),
                });
                write_plate_products(plan, frame, method, &sol, matched.tangent_deg, ctx, &rows)?;
                result.astrometry.extend(rows);
                plates.push((method, sol, matched.tangent_rad));
            }
        }
    }

    result.centers = centers
        .iter()
        .map(|c| {
            let mut row = CenterRow::new(&frame.name, c);
            if let Some((_, sol, (a0, d0))) = plates.iter().find(|(m, _, _)| *m == c.method) {
                if c.flags & flags::FIT_FAILED == 0 {
                    let (xi, eta) = sol.apply(c.x, c.y, instrumental_mag(c.flux));
                    let (a, d) = projection::deproject(xi, eta, *a0, *d0);
                    row.ra = a.to_degrees();
                    row.dec = d.to_degrees();
                }
            }
            row
        })
        .collect();
    Ok(())
}

/// The matches of a frame, shared by every centering method (all methods fit the same
/// detections), and the tangent point at the frame centre.
pub struct Matched {
    /// (detection id, catalogue index).
    pub pairs: Vec<(usize, usize)>,
    pub tangent_rad: (f64, f64),
    pub tangent_deg: (f64, f64),
    pub found: String,
    pub false_match_probability: f64,
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    pub parity: String,
}

fn match_frame(
    sources: &[Source],
    centers: &[Center],
    reference: Option<Method>,
    catalog: &Catalog,
    ctx: &FrameContext,
    mp: &crossmatch::Params,
    log: &mut FrameLog,
) -> Result<Matched, String> {
    let epoch = ctx
        .epoch_jyear
        .ok_or("no observation date: set [input] epoch or DATE-OBS")?;
    let (a0, d0) = ctx
        .pointing_rad
        .ok_or("no pointing: set [instrument] ra_deg/dec_deg or RA/DEC in the header")?;
    let scale = ctx
        .scale_arcsec_per_px
        .ok_or("no pixel scale: set [instrument] scale_arcsec_per_px")?;
    // Match with the first method's centres where its fit succeeded, else the detection's.
    let mut dets = Vec::with_capacity(sources.len());
    let mut ids = Vec::with_capacity(sources.len());
    for d in sources {
        let c = centers.iter().find(|c| {
            Some(c.method) == reference && c.star == d.id && c.flags & flags::FIT_FAILED == 0
        });
        let (x, y) = c.map_or((d.x, d.y), |c| (c.x, c.y));
        dets.push(crossmatch::Detection { x, y, flux: d.flux });
        ids.push(d.id);
    }
    let mut refs = Vec::with_capacity(catalog.stars.len());
    for (k, s) in catalog.stars.iter().enumerate() {
        let (ra, dec) = s.at_epoch(epoch);
        if let Some((xi, eta)) = projection::project(ra.to_radians(), dec.to_radians(), a0, d0) {
            refs.push(crossmatch::RefStar {
                xi_rad: xi,
                eta_rad: eta,
                mag: s.g_mag.unwrap_or(99.0),
                index: k,
            });
        }
    }
    let geometry = crossmatch::FrameGeometry {
        width_px: ctx.width as f64,
        height_px: ctx.height as f64,
    };
    let hint = crossmatch::Hint {
        scale_arcsec_per_px: scale,
        rotation_deg: None,
        parity: None,
        wcs: ctx.wcs_affine(a0, d0),
    };
    let r = crossmatch::run(&dets, &refs, &geometry, &hint, mp).map_err(|e| e.to_string())?;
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
    let arcsec = std::f64::consts::PI / 180.0 / 3600.0;
    let tangent = projection::deproject(
        r.offset_xi_arcsec * arcsec,
        r.offset_eta_arcsec * arcsec,
        a0,
        d0,
    );
    Ok(Matched {
        pairs: r.pairs.iter().map(|p| (ids[p.det], p.ref_index)).collect(),
        tangent_rad: tangent,
        tangent_deg: (tangent.0.to_degrees(), tangent.1.to_degrees()),
        found: format!("{:?}", r.found).to_lowercase(),
        false_match_probability: r.false_match_probability,
        scale_arcsec_per_px: r.scale_arcsec_per_px,
        rotation_deg: r.rotation_deg,
        parity: format!("{:?}", r.parity).to_lowercase(),
    })
}

fn plate_frame(
    frame: &FrameInput,
    method: Method,
    centers: &[Center],
    matched: &Matched,
    catalog: &Catalog,
    ctx: &FrameContext,
    pp: &plate::Params,
) -> Result<(plate::PlateSolution, Vec<AstrometryRow>), String> {
    let epoch = ctx.epoch_jyear.unwrap_or(f64::NAN);
    let (a0, d0) = matched.tangent_rad;
    let mut inputs = Vec::new();
    let mut used_centers = Vec::new();
    for &(star, cat) in &matched.pairs {
        let Some(c) = centers
            .iter()
            .find(|c| c.method == method && c.star == star)
        else {
            continue;
        };
        if c.flags & flags::UNUSABLE != 0 {
            continue;
        }
        let s = &catalog.stars[cat];
        let (ra, dec) = s.at_epoch(epoch);
        let Some((xi, eta)) = projection::project(ra.to_radians(), dec.to_radians(), a0, d0) else {
            continue;
        };
        let mag = match pp.magnitude_source {
            plate::MagnitudeSource::Instrumental => instrumental_mag(c.flux),
            plate::MagnitudeSource::GaiaG => s.g_mag.unwrap_or(f64::NAN),
        };
        if pp.magnitude_term && !mag.is_finite() {
            continue;
        }
        inputs.push(plate::PlateInput {
            x: c.x,
            y: c.y,
            xi_rad: xi,
            eta_rad: eta,
            mag,
            weight: None,
        });
        used_centers.push((c, cat));
    }
    let sol =
        plate::fit(&inputs, ctx.width as f64, ctx.height as f64, pp).map_err(|e| e.to_string())?;
    let rows = used_centers
        .iter()
        .zip(&inputs)
        .zip(&sol.residuals)
        .map(|(((c, cat), inp), res)| {
            let s = &catalog.stars[*cat];
            let (xi, eta) = sol.apply(inp.x, inp.y, inp.mag);
            let (a, d) = projection::deproject(xi, eta, a0, d0);
            AstrometryRow {
                frame: frame.name.clone(),
                star: c.star,
                method: method.name().into(),
                source_id: s.source_id,
                x: fits(c.x),
                y: fits(c.y),
                g: s.g_mag.unwrap_or(f64::NAN),
                ra: a.to_degrees(),
                dec: d.to_degrees(),
                dxi_mas: res.dxi_mas,
                deta_mas: res.deta_mas,
                used: res.used,
                mag_inst: instrumental_mag(c.flux),
                flags: c.flags,
            }
        })
        .collect();
    Ok((sol, rows))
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

/// The per-frame stages after `load_centers`: the frame's centroids were measured elsewhere, so
/// only matching and the plate run, with method `loaded`.
pub fn process_loaded(
    plan: &Plan,
    frame: &FrameInput,
    loaded: &crossmatch::LoadedFrame,
    size_px: (f64, f64),
    default_pointing_deg: Option<(f64, f64)>,
    log: &mut FrameLog,
) -> Result<FrameResult, PipelineError> {
    let file = plan.file;
    let epoch = loaded.epoch_jyear.or_else(|| {
        let e = file.input.epoch.as_deref()?;
        crossmatch::load_centers::parse_epoch(e)
    });
    let instrument = (
        super::context::angle(&file.instrument.ra_deg, true)
            .map_err(|e| fail(frame, "load_centers", e))?,
        super::context::angle(&file.instrument.dec_deg, false)
            .map_err(|e| fail(frame, "load_centers", e))?,
    );
    let pointing = match (loaded.ra_deg, loaded.dec_deg, instrument) {
        (Some(a), Some(d), _) => Some((a, d)),
        (_, _, (Some(a), Some(d))) => Some((a, d)),
        _ => default_pointing_deg,
    };
    let ctx = FrameContext {
        width: size_px.0.ceil() as usize,
        height: size_px.1.ceil() as usize,
        epoch_jyear: epoch,
        pointing_rad: pointing.map(|(a, d)| (a.to_radians(), d.to_radians())),
        scale_arcsec_per_px: file.instrument.scale_arcsec_per_px,
        saturation_adu: None,
        gain_e_per_adu: None,
        read_noise_e: None,
        wcs: None,
        true_psf: None,
        synthetic_sigma_b: None,
        sigma_override_px: None,
        fwhm_override_px: None,
    };
    log.info(
        "load_centers",
        format!(
            "{} stars, epoch J{:.4}",
            loaded.stars.len(),
            epoch.unwrap_or(f64::NAN)
        ),
    );
    let mut sources = Vec::with_capacity(loaded.stars.len());
    let mut centers = Vec::with_capacity(loaded.stars.len());
    for (id, s) in loaded.stars.iter().enumerate() {
        sources.push(Source {
            id,
            x: s.x,
            y: s.y,
            flux: s.flux,
        });
        centers.push(Center {
            x: s.x,
            y: s.y,
            flux: s.flux,
            ..Center::unmeasured(id, Method::Loaded, s.flags)
        });
    }
    let mut result = FrameResult {
        epoch_jyear: epoch,
        ..Default::default()
    };
    astrometry(
        plan,
        frame,
        &ctx,
        &sources,
        &centers,
        &[Method::Loaded],
        log,
        &mut result,
    )?;
    write_parts(&plan.parts_dir, frame, &result)?;
    Ok(result)
}

/// The plate as a TAN-SIP WCS header (`<method>.wcs.fits`, a 1 x 1 image carrying the cards,
/// IMAGEW/IMAGEH giving the frame size) and, with `[output] plots`, the check plots.
#[allow(clippy::too_many_arguments)]
fn write_plate_products(
    plan: &Plan,
    frame: &FrameInput,
    method: Method,
    sol: &plate::PlateSolution,
    tangent_deg: (f64, f64),
    ctx: &FrameContext,
    rows: &[AstrometryRow],
) -> Result<(), PipelineError> {
    let dir = plan.parts_dir.join(&frame.name);
    std::fs::create_dir_all(&dir).map_err(|source| PipelineError::Write {
        path: dir.clone(),
        source,
    })?;
    let sip =
        plate::to_wcs(sol, tangent_deg.0, tangent_deg.1).map_err(|e| fail(frame, "plate", e))?;
    let mut cards = sip.wcs.to_cards();
    cards.push(crate::image::Card::int(
        "IMAGEW",
        ctx.width as i64,
        "frame width (px)",
    ));
    cards.push(crate::image::Card::int(
        "IMAGEH",
        ctx.height as i64,
        "frame height (px)",
    ));
    let path = dir.join(format!("{}.wcs.fits", method.name()));
    crate::image::write_image(&path, &crate::image::Image::filled(1, 1, 0.0), &cards)
        .map_err(|e| fail(frame, "plate", e))?;
    if plan.file.output.plots {
        let stars: Vec<plate::plot::PlotStar> = rows
            .iter()
            .map(|r| plate::plot::PlotStar {
                x: r.x - 1.0,
                y: r.y - 1.0,
                mag: if r.g.is_finite() { r.g } else { r.mag_inst },
                dxi_mas: r.dxi_mas,
                deta_mas: r.deta_mas,
                used: r.used,
            })
            .collect();
        let title = format!("{} {}", frame.name, method.name());
        plate::plot::check_plots(
            &dir.join(method.name()),
            &title,
            &stars,
            ctx.width as f64,
            ctx.height as f64,
        )
        .map_err(|e| fail(frame, "plate", e))?;
    }
    Ok(())
}
