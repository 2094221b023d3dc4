//! One frame from measured stars to positions on the sky: the catalogue propagated to the
//! frame's epoch and projected about the pointing once, the match (`crossmatch`, shared by every
//! centering method), one plate per method (`plate`), and every star's (ra, dec) through it.
//!
//! This is the only place a frame is solved: the pipeline, the M67 tests and the plate bench all
//! come through [`match_frame`] / [`FrameMatch::plate`] (or [`solve_frame`], which chains them).
//! Pixels are 0-based throughout; FITS coordinates are made only when products are written.

mod blend;
mod error;
#[cfg(test)]
mod tests;

pub use error::Error;

use crate::catalog::CatalogStar;
use crate::catalog::projection::{deproject, project};
use crate::center::{Center, instrumental_mag};
use crate::crossmatch::{self, Detection, FrameGeometry, Hint, MatchResult, Parity, RefStar};
use crate::flags;
use crate::image::Wcs;
use crate::plate::{self, MagnitudeSource, PlateInput, PlateSolution};

const RAD_PER_ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

/// Catalogue magnitude given to stars without G: fainter than any real star, so they rank last
/// in the pattern match.
const NO_G_MAG: f64 = 99.0;

/// What is known about a frame before it is solved.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameInfo<'a> {
    pub width_px: f64,
    pub height_px: f64,
    /// Mid-exposure epoch (Julian year, TT).
    pub epoch_jyear: Option<f64>,
    /// Pointing (tangent point of the catalogue's projection for the match), radians.
    pub pointing_rad: Option<(f64, f64)>,
    /// Approximate pixel scale.
    pub scale_arcsec_per_px: Option<f64>,
    /// Orientation (rotation in degrees, parity) when known; None lets the pattern match find it.
    pub orientation: Option<(f64, Parity)>,
    /// The header's celestial WCS: its linear part near the centre starts the match.
    pub wcs: Option<&'a Wcs>,
    /// The frame's stellar FWHM (px), for the shifts of catalogue blends; None: not estimated.
    pub fwhm_px: Option<f64>,
}

/// A frame's measured stars. Index `i` of every slice is star (detection) `i`.
#[derive(Debug, Clone, Copy)]
pub struct Stars<'a> {
    /// The detections: the position of a star whose reference fit failed, and the flux that
    /// ranks stars for the pattern match.
    pub detected: &'a [Detection],
    /// The centres of the method whose positions are matched (the first centering method).
    pub reference: &'a [Center],
}

/// The catalogue at one frame's epoch.
#[derive(Debug, Clone)]
pub struct FrameCatalogue<'a> {
    pub stars: &'a [CatalogStar],
    /// (ra, dec) in degrees at the frame's epoch, in `stars` order.
    pub at_epoch_deg: Vec<(f64, f64)>,
}

/// The match of a frame, shared by every centering method (all fit the same detections).
#[derive(Debug, Clone)]
pub struct FrameMatch<'a> {
    pub catalogue: FrameCatalogue<'a>,
    pub matching: MatchResult,
    /// The frame centre the match found: the tangent point of the plates.
    pub tangent_rad: (f64, f64),
    /// Every match, in the matcher's order.
    pub pairs: Vec<MatchedStar>,
    /// The frame's epoch (Julian year, TT): the catalogue's positions and errors are at it.
    pub epoch_jyear: f64,
    width_px: f64,
    height_px: f64,
}

/// A star and its catalogue star.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedStar {
    pub star: usize,
    /// Index into the catalogue's stars.
    pub catalog_index: usize,
    /// The catalogue star's standard coordinates about the tangent point, radians (None when
    /// it does not project); computed once for all methods.
    pub standard_rad: Option<(f64, f64)>,
    /// The shift (px, on x and y) that catalogue stars without a detection of their own are
    /// predicted to give this star's centre (docs/method/plate.md#catalogue-blends).
    pub blend_px: [f64; 2],
}

/// A matched star that entered a method's plate fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FittedStar {
    pub star: usize,
    /// Index into the catalogue's stars.
    pub catalog_index: usize,
    /// The magnitude the fit used (`magnitude_source`).
    pub mag: f64,
    /// Measured position through the plate, degrees.
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Its 1-sigma errors on ra cos(dec) and dec, mas: the centering error through the plate,
    /// the plate's sigma_extra and its own covariance at the star
    /// ([`PlateSolution::position_error_mas`]).
    pub ra_err_mas: f64,
    pub dec_err_mas: f64,
    /// Flags the solve adds to the centre's (`flags::CATALOGUE_BLEND`).
    pub flags: u32,
}

/// One method's plate.
#[derive(Debug, Clone)]
pub struct MethodPlate {
    pub solution: PlateSolution,
    /// In the order of `solution.residuals`.
    pub fitted: Vec<FittedStar>,
    /// Every star's (ra, dec) in degrees through the plate, with the magnitude of the plate's
    /// `magnitude_source`; NaN where the method's fit failed (or, with the magnitude term on
    /// `gaia_g`, where the star has no match).
    pub sky_deg: Vec<(f64, f64)>,
}

