//! The shift that catalogue stars which the frame did not resolve give a matched star's fitted
//! centre (docs/method/plate.md#catalogue-blends).
//!
//! A profile fitted by least squares to a star of flux 1 and an unresolved neighbour of flux q at
//! offset d moves, to first order, by q e d with e = exp(-|d|^2 / (4 sigma^2)) the overlap of two
//! Gaussians of the frame's width; with several neighbours and to all orders of q e the centre is
//! the weighted mean sum(q e d) / (1 + sum(q e)). Neighbours with a detection of their own (matched,
//! or a detection within half a FWHM of where they fall) are left out: the centering stage
//! modelled (subtracted) or flagged them.

use std::collections::HashSet;

use crate::catalog::{CatalogStar, KdTree};
use crate::crossmatch::{Detection, MatchResult, PointTree, RefStar};
use crate::psf::FWHM_PER_SIGMA;
use nalgebra::Matrix2;

const RAD_PER_ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

/// Beyond this many FWHM a neighbour's overlap e is below 4e-6: it moves no centre unless it is
/// some 10 mag brighter, and a star that bright is detected.
const REACH_FWHM: f64 = 3.0;

/// A detection this close (in FWHM) to where a catalogue neighbour falls is taken as its own.
const OWN_DETECTION_FWHM: f64 = 0.5;

/// For each pair of `matching` (in its order), the predicted shift (px, on x and y) of the
/// detection's centre from its catalogue star's position. Zero where the star has no G; a
/// neighbour without G is left out.
pub(super) fn shifts_px(
    refs: &[RefStar],
    catalogue: &[CatalogStar],
    matching: &MatchResult,
    detected: &[Detection],
    fwhm_px: f64,
) -> Vec<[f64; 2]> {
    let mut out = vec![[0.0; 2]; matching.pairs.len()];
    let scale_rad = matching.scale_arcsec_per_px * RAD_PER_ARCSEC;
    if !(fwhm_px.is_finite() && fwhm_px > 0.0 && scale_rad > 0.0) {
        return out;
    }
    let g = |r: &RefStar| catalogue.get(r.index).and_then(|s| s.g_mag);
    let reach_rad = REACH_FWHM * fwhm_px * scale_rad;
    let matched: HashSet<usize> = matching.pairs.iter().map(|p| p.cat).collect();
    // Only the part of the catalogue about the matched stars can reach one.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &k in &matched {
        let r = &refs[k];
        lo = [lo[0].min(r.xi_rad), lo[1].min(r.eta_rad)];
        hi = [hi[0].max(r.xi_rad), hi[1].max(r.eta_rad)];
    }
    let near = |r: &RefStar| {
        r.xi_rad >= lo[0] - reach_rad
            && r.xi_rad <= hi[0] + reach_rad
            && r.eta_rad >= lo[1] - reach_rad
            && r.eta_rad <= hi[1] + reach_rad
    };
    let unresolved: Vec<(&RefStar, f64)> = refs
        .iter()
        .enumerate()
        .filter(|(k, r)| !matched.contains(k) && near(r))
        .filter_map(|(_, r)| Some((r, g(r)?)))
        .collect();
    if unresolved.is_empty() {
        return out;
    }
    let points: Vec<(f64, f64)> = unresolved
        .iter()
        .map(|(r, _)| (r.xi_rad, r.eta_rad))
        .collect();
    let Ok(tree) = KdTree::new(&points) else {
        return out;
    };
    let sigma = fwhm_px / FWHM_PER_SIGMA;
    let det_points: Vec<[f64; 2]> = detected.iter().map(|d| [d.x, d.y]).collect();
    let det_tree = PointTree::new(&det_points);
    for (shift, p) in out.iter_mut().zip(&matching.pairs) {
        let own = &refs[p.cat];
        let (Some(g0), Some(det)) = (g(own), detected.get(p.det)) else {
            continue;
        };
        let neighbours = tree.within_radius((own.xi_rad, own.eta_rad), reach_rad);
        if neighbours.is_empty() {
            continue;
        }
        let j = matching.model.jacobian_at(det.x, det.y);
        let Some(to_px) = Matrix2::new(j[0][0], j[0][1], j[1][0], j[1][1]).try_inverse() else {
            continue;
        };
        let (mut sum_w, mut sum_wd) = (0.0, [0.0; 2]);
        for n in neighbours {
            let (r, gn) = unresolved[n.index];
            let (dxi, deta) = (r.xi_rad - own.xi_rad, r.eta_rad - own.eta_rad);
            let d = to_px * nalgebra::Vector2::new(dxi, deta);
            let d = [d[0], d[1]];
            let at = [det.x + d[0], det.y + d[1]];
            let detected_itself = det_tree
                .within(&at, OWN_DETECTION_FWHM * fwhm_px)
                .into_iter()
                .any(|k| k != p.det);
            if detected_itself {
                continue;
            }
            let overlap = (-(d[0] * d[0] + d[1] * d[1]) / (4.0 * sigma * sigma)).exp();
            let w = 10f64.powf(-0.4 * (gn - g0)) * overlap;
            sum_w += w;
            sum_wd = [sum_wd[0] + w * d[0], sum_wd[1] + w * d[1]];
        }
        *shift = [sum_wd[0] / (1.0 + sum_w), sum_wd[1] / (1.0 + sum_w)];
    }
    out
}
