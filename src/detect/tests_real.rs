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

/// Detection with the defaults on a file of ../shared/data/real, its FWHM printed.
fn detect_real(name: &str) -> DetectOutput {
    let fr = read_frame(&real(name), None, &MetaOverrides::default()).unwrap();
    let out = run(&fr.image, fr.meta.saturation_adu, &Params::default()).unwrap();
    eprintln!(
        "{name}: FWHM {:.3} px from {} of {} stars",
        out.fwhm_px,
        out.fwhm_source.describe(),
        out.fwhm_stars
    );
    out
}

#[test]
fn twomass_tiles_fwhm_within_10_percent_of_an_independent_estimate() {
    for (scan, want) in TWOMASS_REFERENCE {
        let out = detect_real(&format!(
            "2mass_m17_ks_tiles_astropy_data/aK_asky_990502s{scan}.fits.gz"
        ));
        eprintln!("{scan}: independent {want:.3}; {:?}", out.warnings);
        assert!(
            (out.fwhm_px / want - 1.0).abs() < 0.10,
            "{scan}: FWHM {} vs {want}",
            out.fwhm_px
        );
        assert_eq!(out.fwhm_source, FwhmSource::GaussFits);
        assert!(out.fwhm_stars >= 40, "{scan}: {} stars", out.fwhm_stars);
    }
}

/// The M13 frames by the same script: too faint for its 8 sigma one by one, so the sum of
/// frames 1-3 (no shift between them), stars from 3.5 sigma: 40 stars, median 2.155 px,
/// quartiles 1.77-2.54 px (run on 2026-12-18). Frames 4 and 5 are the same night 30 s later.
const M13_REFERENCE_PX: f64 = 2.155;

/// Each frame alone rests on 10-23 G fits whose own FWHM errors are 0.2-2 px (most stars sit
/// in the cluster's unresolved core), so frames 1-3, one field under one seeing, give 2.02,
/// 2.27 and 2.76 px: the five frames' median is held to 10 % of the reference, each frame to
/// 35 % (docs/method/detection.md#frame-fwhm).
#[test]
fn m13_frames_fwhm_against_an_independent_estimate_of_their_sum() {
    let mut fwhm = Vec::new();
    for k in 1..=5 {
        let out = detect_real(&format!(
            "m13_amateur_5frames_astropy_data/M13_blue_000{k}.fits"
        ));
        assert_eq!(out.fwhm_source, FwhmSource::GaussFits, "frame {k}");
        assert!(out.fwhm_stars >= 10, "frame {k}: {} stars", out.fwhm_stars);
        assert!(
            (out.fwhm_px / M13_REFERENCE_PX - 1.0).abs() < 0.35,
            "frame {k}: FWHM {} px",
            out.fwhm_px
        );
        fwhm.push(out.fwhm_px);
    }
    fwhm.sort_by(f64::total_cmp);
    assert!(
        (fwhm[2] / M13_REFERENCE_PX - 1.0).abs() < 0.10,
        "median of the five frames {} px",
        fwhm[2]
    );
}
