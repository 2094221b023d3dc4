//! One frame from detections to measured positions: match, re-centre the tangent point on the
//! frame, fit the plate model, and give every detection its (ra, dec) and every match its O-C.

use serde::{Deserialize, Serialize};

use super::{Error, MagnitudeSource, Params, PlateInput, PlateSolution, fit};
use crate::catalog::projection::{deproject, project};
use crate::crossmatch::{self, Detection, FrameGeometry, Hint, MatchResult, RefStar};

/// A catalogue star at the frame's epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyStar {
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Catalogue magnitude (Gaia G): ranks stars for the pattern match, and feeds the
    /// magnitude term when `magnitude_source = "gaia_g"`.
    pub mag: f64,
    /// Catalogue identifier, handed through to astrometry.csv.
    pub source_id: i64,
}

/// The catalogue side of a matched detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MatchInfo {
    /// Index into the `sky` slice given to [`reduce_frame`].
    pub sky: usize,
    pub dxi_mas: f64,
    pub deta_mas: f64,
    /// Kept in the final plate fit (not clipped).
    pub used: bool,
}

/// Every detection's measured position, with its match if it has one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReducedStar {
    pub ra_deg: f64,
    pub dec_deg: f64,
    pub matched: Option<MatchInfo>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FrameReduction {
    pub matching: MatchResult,
    /// Tangent point of the plate solution: the frame centre found by the match.
    pub tangent_ra_deg: f64,
    pub tangent_dec_deg: f64,
    /// Residuals are in the order of `matching.pairs`.
    pub solution: PlateSolution,
    /// One per detection, in input order.
    pub stars: Vec<ReducedStar>,
}

impl FrameReduction {
    /// The matched stars for [`super::plot::check_plots`], with the catalogue magnitude.
    pub fn plot_stars(
        &self,
        detections: &[Detection],
        sky: &[SkyStar],
    ) -> Vec<super::plot::PlotStar> {
        self.stars
            .iter()
            .zip(detections)
            .filter_map(|(s, d)| {
                let m = s.matched?;
                Some(super::plot::PlotStar {
                    x: d.x,
                    y: d.y,
                    mag: sky[m.sky].mag,
                    dxi_mas: m.dxi_mas,
                    deta_mas: m.deta_mas,
                    used: m.used,
                })
            })
            .collect()
    }

    /// The plate solution as a TAN-SIP WCS about the tangent point.
    pub fn wcs(&self) -> Result<super::SipWcs, Error> {
        super::to_wcs(&self.solution, self.tangent_ra_deg, self.tangent_dec_deg)
    }
}

/// Instrumental magnitude -2.5 log10(flux); NaN for a non-positive flux.
pub fn instrumental_mag(flux: f64) -> f64 {
    if flux > 0.0 {
        -2.5 * flux.log10()
    } else {
        f64::NAN
    }
}

/// Matches `detections` with `sky` about the pointing, then fits the plate model of `plate`
/// about the frame centre the match found.
#[allow(clippy::too_many_arguments)]
pub fn reduce_frame(
    detections: &[Detection],
    sky: &[SkyStar],
    pointing_ra_deg: f64,
    pointing_dec_deg: f64,
    frame: &FrameGeometry,
    hint: &Hint,
    matching: &crossmatch::Params,
    plate: &Params,
) -> Result<FrameReduction, Error> {
    plate.validate()?;
    let (a0, d0) = (pointing_ra_deg.to_radians(), pointing_dec_deg.to_radians());
    // Only stars that the widest search can reach, with room for the frame's own size.
    let half_diag_rad =
        0.5 * frame.width_px.hypot(frame.height_px) * hint.scale_arcsec_per_px / 206_264.806;
    let reach = (matching.search_radius_frac + 1.0) * half_diag_rad;
    let refs: Vec<RefStar> = sky
        .iter()
        .enumerate()
        .filter_map(|(k, s)| {
            let (xi, eta) = project(s.ra_deg.to_radians(), s.dec_deg.to_radians(), a0, d0)?;
            (xi.abs() <= reach && eta.abs() <= reach && xi.is_finite() && eta.is_finite())
                .then_some(RefStar {
                    xi_rad: xi,
                    eta_rad: eta,
                    mag: s.mag,
                    index: k,
                })
        })
        .collect();
    let m = crossmatch::run(detections, &refs, frame, hint, matching)
        .map_err(|e| Error::Match(Box::new(e)))?;
    let (xc, yc) = (m.model.norm.x0_px, m.model.norm.y0_px);
    let (xi_c, eta_c) = m.model.apply(xc, yc, m.model.mag_ref);
    let (a1, d1) = deproject(xi_c, eta_c, a0, d0);

    let det_mag = |i: usize, sky_k: Option<usize>| match plate.magnitude_source {
        MagnitudeSource::Instrumental => instrumental_mag(detections[i].flux),
        MagnitudeSource::GaiaG => sky_k.map_or(f64::NAN, |k| sky[k].mag),
    };
    // With the magnitude term, pairs without a finite magnitude stay out of the fit.
    let mut inputs = Vec::with_capacity(m.pairs.len());
    let mut fitted_pairs = Vec::with_capacity(m.pairs.len());
    for p in &m.pairs {
        let s = &sky[p.ref_index];
        let mag = det_mag(p.det, Some(p.ref_index));
        if plate.magnitude_term && !mag.is_finite() {
            continue;
        }
        let Some((xi, eta)) = project(s.ra_deg.to_radians(), s.dec_deg.to_radians(), a1, d1) else {
            continue;
        };
        inputs.push(PlateInput {
            x: detections[p.det].x,
            y: detections[p.det].y,
            xi_rad: xi,
            eta_rad: eta,
            mag,
            weight: None,
        });
        fitted_pairs.push(*p);
    }
    let solution = fit(&inputs, frame.width_px, frame.height_px, plate)?;
    let mut stars: Vec<ReducedStar> = detections
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let mag = det_mag(i, None);
            let mag = if mag.is_finite() {
                mag
            } else {
                solution.mag_ref
            };
            let (xi, eta) = solution.apply(d.x, d.y, mag);
            let (a, dd) = deproject(xi, eta, a1, d1);
            ReducedStar {
                ra_deg: a.to_degrees(),
                dec_deg: dd.to_degrees(),
                matched: None,
            }
        })
        .collect();
    for (p, (inp, r)) in fitted_pairs
        .iter()
        .zip(inputs.iter().zip(&solution.residuals))
    {
        // Matched stars use their own magnitude (Gaia G included) for the measured position.
        let (xi, eta) = solution.apply(inp.x, inp.y, inp.mag);
        let (a, dd) = deproject(xi, eta, a1, d1);
        stars[p.det] = ReducedStar {
            ra_deg: a.to_degrees(),
            dec_deg: dd.to_degrees(),
            matched: Some(MatchInfo {
                sky: p.ref_index,
                dxi_mas: r.dxi_mas,
                deta_mas: r.deta_mas,
                used: r.used,
            }),
        };
    }
    let mut matching = m;
    matching.pairs = fitted_pairs;
    Ok(FrameReduction {
        matching,
        tangent_ra_deg: a1.to_degrees(),
        tangent_dec_deg: d1.to_degrees(),
        solution,
        stars,
    })
}
