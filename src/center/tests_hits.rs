//! docs/method/centering.md#hit-pixels: a cosmic-ray hit on a star's wing moves an unclipped
//! fit by a large fraction of a pixel; with `clip_hits` every method comes back to the noise,
//! flags the star `HITS_CLIPPED`, and leaves clean stars exactly as the paper's fit has them.

use super::*;
use crate::center::epsf::fit::{FitParams, fit_star};
use crate::simulate::profile::PixelGaussian;
use crate::testkit::{PEDESTAL, grid_frame};

const SIGMA: f64 = 2.0;
const FLUX: f64 = 2e5;
const HIT_ADU: f64 = 4000.0;

/// A noisy grid of Gaussian stars, and the same frame with one hit 1.5 sigma east of each star.
fn frames() -> (Image, Image, Vec<(f64, f64)>) {
    let psf = PixelGaussian::new(SIGMA);
    let (clean, truth) = grid_frame(&psf, FLUX, 5.0, 8, 30.0, 41, true);
    let mut hit = clean.clone();
    for &(x, y) in &truth {
        let (i, j) = ((x + 1.5 * SIGMA).round() as usize, y.round() as usize);
        hit.data[j * hit.width + i] += HIT_ADU;
    }
    (clean, hit, truth)
}

fn detection(img: &Image, x: f64, y: f64) -> Detection {
    crate::testkit::detection(img, 0, x.round(), y.round())
}

/// rms x error (px) over the grid and how many stars carry `HITS_CLIPPED`.
fn analytic(img: &Image, truth: &[(f64, f64)], method: Method, clip: bool) -> (f64, usize) {
    let params = Params {
        clip_hits: clip,
        ..Default::default()
    };
    let noise = NoiseModel::synthetic(5.0);
    let mut scratch = Scratch::default();
    let mut sum2 = 0.0;
    let mut flagged = 0;
    for &(x, y) in truth {
        let c = center_one(
            img,
            &detection(img, x, y),
            method,
            SIGMA,
            &noise,
            &params,
            params.fit_radius_sigma,
            &mut scratch,
        );
        assert_eq!(
            c.flags & flags::FIT_FAILED,
            0,
            "{}",
            flags::describe(c.flags)
        );
        sum2 += (c.x - x).powi(2);
        flagged += usize::from(c.flags & flags::HITS_CLIPPED != 0);
    }
    ((sum2 / truth.len() as f64).sqrt(), flagged)
}

#[test]
fn clipping_undoes_a_wing_hit_for_the_analytic_methods() {
    let (clean, hit, truth) = frames();
    for m in [Method::Gauss, Method::Wgauss, Method::Moffat] {
        let (base, f0) = analytic(&clean, &truth, m, true);
        let (unclipped, _) = analytic(&hit, &truth, m, false);
        let (clipped, f1) = analytic(&hit, &truth, m, true);
        eprintln!(
            "{}: clean {base:.4}, hit {unclipped:.4}, hit clipped {clipped:.4} px",
            m.name()
        );
        // A clean frame loses no pixel, so the fit is the paper's to the last digit.
        assert_eq!(f0, 0, "{}", m.name());
        assert_eq!(analytic(&clean, &truth, m, false).0, base);
        assert!(unclipped > 5.0 * base, "{}: the hit must matter", m.name());
        assert!(clipped < 1.3 * base, "{}: {clipped} vs {base}", m.name());
        assert_eq!(f1, truth.len(), "{}", m.name());
    }
}

#[test]
fn clipping_undoes_a_wing_hit_for_the_epsf_fit() {
    let (clean, hit, truth) = frames();
    let psf = PixelGaussian::new(SIGMA);
    let rms = |img: &Image, clip: bool| {
        let mut p = FitParams::new(2.5 * SIGMA);
        p.noise = NoiseModel::synthetic(5.0);
        p.clip_hits = clip;
        let mut s2 = 0.0;
        for &(x, y) in &truth {
            let f = fit_star(img, &psf, x.round(), y.round(), PEDESTAL, &p).expect("fit");
            assert!(f.ok());
            assert_eq!(
                f.flags & flags::HITS_CLIPPED != 0,
                clip && img.data != clean.data
            );
            s2 += (f.x - x).powi(2);
        }
        (s2 / truth.len() as f64).sqrt()
    };
    let (base, unclipped, clipped) = (rms(&clean, true), rms(&hit, false), rms(&hit, true));
    eprintln!("epsf fit: clean {base:.4}, hit {unclipped:.4}, hit clipped {clipped:.4} px");
    assert_eq!(rms(&clean, false), base);
    assert!(unclipped > 5.0 * base && clipped < 1.3 * base);
}
