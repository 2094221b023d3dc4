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

/// The centre of a catalogue (normalised mean of the unit vectors), degrees: the pointing to
/// use for a frame whose header and frame table give none, when the catalogue was extracted
/// around the field. None for an empty catalogue.
pub fn catalogue_centre(sky: &[SkyStar]) -> Option<(f64, f64)> {
    let mut v = [0.0; 3];
    for s in sky {
        let (a, d) = (s.ra_deg.to_radians(), s.dec_deg.to_radians());
        v[0] += d.cos() * a.cos();
        v[1] += d.cos() * a.sin();
        v[2] += d.sin();
    }
    let r = v[0].hypot(v[1]);
    if sky.is_empty() || (r == 0.0 && v[2] == 0.0) {
        return None;
    }
    Some((
        v[1].atan2(v[0]).to_degrees().rem_euclid(360.0),
        v[2].atan2(r).to_degrees(),
    ))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crossmatch::{Parity, Similarity};
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;

    /// A sky about (100, +30) deg seen by a 2048^2 frame at 0.5"/px, rotated 10 deg, whose
    /// centroids are biased along x by `bias_px_per_mag` x (G - 15), as wG is for an
    /// asymmetric PSF, with 0.01 px noise. Flux = 10^(-0.4 (G - 25)).
    fn biased_frame(bias_px_per_mag: f64) -> (Vec<Detection>, Vec<SkyStar>) {
        let mut rng = Pcg64::seed_from_u64(77);
        let (a0, d0) = (100f64.to_radians(), 30f64.to_radians());
        let sim = Similarity::new(
            1023.5,
            1023.5,
            0.5 * AS,
            10f64.to_radians(),
            Parity::Direct,
            [0.0, 0.0],
        );
        let mut sky = Vec::new();
        let mut dets = Vec::new();
        for k in 0..1500 {
            let (xi, eta) = (
                rng.random_range(-900.0..900.0) * AS,
                rng.random_range(-900.0..900.0) * AS,
            );
            let (ra, dec) = deproject(xi, eta, a0, d0);
            let g = rng.random_range(12.0..18.0);
            sky.push(SkyStar {
                ra_deg: ra.to_degrees(),
                dec_deg: dec.to_degrees(),
                mag: g,
                source_id: k,
            });
            // Invert the similarity: u = (w - t) / c.
            let c2 = sim.c[0] * sim.c[0] + sim.c[1] * sim.c[1];
            let u = [
                (xi * sim.c[0] + eta * sim.c[1]) / c2,
                (eta * sim.c[0] - xi * sim.c[1]) / c2,
            ];
            let (x, y) = (1023.5 + u[0], 1023.5 + u[1]);
            if !(0.0..2048.0).contains(&x) || !(0.0..2048.0).contains(&y) {
                continue;
            }
            let nx = rng.random_range(-0.017..0.017);
            let ny = rng.random_range(-0.017..0.017);
            dets.push(Detection {
                x: x + bias_px_per_mag * (g - 15.0) + nx,
                y: y + ny,
                flux: 10f64.powf(-0.4 * (g - 25.0)),
            });
        }
        (dets, sky)
    }

    #[test]
    fn the_magnitude_term_absorbs_a_brightness_dependent_bias() {
        let (dets, sky) = biased_frame(0.02);
        let frame = FrameGeometry {
            width_px: 2048.0,
            height_px: 2048.0,
        };
        let hint = Hint::scale_only(0.5);
        let run = |p: &Params| {
            reduce_frame(
                &dets,
                &sky,
                100.0,
                30.0,
                &frame,
                &hint,
                &crossmatch::Params::default(),
                p,
            )
            .expect("reduce")
        };
        let plain = run(&Params::default());
        for source in [MagnitudeSource::Instrumental, MagnitudeSource::GaiaG] {
            let with = run(&Params {
                magnitude_term: true,
                magnitude_source: source,
                ..Params::default()
            });
            let s = &with.solution;
            assert_eq!(s.n_constants(), 32);
            let nt = s.xi_coeffs_rad.len() - 1;
            // 0.02 px/mag at 0.5"/px = 10 mas/mag along the pixel x axis, rotated by 10 deg; the
            // term corrects the bias, so it points the other way.
            let am = s.xi_coeffs_rad[nt] * super::super::MAS_PER_RAD;
            let bm = s.eta_coeffs_rad[nt] * super::super::MAS_PER_RAD;
            assert!((am.hypot(bm) - 10.0).abs() < 0.3, "{source:?}: {am} {bm}");
            assert!(
                ((-bm).atan2(-am).to_degrees() - 10.0).abs() < 2.0,
                "{source:?}: {am} {bm}"
            );
            // The noise alone: 0.017/sqrt(3) px = 4.9 mas per axis.
            assert!(
                s.rms_xi_mas < 5.5 && s.rms_eta_mas < 5.5,
                "{source:?}: {} {}",
                s.rms_xi_mas,
                s.rms_eta_mas
            );
        }
        // Without the term the bias stays in the residuals: 10 cos 10 deg x std(G) (1.73) ~ 17 mas.
        assert!(
            plain.solution.rms_xi_mas > 14.0,
            "{}",
            plain.solution.rms_xi_mas
        );
    }
}
