//! The matching sequence of docs/method/matching.md for one frame.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::nearest::{Pair, PointTree, mutual_matches};
use super::pattern::{Hypothesis, VoteInput, log10_poisson_tail, vote};
use super::similarity::{Parity, Similarity, decompose};
use super::{Affine, Detection, Error, FrameGeometry, Hint, Params, PatternMode, RefStar};
use crate::plate::{self, Normalisation, PlateInput, PlateSolution};

const RAD_PER_ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;
/// Hypotheses from the vote that are verified against all stars.
const N_HYPOTHESES: usize = 5;

/// How the initial transform was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Found {
    /// The hint (WCS or pointing + rotation + parity) as given.
    Hint,
    /// The hint shifted by the offset vote.
    OffsetVote,
    /// The triangle pattern match.
    Pattern,
}

/// What the pattern match saw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PatternReport {
    pub votes: u32,
    pub n_det_triangles: usize,
    pub n_cat_triangles: usize,
    pub n_bins: usize,
    pub n_catalog_stars: usize,
}

/// One match: indices into the detection and catalogue slices given to [`run`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MatchPair {
    pub det: usize,
    pub cat: usize,
    /// `RefStar::index` of the catalogue star.
    pub ref_index: usize,
    /// Separation under the final model, mas.
    pub sep_mas: f64,
}

/// The result of matching one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchResult {
    pub pairs: Vec<MatchPair>,
    pub found: Found,
    pub pattern: Option<PatternReport>,
    /// Linear part of the final model at the frame centre; rotation in [0, 360) degrees.
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    pub parity: Parity,
    /// (xi, eta) of the frame centre, i.e. its offset from the tangent point (pointing), arcsec.
    pub offset_xi_arcsec: f64,
    pub offset_eta_arcsec: f64,
    /// Probability that the first-radius matches of the chosen transform are chance coincidences.
    pub false_match_probability: f64,
    /// Radius of the final match, pixels.
    pub radius_px: f64,
    /// The model that made the final match (order `plate_order`, or lower after a fall-back).
    pub model: PlateSolution,
}

impl MatchResult {
    /// One line for run.log: how the frame was found and what it is.
    pub fn summary(&self) -> String {
        let how = match (self.found, &self.pattern) {
            (Found::Pattern, Some(p)) => format!(
                "pattern match ({} votes, {} x {} triangles)",
                p.votes, p.n_det_triangles, p.n_cat_triangles
            ),
            (Found::OffsetVote, _) => "hint + offset vote".to_string(),
            _ => "hint".to_string(),
        };
        format!(
            "{} matches by {how}: scale {:.5}\"/px, rotation {:.3} deg, parity {}, centre offset ({:.2}\", {:.2}\") from the pointing, final radius {:.2} px, false-match probability {:.1e}",
            self.pairs.len(),
            self.scale_arcsec_per_px,
            self.rotation_deg,
            match self.parity {
                Parity::Direct => "direct",
                Parity::Mirrored => "mirrored",
            },
            self.offset_xi_arcsec,
            self.offset_eta_arcsec,
            self.radius_px,
            self.false_match_probability
        )
    }
}

struct Ctx<'a> {
    det_px: Vec<[f64; 2]>,
    cat: &'a [RefStar],
    cat_pts: Vec<[f64; 2]>,
    cat_tree: PointTree,
    norm: Normalisation,
    frame: FrameGeometry,
    scale_rad: f64,
    params: &'a Params,
}

