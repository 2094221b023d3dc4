//! docs/method/centering.md#moffat-and-asymmetric-profiles: the Moffat beta = 1.2 pixel-phase bias and the
//! flux-dependent offset of wG for the asymmetric set-4 stand-in (set 2 at sigma_P = 3 is in
//! center::epsf::tests_accept, beside the true profile's fit).

use super::*;
use crate::detect::Detection;
use crate::psf::Epsf;
use crate::simulate::profile::{self as prof, Mixture};
use crate::testkit::PEDESTAL;
use std::sync::Arc;

/// A noise-free frame of one star at (x, y): pedestal + F psi.
fn stamp(psf: &dyn Epsf, flux: f64, x: f64, y: f64, size: usize) -> Image {
    let mut img = Image::filled(size, size, PEDESTAL);
    for j in 0..size {
        for i in 0..size {
            img.data[j * size + i] += flux * psf.value(i as f64 - x, j as f64 - y);
        }
    }
    img
}

/// A detection at (x, y) as the pipeline would hand it over (peak above background).
fn start(img: &Image, x: f64, y: f64) -> Detection {
    crate::testkit::detection(img, 0, x, y)
}

fn fit_x(img: &Image, det: &Detection, method: Method, sigma: f64, scratch: &mut Scratch) -> f64 {
    let c = center_one(
        img,
        det,
        method,
        sigma,
        &NoiseModel::synthetic(1.0),
        &Params::default(),
        Params::default().fit_radius_sigma,
        scratch,
    );
    assert_eq!(
        c.flags & flags::FIT_FAILED,
        0,
        "fit failed: {}",
        flags::describe(c.flags)
    );
    c.x
}

#[test]
fn item4_moffat_pixel_phase_bias_of_g() {
    // (FWHM, max |bias| range, rms over phase) from docs/method/centering.md#pixel-phase-bias, the one-digit entries
    // widened by their rounding interval.
    let cases = [
        (2.0, (0.0070, 0.0072), Some(0.0048)),
        (2.5, (0.0013, 0.0014), Some(0.0009)),
        (3.0, (0.00045, 0.00055), None),
        (5.0, (0.00025, 0.00035), None),
    ];
    let mut scratch = Scratch::default();
    let n = 200;
    for (fwhm, (lo, hi), rms_want) in cases {
        let psf = prof::Moffat::new(prof::paper_set2(fwhm));
        let sp = prof::sigma_p(&psf, fwhm);
        let (x0, y0) = (32.0, 32.0);
        let mut bias = Vec::with_capacity(n);
        for k in 0..n {
            let phase = -0.5 + k as f64 / n as f64;
            let img = stamp(&psf, 1e6, x0 + phase, y0, 65);
            let det = start(&img, x0 + phase, y0);
            bias.push(fit_x(&img, &det, Method::Gauss, sp, &mut scratch) - (x0 + phase));
        }
        let max = bias.iter().fold(0.0f64, |m, b| m.max(b.abs()));
        let rms = (bias.iter().map(|b| b * b).sum::<f64>() / n as f64).sqrt();
        eprintln!("FWHM {fwhm}: sigma_P {sp:.4} max bias {max:.5} rms {rms:.5}");
        assert!(
            max >= lo * 0.95 && max <= hi * 1.05,
            "FWHM {fwhm}: max bias {max}"
        );
        if let Some(r) = rms_want {
            assert!((rms / r - 1.0).abs() < 0.06, "FWHM {fwhm}: rms {rms}");
        }
        // Odd in phase: b(phi) = -b(-phi) (phase -1/2 has no mirror inside the scan).
        for k in 1..n / 2 {
            assert!(
                (bias[n / 2 + k] + bias[n / 2 - k]).abs() < 0.05 * max + 1e-6,
                "FWHM {fwhm}: not odd"
            );
        }
        // For FWHM <= 3 the centre is pulled towards the pixel centre.
        if fwhm <= 3.0 {
            let k = bias
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .map(|e| e.0)
                .unwrap_or(0);
            let phase = -0.5 + k as f64 / n as f64;
            assert!(
                bias[k] * phase < 0.0,
                "FWHM {fwhm}: largest bias {} at phase {phase}",
                bias[k]
            );
        }
    }
}