/// A solved frame.
#[derive(Debug, Clone)]
pub struct FrameSolution<'a> {
    pub matched: FrameMatch<'a>,
    /// One per method of [`solve_frame`]'s `methods`, in order.
    pub plates: Vec<MethodPlate>,
}

/// Matches a frame's stars with the catalogue.
pub fn match_frame<'a>(
    frame: &FrameInfo,
    stars: &Stars,
    catalogue: &'a [CatalogStar],
    params: &crossmatch::Params,
) -> Result<FrameMatch<'a>, Error> {
    let epoch = frame.epoch_jyear.ok_or(Error::NoEpoch)?;
    let (a0, d0) = frame.pointing_rad.ok_or(Error::NoPointing)?;
    let scale = frame.scale_arcsec_per_px.ok_or(Error::NoScale)?;
    let dets: Vec<Detection> = stars
        .detected
        .iter()
        .enumerate()
        .map(|(i, d)| match stars.reference.get(i) {
            Some(c) if c.flags & flags::FIT_FAILED == 0 => Detection {
                x: c.x,
                y: c.y,
                flux: d.flux,
            },
            _ => *d,
        })
        .collect();
    let at_epoch_deg: Vec<(f64, f64)> = catalogue.iter().map(|s| s.at_epoch(epoch)).collect();
    // The whole catalogue, not only the part near the field: the match's statistics see every
    // star, and the products must not depend on how the catalogue was cut.
    let refs: Vec<RefStar> = catalogue
        .iter()
        .zip(&at_epoch_deg)
        .enumerate()
        .filter_map(|(k, (s, &(ra, dec)))| {
            let (xi, eta) = project(ra.to_radians(), dec.to_radians(), a0, d0)?;
            Some(RefStar {
                xi_rad: xi,
                eta_rad: eta,
                mag: s.g_mag.unwrap_or(NO_G_MAG),
                index: k,
            })
        })
        .collect();
    let geometry = FrameGeometry {
        width_px: frame.width_px,
        height_px: frame.height_px,
    };
    let hint = hint(frame, scale, (a0, d0), &geometry);
    let matching = crossmatch::run(&dets, &refs, &geometry, &hint, params)?;
    let tangent_rad = deproject(
        matching.offset_xi_arcsec * RAD_PER_ARCSEC,
        matching.offset_eta_arcsec * RAD_PER_ARCSEC,
        a0,
        d0,
    );
    let blends = frame.fwhm_px.map_or_else(
        || vec![[0.0; 2]; matching.pairs.len()],
        |f| blend::shifts_px(&refs, catalogue, &matching, &dets, f),
    );
    let pairs = matching
        .pairs
        .iter()
        .zip(blends)
        .map(|(p, blend_px)| {
            let (ra, dec) = at_epoch_deg[p.ref_index];
            let std = project(
                ra.to_radians(),
                dec.to_radians(),
                tangent_rad.0,
                tangent_rad.1,
            );
            MatchedStar {
                star: p.det,
                catalog_index: p.ref_index,
                standard_rad: std,
                blend_px,
            }
        })
        .collect();
    Ok(FrameMatch {
        catalogue: FrameCatalogue {
            stars: catalogue,
            at_epoch_deg,
        },
        matching,
        tangent_rad,
        pairs,
        epoch_jyear: epoch,
        width_px: frame.width_px,
        height_px: frame.height_px,
    })
}

/// The matcher's start: the header WCS where it places the frame, else scale (and orientation
/// when known) about the pointing. The scale stays the resolved one, so `[instrument]` still
/// overrides a header's.
fn hint(frame: &FrameInfo, scale: f64, pointing: (f64, f64), geometry: &FrameGeometry) -> Hint {
    let wcs = frame.wcs.and_then(|w| {
        Hint::from_wcs(
            w,
            pointing.0.to_degrees(),
            pointing.1.to_degrees(),
            geometry,
        )
    });
    Hint {
        scale_arcsec_per_px: scale,
        rotation_deg: frame.orientation.map(|o| o.0),
        parity: frame.orientation.map(|o| o.1),
        wcs: wcs.and_then(|h| h.wcs),
    }
}