/// Matches `detections` with the projected catalogue `catalog` on a frame of size `frame`.
///
/// Fails with one line when the frame and the catalogue do not overlap (no catalogue star in
/// the search area, or no transform whose matches beat chance).
pub fn run(
    detections: &[Detection],
    catalog: &[RefStar],
    frame: &FrameGeometry,
    hint: &Hint,
    params: &Params,
) -> Result<MatchResult, Error> {
    check_inputs(detections, catalog, frame, hint, params)?;
    let cat_pts: Vec<[f64; 2]> = catalog.iter().map(|c| [c.xi_rad, c.eta_rad]).collect();
    let ctx = Ctx {
        det_px: detections.iter().map(|d| [d.x, d.y]).collect(),
        cat: catalog,
        cat_tree: PointTree::new(&cat_pts),
        cat_pts,
        norm: Normalisation::for_frame(frame.width_px, frame.height_px),
        frame: *frame,
        scale_rad: hint.scale_arcsec_per_px * RAD_PER_ARCSEC,
        params,
    };

    let hint_model = hint_start(&ctx, hint);
    let orientation_known =
        hint.wcs.is_some() || (hint.rotation_deg.is_some() && hint.parity.is_some());
    let search_centre = eval(&hint_model, ctx.norm.x0_px, ctx.norm.y0_px);
    let half_diag_px = 0.5 * frame.width_px.hypot(frame.height_px);
    let search_radius = params.search_radius_frac * half_diag_px * ctx.scale_rad;
    if ctx
        .cat_tree
        .within(&search_centre, search_radius)
        .is_empty()
    {
        return Err(Error::NoCatalogue {
            radius_arcmin: search_radius / RAD_PER_ARCSEC / 60.0,
        });
    }

    let use_hint_first = match params.pattern {
        PatternMode::Never => true,
        PatternMode::Always => false,
        PatternMode::Auto => orientation_known,
    };
    let mut chosen: Option<(PlateSolution, Found, Option<PatternReport>, f64)> = None;
    let mut best_failure: Option<Verified> = None;
    if use_hint_first {
        let (shifted, trials) = offset_vote(&ctx, &hint_model, detections);
        let (model, found, trials) = match shifted {
            Some(m) => (m, Found::OffsetVote, trials),
            None => (hint_model.clone(), Found::Hint, 1.0),
        };
        let v = verify(&ctx, &model, trials);
        if v.accepted(params) {
            chosen = Some((v.model.clone(), found, None, v.false_match_probability));
        } else {
            best_failure = Some(v);
        }
    }
    if chosen.is_none() && params.pattern != PatternMode::Never {
        let (hyps, report) = pattern_hypotheses(&ctx, detections, search_centre, search_radius);
        let trials = report.n_bins.max(1) as f64;
        let mut best: Option<(Verified, u32)> = None;
        // Bins far below the fullest are chance coincidences of a few triangles; verifying
        // them costs a full match each.
        let top = hyps.first().map_or(0, |h| h.votes);
        let min_votes = (top / 5).max(3);
        for (k, h) in hyps.iter().enumerate() {
            if k > 0 && h.votes < min_votes {
                continue;
            }
            let start = linear_from_similarity(&h.sim, &ctx.norm);
            let v = verify(&ctx, &start, trials);
            if best.as_ref().is_none_or(|(b, _)| v.n_matches > b.n_matches) {
                best = Some((v, h.votes));
            }
        }
        match best {
            Some((v, votes)) if v.accepted(params) => {
                let rep = PatternReport { votes, ..report };
                chosen = Some((
                    v.model.clone(),
                    Found::Pattern,
                    Some(rep),
                    v.false_match_probability,
                ));
            }
            Some((v, _))
                if best_failure
                    .as_ref()
                    .is_none_or(|b| v.n_matches > b.n_matches) =>
            {
                best_failure = Some(v);
            }
            _ => {}
        }
    }
    let Some((start, found, pattern, false_match_probability)) = chosen else {
        let (n_matches, p) =
            best_failure.map_or((0, 1.0), |b| (b.n_matches, b.false_match_probability));
        return Err(Error::NoMatch {
            n_matches,
            n_detections: detections.len(),
            false_match_probability: p,
            limit: params.max_false_match_probability,
            min_matches: params.min_matches,
        });
    };

    let (model, pairs, radius_px) = refine(&ctx, start)?;
    // The local linear part at the frame centre, free of the distortion's linear share.
    let j = model.jacobian_at(ctx.norm.x0_px, ctx.norm.y0_px);
    let (s, rot, parity) = decompose(j);
    let centre = model.apply(ctx.norm.x0_px, ctx.norm.y0_px, model.mag_ref);
    Ok(MatchResult {
        pairs: pairs
            .iter()
            .map(|p| MatchPair {
                det: p.det,
                cat: p.cat,
                ref_index: catalog[p.cat].index,
                sep_mas: p.dist * plate::MAS_PER_RAD,
            })
            .collect(),
        found,
        pattern,
        scale_arcsec_per_px: s / RAD_PER_ARCSEC,
        rotation_deg: rot.to_degrees().rem_euclid(360.0),
        parity,
        offset_xi_arcsec: centre.0 / RAD_PER_ARCSEC,
        offset_eta_arcsec: centre.1 / RAD_PER_ARCSEC,
        false_match_probability,
        radius_px,
        model,
    })
}