#[test]
fn item7_set4_wg_offset_drifts_with_flux_g_does_not() {
    let parts: Vec<(f64, f64, f64, Arc<dyn Epsf>)> = prof::paper_set4()
        .into_iter()
        .map(|(w, ox, oy, s)| (w, ox, oy, Arc::new(prof::Moffat::new(s)) as Arc<dyn Epsf>))
        .collect();
    let psf = Mixture::new(parts);
    let sp = 1.944; // sigma_P of the stand-in (docs/method/simulation.md#profiles)
    let pmax = prof::psi_max(&psf);
    let mut scratch = Scratch::default();
    // Peaks 60000 * 10^(-0.2 k) and the faint end of the claim, 30.
    let mut peaks: Vec<f64> = (0..17)
        .map(|k| 60000.0 * 10f64.powf(-0.2 * k as f64))
        .collect();
    peaks.push(30.0);
    let phases: Vec<f64> = (0..6).map(|k| -0.5 + (k as f64 + 0.5) / 6.0).collect();
    let (mut g_mean, mut wg_mean) = (Vec::new(), Vec::new());
    for &peak in &peaks {
        let (mut sg, mut sw, mut n) = (0.0, 0.0, 0.0);
        for &px in &phases {
            for &py in &phases {
                let (x, y) = (30.0 + px, 30.0 + py);
                let img = stamp(&psf, peak / pmax, x, y, 61);
                let det = start(&img, x, y);
                sg += fit_x(&img, &det, Method::Gauss, sp, &mut scratch) - x;
                sw += fit_x(&img, &det, Method::Wgauss, sp, &mut scratch) - x;
                n += 1.0;
            }
        }
        g_mean.push(sg / n);
        wg_mean.push(sw / n);
    }
    eprintln!("peaks {peaks:?}\nG  {g_mean:?}\nwG {wg_mean:?}");
    let (top, faint) = (wg_mean[0], wg_mean[peaks.len() - 1]);
    assert!((faint - 0.100).abs() < 0.003, "wG at peak 30: {faint}");
    assert!((top - 0.124).abs() < 0.003, "wG at peak 60000: {top}");
    // Monotonic: the offset grows with the peak (the list runs from bright to faint).
    for k in 1..peaks.len() {
        assert!(
            wg_mean[k] <= wg_mean[k - 1] + 1e-6,
            "wG not monotonic at peak {}",
            peaks[k]
        );
    }
    for m in &g_mean {
        assert!(
            (m - g_mean[0]).abs() < 1e-5,
            "G offset depends on flux: {g_mean:?}"
        );
    }
    // What the plate's magnitude term (a constant plus a term linear in m, docs/method/plate.md)
    // can take out of the drift: the line through (m, offset) by least squares, m = -2.5 log10
    // peak. Measured: the 0.0241 px range leaves 0.0039 px of residual at most.
    let mags: Vec<f64> = peaks.iter().map(|p| -2.5 * p.log10()).collect();
    let n = mags.len() as f64;
    let (mm, om) = (
        mags.iter().sum::<f64>() / n,
        wg_mean.iter().sum::<f64>() / n,
    );
    let slope = mags
        .iter()
        .zip(&wg_mean)
        .map(|(m, o)| (m - mm) * (o - om))
        .sum::<f64>()
        / mags.iter().map(|m| (m - mm).powi(2)).sum::<f64>();
    let left = mags
        .iter()
        .zip(&wg_mean)
        .map(|(m, o)| (o - om - slope * (m - mm)).abs())
        .fold(0.0f64, f64::max);
    eprintln!(
        "wG drift {:.4} px; after a linear magnitude term at most {left:.4} px",
        top - faint
    );
    assert!(
        left < 0.2 * (top - faint),
        "the magnitude term leaves {left} of {}",
        top - faint
    );
}