impl FrameMatch<'_> {
    /// (star, catalogue index) of every match.
    pub fn star_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pairs.iter().map(|p| (p.star, p.catalog_index))
    }

    pub fn tangent_deg(&self) -> (f64, f64) {
        (
            self.tangent_rad.0.to_degrees(),
            self.tangent_rad.1.to_degrees(),
        )
    }

    /// Fits one method's plate on the matches: `centers` are that method's, aligned with the
    /// stars. Matches whose centre is unusable (`flags::UNUSABLE`: saturated, edge, neighbour,
    /// blended, masked, cosmic, failed fit), whose catalogue G is outside the plate's
    /// `ref_mag_min`/`ref_mag_max`, or (with the magnitude term) whose magnitude is not finite
    /// stay out. Each star in the fit carries its centering errors and its catalogue position's
    /// variance at the frame's epoch for the weights.
    pub fn plate(&self, centers: &[Center], params: &plate::Params) -> Result<MethodPlate, Error> {
        let mut inputs = Vec::with_capacity(self.pairs.len());
        let mut fitted = Vec::with_capacity(self.pairs.len());
        for &MatchedStar {
            star,
            catalog_index: cat,
            standard_rad: std,
            blend_px,
        } in &self.pairs
        {
            let Some(c) = centers.get(star) else {
                continue;
            };
            if c.flags & flags::UNUSABLE != 0 {
                continue;
            }
            let Some((xi, eta)) = std else {
                continue;
            };
            let cat_star = &self.catalogue.stars[cat];
            if !crate::catalog::g_in_window(cat_star.g_mag, params.ref_mag_min, params.ref_mag_max)
            {
                continue;
            }
            let mag = match params.magnitude_source {
                MagnitudeSource::Instrumental => instrumental_mag(c.flux),
                MagnitudeSource::GaiaG => cat_star.g_mag.unwrap_or(f64::NAN),
            };
            if params.magnitude_term && !mag.is_finite() {
                continue;
            }
            // (ra cos dec, dec) are (xi, eta) near the tangent point; the fit takes the variances.
            let catalog_var_mas2 = cat_star
                .position_covariance_mas2(self.epoch_jyear)
                .map(|c| [c[0][0], c[1][1]]);
            let mut center_err = center_err_px(c);
            let mut extra_flags = 0;
            if params.catalogue_blends {
                if let Some(e) = center_err.as_mut() {
                    if blend_px[0].abs() > e[0] || blend_px[1].abs() > e[1] {
                        extra_flags |= flags::CATALOGUE_BLEND;
                    }
                    *e = [e[0].hypot(blend_px[0]), e[1].hypot(blend_px[1])];
                }
            }
            inputs.push(PlateInput {
                x: c.x,
                y: c.y,
                xi_rad: xi,
                eta_rad: eta,
                mag,
                center_err_px: center_err,
                catalog_var_mas2,
            });
            fitted.push(FittedStar {
                flags: extra_flags,
                star,
                catalog_index: cat,
                mag,
                ra_deg: f64::NAN,
                dec_deg: f64::NAN,
                ra_err_mas: f64::NAN,
                dec_err_mas: f64::NAN,
            });
        }
        let solution = plate::fit(&inputs, self.width_px, self.height_px, params)?;
        let (a0, d0) = self.tangent_rad;
        let sky = |x: f64, y: f64, mag: f64| {
            let (xi, eta) = solution.apply(x, y, mag);
            let (a, d) = deproject(xi, eta, a0, d0);
            (a.to_degrees(), d.to_degrees())
        };
        // Each star with the magnitude the model was fitted on: with `gaia_g` that is its
        // match's G (an unmatched star has none, so no position when the term is on).
        let mut g_of_star = vec![f64::NAN; centers.len()];
        if params.magnitude_source == MagnitudeSource::GaiaG {
            for p in &self.pairs {
                if let Some(g) = g_of_star.get_mut(p.star) {
                    *g = self.catalogue.stars[p.catalog_index]
                        .g_mag
                        .unwrap_or(f64::NAN);
                }
            }
        }
        let sky_deg = centers
            .iter()
            .zip(&g_of_star)
            .map(|(c, &g)| {
                let mag = match params.magnitude_source {
                    MagnitudeSource::Instrumental => instrumental_mag(c.flux),
                    MagnitudeSource::GaiaG => g,
                };
                if c.flags & flags::FIT_FAILED == 0 {
                    sky(c.x, c.y, mag)
                } else {
                    (f64::NAN, f64::NAN)
                }
            })
            .collect::<Vec<_>>();
        // A fitted star is usable, so its position is the one just computed with the same magnitude.
        for (f, s) in fitted.iter_mut().zip(&inputs) {
            (f.ra_deg, f.dec_deg) = sky_deg[f.star];
            (f.ra_err_mas, f.dec_err_mas) =
                solution.position_error_mas(s.x, s.y, s.mag, s.center_err_px);
        }
        Ok(MethodPlate {
            solution,
            fitted,
            sky_deg,
        })
    }
}

/// A centre's errors (px) on x and y for the plate's weights; None unless both are known.
fn center_err_px(c: &Center) -> Option<[f64; 2]> {
    let ok = |e: f64| e.is_finite() && e >= 0.0;
    (ok(c.x_err) && ok(c.y_err)).then_some([c.x_err, c.y_err])
}

/// Matches a frame and fits one plate per method: `methods` holds each method's centres,
/// aligned with `stars`; the first is the one matched (`stars.reference` is ignored).
pub fn solve_frame<'a>(
    frame: &FrameInfo,
    detected: &[Detection],
    methods: &[&[Center]],
    catalogue: &'a [CatalogStar],
    matching: &crossmatch::Params,
    plate: &plate::Params,
) -> Result<FrameSolution<'a>, Error> {
    let stars = Stars {
        detected,
        reference: methods.first().copied().unwrap_or(&[]),
    };
    let matched = match_frame(frame, &stars, catalogue, matching)?;
    let plates = methods
        .iter()
        .map(|c| matched.plate(c, plate))
        .collect::<Result<_, _>>()?;
    Ok(FrameSolution { matched, plates })
}