/// Rejects what no match can come of: bad parameters or hint, non-finite positions, too few
/// detections.
fn check_inputs(
    detections: &[Detection],
    catalog: &[RefStar],
    frame: &FrameGeometry,
    hint: &Hint,
    params: &Params,
) -> Result<(), Error> {
    params.validate()?;
    if !(hint.scale_arcsec_per_px.is_finite() && hint.scale_arcsec_per_px > 0.0) {
        return Err(Error::BadHint(format!(
            "scale_arcsec_per_px = {} (must be > 0)",
            hint.scale_arcsec_per_px
        )));
    }
    if !(frame.width_px >= 2.0 && frame.height_px >= 2.0) {
        return Err(Error::BadHint(format!(
            "frame size {} x {}",
            frame.width_px, frame.height_px
        )));
    }
    for (index, d) in detections.iter().enumerate() {
        if !(d.x.is_finite() && d.y.is_finite()) {
            return Err(Error::NonFinite {
                what: "detection",
                index,
            });
        }
    }
    for (index, c) in catalog.iter().enumerate() {
        if !(c.xi_rad.is_finite() && c.eta_rad.is_finite()) {
            return Err(Error::NonFinite {
                what: "catalogue star",
                index,
            });
        }
    }
    let needed = params.min_matches;
    if detections.len() < needed {
        return Err(Error::TooFewDetections {
            n: detections.len(),
            needed,
        });
    }
    Ok(())
}

/// The linear model the hint describes (rotation 0 and direct parity when not given).
fn hint_start(ctx: &Ctx, hint: &Hint) -> PlateSolution {
    if let Some(aff) = hint.wcs {
        return linear_from_affine(&aff, &ctx.norm);
    }
    let sim = Similarity::new(
        ctx.norm.x0_px,
        ctx.norm.y0_px,
        ctx.scale_rad,
        hint.rotation_deg.unwrap_or(0.0).to_radians(),
        hint.parity.unwrap_or(Parity::Direct),
        [0.0, 0.0],
    );
    linear_from_similarity(&sim, &ctx.norm)
}

/// A 6-constant plate solution holding a linear map given on 0-based pixels.
fn linear_from_affine(aff: &Affine, norm: &Normalisation) -> PlateSolution {
    let l = norm.half_size_px;
    let conv = |a: &[f64; 3]| {
        vec![
            a[0] + a[1] * norm.x0_px + a[2] * norm.y0_px,
            a[1] * l,
            a[2] * l,
        ]
    };
    PlateSolution {
        order: 1,
        fallback: None,
        magnitude_term: false,
        norm: *norm,
        mag_ref: 0.0,
        xi_coeffs_rad: conv(&aff.xi),
        eta_coeffs_rad: conv(&aff.eta),
        rms_xi_mas: 0.0,
        rms_eta_mas: 0.0,
        n_used: 0,
        n_rejected: 0,
        passes: 0,
        residuals: Vec::new(),
        errors: Default::default(),
    }
}

fn linear_from_similarity(sim: &Similarity, norm: &Normalisation) -> PlateSolution {
    let o = sim.apply(0.0, 0.0);
    let ex = sim.apply(1.0, 0.0);
    let ey = sim.apply(0.0, 1.0);
    let aff = Affine {
        xi: [o[0], ex[0] - o[0], ey[0] - o[0]],
        eta: [o[1], ex[1] - o[1], ey[1] - o[1]],
    };
    linear_from_affine(&aff, norm)
}

#[inline]
fn eval(model: &PlateSolution, x: f64, y: f64) -> [f64; 2] {
    let (a, b) = model.apply(x, y, model.mag_ref);
    [a, b]
}