#[test]
fn moffat_method_recovers_a_moffat_star() {
    // Set-3 stand-in: Moffat beta 3.5, FWHM 6.44 px, pixel-integrated; the moffat model is
    // sampled at pixel centres, which at this FWHM changes beta and r0 only slightly.
    let shape = prof::paper_set3();
    let psf = prof::Moffat::new(shape);
    let sp = prof::sigma_p(&psf, 6.44);
    let mut scratch = Scratch::default();
    let params = Params {
        methods: vec![Method::Moffat],
        ..Default::default()
    };
    for (px, py) in [(0.0, 0.0), (0.31, -0.17), (-0.45, 0.4)] {
        let (x, y) = (40.0 + px, 40.0 + py);
        let img = stamp(&psf, 1e6, x, y, 81);
        let mut det = start(&img, x.round() + 0.3, y.round() - 0.2);
        det.background = PEDESTAL + 3.0;
        let c = center_one(
            &img,
            &det,
            Method::Moffat,
            sp,
            &NoiseModel::synthetic(1.0),
            &params,
            params.fit_radius_sigma,
            &mut scratch,
        );
        assert_eq!(c.flags, 0, "{}", flags::describe(c.flags));
        assert!(
            (c.x - x).abs() < 2e-4 && (c.y - y).abs() < 2e-4,
            "({}, {}) vs ({x}, {y})",
            c.x,
            c.y
        );
        let beta = c.beta.expect("moffat reports beta");
        assert!((beta / 3.5 - 1.0).abs() < 0.05, "beta {beta}");
        assert!((c.fwhm_px / 6.44 - 1.0).abs() < 0.03, "FWHM {}", c.fwhm_px);
        // Inside R_f the baseline trades against the Moffat wing: 0.1 % of the peak.
        assert!(
            (c.background - PEDESTAL).abs() < 1e-3 * det.peak,
            "background {}",
            c.background
        );
        assert!(c.sigma_px.is_none());
    }
}

#[test]
fn run_reports_unavailable_methods_and_bad_params() {
    let img = Image::filled(32, 32, 100.0);
    let det = start(&img, 16.0, 16.0);
    let noise = NoiseModel::synthetic(1.0);
    let p = Params {
        methods: vec![Method::Gauss, Method::Epsf],
        ..Default::default()
    };
    assert!(matches!(
        run_analytic(&img, std::slice::from_ref(&det), 1.5, &noise, &p),
        Err(Error::MethodUnavailable("epsf"))
    ));
    let p = Params {
        fit_radius_sigma: 0.0,
        ..Default::default()
    };
    assert!(matches!(
        run_analytic(&img, std::slice::from_ref(&det), 1.5, &noise, &p),
        Err(Error::InvalidParam {
            key: "fit_radius_sigma",
            ..
        })
    ));
    assert!(
        run_analytic(
            &img,
            std::slice::from_ref(&det),
            f64::NAN,
            &noise,
            &Params::default()
        )
        .is_err()
    );
    // A flat frame has no star: the fit fails with a flag, never a panic.
    let c = run_analytic(&img, &[det], 1.5, &noise, &Params::default()).expect("runs");
    assert!(
        c.iter()
            .all(|c| c.flags & flags::FIT_FAILED != 0 && c.x.is_nan())
    );
    let p: Params =
        toml::from_str("methods = [\"gauss\", \"moffat\", \"true_epsf\"]\nweights = \"model\"")
            .expect("toml");
    assert_eq!(
        p.methods,
        vec![Method::Gauss, Method::Moffat, Method::TrueEpsf]
    );
    assert_eq!(p.weights, Some(Weighting::Model));
    assert!(toml::from_str::<Params>("fit_radius = 3.0").is_err());
}
