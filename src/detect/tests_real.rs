//! The frame FWHM on real third-party frames, against an independent estimate.

use super::*;
use crate::image::{MetaOverrides, read_frame};
use crate::testkit::real;

/// Frame FWHM (px) of the eight 2MASS Ks tiles by tests/reference/fwhm_reference.py (pure Python,
/// run on 2026-12-15): adaptive Gaussian-weighted second moments (Bernstein & Jarvis 2002) of the
/// 40 brightest isolated stars it selects itself (3 x 3 box sums 8 sigma above an annulus sky, no
/// brighter neighbour within 12 px), median; no code shared with src/detect/. The quartiles of
/// its 40 stars span about +-0.1-0.3 px around these medians.
const TWOMASS_REFERENCE: [(&str, f64); 8] = [
    ("1350080", 3.037),
    ("1350092", 3.046),
    ("1420186", 3.089),
    ("1420198", 3.158),
    ("1430080", 3.071),
    ("1430092", 3.161),
    ("1440186", 3.236),
    ("1440198", 3.248),
];

#[test]
fn twomass_tiles_fwhm_within_10_percent_of_an_independent_estimate() {
    for (scan, want) in TWOMASS_REFERENCE {
        let f = format!("2mass_m17_ks_tiles_astropy_data/aK_asky_990502s{scan}.fits.gz");
        let fr = read_frame(&real(&f), None, &MetaOverrides::default()).unwrap();
        let out = run(&fr.image, fr.meta.saturation_adu, &Params::default()).unwrap();
        eprintln!(
            "{scan}: FWHM {:.3} px from {} of {} stars (independent {want:.3}); {:?}",
            out.fwhm_px,
            out.fwhm_source.describe(),
            out.fwhm_stars,
            out.warnings
        );
        assert!(
            (out.fwhm_px / want - 1.0).abs() < 0.10,
            "{scan}: FWHM {} vs {want}",
            out.fwhm_px
        );
        assert_eq!(out.fwhm_source, FwhmSource::GaussFits);
        assert!(out.fwhm_stars >= 40, "{scan}: {} stars", out.fwhm_stars);
    }
}