fn project_all(model: &PlateSolution, det_px: &[[f64; 2]]) -> Vec<[f64; 2]> {
    det_px.iter().map(|p| eval(model, p[0], p[1])).collect()
}

fn match_with(ctx: &Ctx, model: &PlateSolution, radius_px: f64) -> Vec<Pair> {
    let tan = project_all(model, &ctx.det_px);
    mutual_matches(&tan, &ctx.cat_tree, &ctx.cat_pts, radius_px * ctx.scale_rad)
}

fn plate_inputs(ctx: &Ctx, pairs: &[Pair]) -> Vec<PlateInput> {
    pairs
        .iter()
        .map(|p| {
            PlateInput::new(
                ctx.det_px[p.det][0],
                ctx.det_px[p.det][1],
                ctx.cat[p.cat].xi_rad,
                ctx.cat[p.cat].eta_rad,
                ctx.cat[p.cat].mag,
            )
        })
        .collect()
}

fn fit_order(ctx: &Ctx, pairs: &[Pair], order: u8) -> Result<PlateSolution, plate::Error> {
    // The matcher's own fits only place the catalogue on the frame: unit weights, as they
    // always were (the stars' errors enter the stage's plate, not the match).
    let p = plate::Params {
        order,
        weights: plate::Weights::Unit,
        ..plate::Params::default()
    };
    plate::fit_model(
        &plate_inputs(ctx, pairs),
        ctx.frame.width_px,
        ctx.frame.height_px,
        &p,
    )
}

fn rms_px(ctx: &Ctx, sol: &PlateSolution) -> f64 {
    sol.rms_xi_mas.max(sol.rms_eta_mas) / (ctx.scale_rad * plate::MAS_PER_RAD)
}

struct Verified {
    model: PlateSolution,
    n_matches: usize,
    false_match_probability: f64,
}

impl Verified {
    fn accepted(&self, params: &Params) -> bool {
        self.n_matches >= params.min_matches
            && self.false_match_probability <= params.max_false_match_probability
    }
}

/// Matches at the first radius, fits a linear model, matches again and scores the result
/// against chance: with the catalogue's density around the frame centre, a detection has a
/// catalogue star within r by accident with probability q = 1 - exp(-rho pi r^2), and the
/// number of chance matches is about Poisson(N q); `trials` counts the transforms tried.
fn verify(ctx: &Ctx, start: &PlateSolution, trials: f64) -> Verified {
    let r = ctx.params.radius_px;
    let first = match_with(ctx, start, r);
    let mut model = start.clone();
    let mut n = first.len();
    if n >= 9
        && let Ok(lin) = fit_order(ctx, &first, 1)
    {
        let again = match_with(ctx, &lin, r);
        if again.len() >= n {
            n = again.len();
            model = lin;
        }
    }
    let centre = eval(&model, ctx.norm.x0_px, ctx.norm.y0_px);
    let r_in_px = 0.5 * ctx.frame.width_px.min(ctx.frame.height_px);
    let r_in = r_in_px * ctx.scale_rad;
    let n_cat = ctx.cat_tree.within(&centre, r_in).len() as f64;
    let rho_per_px2 = n_cat / (std::f64::consts::PI * r_in_px * r_in_px);
    let q = 1.0 - (-rho_per_px2 * std::f64::consts::PI * r * r).exp();
    let lambda = ctx.det_px.len() as f64 * q;
    let log10_p = log10_poisson_tail(n, lambda) + trials.max(1.0).log10();
    Verified {
        model,
        n_matches: n,
        false_match_probability: 10f64.powf(log10_p.min(0.0)),
    }
}

/// Science.md 8.1 step 2: the peak of the histogram of catalogue - detection differences of
/// the brightest stars within +-offset_search_arcsec. Returns the shifted model (None when the
/// peak holds fewer than 3 votes) and the number of bins, i.e. trials, for the chance estimate.
fn offset_vote(
    ctx: &Ctx,
    model: &PlateSolution,
    dets: &[Detection],
) -> (Option<PlateSolution>, f64) {
    let p = ctx.params;
    let n = p.n_brightest;
    let bright_det: Vec<[f64; 2]> = brightest_detections(dets, n)
        .into_iter()
        .map(|i| eval(model, dets[i].x, dets[i].y))
        .collect();
    let box_rad = p.offset_search_arcsec * RAD_PER_ARCSEC;
    let bin = p.offset_bin_px * ctx.scale_rad;
    let nb = (box_rad / bin).ceil() as i64;
    let trials = ((2 * nb + 1) * (2 * nb + 1)) as f64;
    // Catalogue stars inside the frame footprint widened by the search box.
    let margin_px = box_rad / ctx.scale_rad;
    let inside: Vec<usize> = (0..ctx.cat.len())
        .filter(|&j| {
            linear_inverse(model, ctx.cat_pts[j]).is_some_and(|(x, y)| {
                x > -margin_px
                    && y > -margin_px
                    && x < ctx.frame.width_px + margin_px
                    && y < ctx.frame.height_px + margin_px
            })
        })
        .collect();
    let bright_cat = brightest_catalog(ctx.cat, &inside, n);
    let mut hist: HashMap<(i64, i64), u32> = HashMap::new();
    let mut diffs = Vec::new();
    for c in &bright_cat {
        let cp = ctx.cat_pts[*c];
        for d in &bright_det {
            let dd = [cp[0] - d[0], cp[1] - d[1]];
            if dd[0].abs() <= box_rad && dd[1].abs() <= box_rad {
                let key = ((dd[0] / bin).round() as i64, (dd[1] / bin).round() as i64);
                *hist.entry(key).or_insert(0) += 1;
                diffs.push(dd);
            }
        }
    }
    // Peak of 2 x 2-bin sums, so a peak split over a bin edge still wins.
    let mut best: Option<((i64, i64), u32)> = None;
    let mut keys: Vec<_> = hist.keys().copied().collect();
    keys.sort_unstable();
    for &(i, j) in &keys {
        for (di, dj) in [(0, 0), (-1, 0), (0, -1), (-1, -1)] {
            let (a, b) = (i + di, j + dj);
            let sum: u32 = [(a, b), (a + 1, b), (a, b + 1), (a + 1, b + 1)]
                .iter()
                .map(|k| hist.get(k).copied().unwrap_or(0))
                .sum();
            if best.is_none_or(|(_, s)| sum > s) {
                best = Some(((a, b), sum));
            }
        }
    }
    let Some(((a, b), votes)) = best else {
        return (None, trials);
    };
    if votes < 3 {
        return (None, trials);
    }
    let cx = (a as f64 + 0.5) * bin;
    let cy = (b as f64 + 0.5) * bin;
    let near: Vec<&[f64; 2]> = diffs
        .iter()
        .filter(|d| (d[0] - cx).abs() <= 1.5 * bin && (d[1] - cy).abs() <= 1.5 * bin)
        .collect();
    let k = near.len().max(1) as f64;
    let sx = near.iter().map(|d| d[0]).sum::<f64>() / k;
    let sy = near.iter().map(|d| d[1]).sum::<f64>() / k;
    let mut shifted = model.clone();
    shifted.xi_coeffs_rad[0] += sx;
    shifted.eta_coeffs_rad[0] += sy;
    (Some(shifted), trials)
}

/// Pixel position of a tangent-plane point under the linear part of `model` (order-1 terms).
fn linear_inverse(model: &PlateSolution, w: [f64; 2]) -> Option<(f64, f64)> {
    let a = &model.xi_coeffs_rad;
    let b = &model.eta_coeffs_rad;
    let det = a[1] * b[2] - a[2] * b[1];
    if det == 0.0 {
        return None;
    }
    let (dx, dy) = (w[0] - a[0], w[1] - b[0]);
    let xn = (dx * b[2] - dy * a[2]) / det;
    let yn = (a[1] * dy - b[1] * dx) / det;
    let l = model.norm.half_size_px;
    Some((model.norm.x0_px + l * xn, model.norm.y0_px + l * yn))
}

fn brightest_detections(dets: &[Detection], n: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..dets.len())
        .filter(|&i| dets[i].flux.is_finite())
        .collect();
    idx.sort_by(|&a, &b| dets[b].flux.total_cmp(&dets[a].flux).then(a.cmp(&b)));
    idx.truncate(n);
    idx
}

fn brightest_catalog(cat: &[RefStar], candidates: &[usize], n: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| cat[i].mag.is_finite())
        .collect();
    idx.sort_by(|&a, &b| cat[a].mag.total_cmp(&cat[b].mag).then(a.cmp(&b)));
    idx.truncate(n);
    idx
}

fn pattern_hypotheses(
    ctx: &Ctx,
    dets: &[Detection],
    centre: [f64; 2],
    radius: f64,
) -> (Vec<Hypothesis>, PatternReport) {
    let p = ctx.params;
    let det_idx = brightest_detections(dets, p.n_brightest);
    let det_px: Vec<[f64; 2]> = det_idx.iter().map(|&i| [dets[i].x, dets[i].y]).collect();
    // As many catalogue stars as the search area holds at the depth of the detections.
    let frame_area = ctx.frame.width_px * ctx.frame.height_px * ctx.scale_rad * ctx.scale_rad;
    let ratio = std::f64::consts::PI * radius * radius / frame_area;
    let n_cat =
        ((p.n_brightest as f64 * ratio).ceil() as usize).clamp(p.n_brightest, 4 * p.n_brightest);
    let in_area = ctx.cat_tree.within(&centre, radius);
    let cat_idx = brightest_catalog(ctx.cat, &in_area, n_cat);
    let cat_rad: Vec<[f64; 2]> = cat_idx.iter().map(|&i| ctx.cat_pts[i]).collect();
    let short_side = ctx.frame.width_px.min(ctx.frame.height_px);
    let inp = VoteInput {
        det_px: &det_px,
        cat_rad: &cat_rad,
        xc_px: ctx.norm.x0_px,
        yc_px: ctx.norm.y0_px,
        scale_rad_per_px: ctx.scale_rad,
        ln_scale_tolerance: (1.0 + p.scale_tolerance).ln(),
        // A hint that failed may have the parity wrong too, so both are always tried.
        parity: None,
        min_side_px: 0.03 * short_side,
        max_side_px: 0.5 * ctx.frame.width_px.max(ctx.frame.height_px),
        n_keep: N_HYPOTHESES,
    };
    let (hyps, stats) = vote(&inp);
    (
        hyps,
        PatternReport {
            votes: 0,
            n_det_triangles: stats.n_det_triangles,
            n_cat_triangles: stats.n_cat_triangles,
            n_bins: stats.n_bins,
            n_catalog_stars: cat_rad.len(),
        },
    )
}

/// Science.md 8.1 step 4: radius r_m, linear fit, r = max(floor, 3 rms), linear fit, full
/// model, one more match. Returns (full model, final pairs, final radius).
fn refine(ctx: &Ctx, start: PlateSolution) -> Result<(PlateSolution, Vec<Pair>, f64), Error> {
    let p = ctx.params;
    let needed = p.min_matches;
    let too_few = |n: usize| Error::NoMatch {
        n_matches: n,
        n_detections: ctx.det_px.len(),
        false_match_probability: 1.0,
        limit: p.max_false_match_probability,
        min_matches: needed,
    };
    let mut r = p.radius_px;
    let mut pairs = match_with(ctx, &start, r);
    for _ in 0..2 {
        if pairs.len() < needed {
            return Err(too_few(pairs.len()));
        }
        let linear = fit_order(ctx, &pairs, 1)?;
        r = (p.radius_rms_factor * rms_px(ctx, &linear)).max(p.min_radius_px);
        pairs = match_with(ctx, &linear, r);
    }
    if pairs.len() < needed {
        return Err(too_few(pairs.len()));
    }
    let full = fit_order(ctx, &pairs, p.plate_order)?;
    r = (p.radius_rms_factor * rms_px(ctx, &full)).max(p.min_radius_px);
    let pairs = match_with(ctx, &full, r);
    if pairs.len() < needed {
        return Err(too_few(pairs.len()));
    }
    Ok((full, pairs, r))
}
