//! Detection and gauss centering on simulated frames of the `ynao-1m-m35` night preset
//! (Moffat stars, sky, read noise, quantisation, cosmic rays, hot pixels, saturation).

use super::*;
use crate::center::{self, Method, NoiseModel};
use crate::simulate::night::Night;
use crate::simulate::params::night_preset;
use crate::simulate::profile::disc_sum;
use crate::testkit::std_mean;

#[test]
fn ynao_1m_m35_completeness_false_rate_and_gauss_against_bound() {
    let mut cfg = night_preset("ynao-1m-m35").expect("preset exists");
    cfg.frames = 2;
    let night = Night::new(&cfg).expect("night");
    let noise = NoiseModel {
        gain_e_per_adu: cfg.gain,
        read_noise_e: cfg.read_noise_e,
        sky_adu: None,
        quantisation_adu: crate::center::bound::QUANTISATION_ADU,
    };
    let (mut want, mut found, mut real_dets, mut false_dets, mut cosmic, mut cosmic_stars) =
        (0, 0, 0, 0, 0, 0);
    let (mut dx, mut crlb2, mut fitted2) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..cfg.frames {
        let fr = night.frame(k).expect("frame");
        let psf = fr.profile.build_epsf().expect("constant profile");
        let params = Params {
            fwhm_px: fr.profile.fwhm_px(),
            ..Default::default()
        };
        let out = run(&fr.image, Some(cfg.saturation_adu), &params).expect("detect");
        let sigma = out.fwhm_px / FWHM_PER_SIGMA;
        let want_rms =
            (cfg.sky_adu / cfg.gain + (cfg.read_noise_e / cfg.gain).powi(2) + 1.0 / 12.0).sqrt();
        eprintln!(
            "frame {k}: sigma_bg {:.3} (expected {want_rms:.3}), level {:.2}, flat {}, FWHM {:.3} (nominal {:.3})",
            out.background.sigma_bg,
            out.background.global_level,
            out.background.flat,
            out.fwhm_px,
            fr.profile.fwhm_px()
        );
        // Whole-ADU frames: the mesh noise must still match sky, read and quantisation noise.
        assert!((out.background.sigma_bg / want_rms - 1.0).abs() < 0.03);
        let rf = params.fit_radius_sigma * sigma;
        let truth: Vec<(f64, f64, f64)> = fr
            .truth
            .iter()
            .map(|t| (t.x - 1.0, t.y - 1.0, t.flux))
            .collect();
        let near = |x: f64, y: f64, r: f64| {
            truth
                .iter()
                .enumerate()
                .filter(|(_, t)| (t.0 - x).hypot(t.1 - y) <= r)
                .min_by(|a, b| {
                    (a.1.0 - x)
                        .hypot(a.1.1 - y)
                        .total_cmp(&(b.1.0 - x).hypot(b.1.1 - y))
                })
                .map(|(i, _)| i)
        };
        let frac = disc_sum(psf.as_ref(), rf);
        let pmax = crate::simulate::profile::psi_max(psf.as_ref());
        let n_pix = (std::f64::consts::PI * rf * rf).round() as usize;
        let mut isolated = vec![false; truth.len()];
        for (i, t) in truth.iter().enumerate() {
            // Truth-side "unflagged": R_f disc inside, not saturated, no neighbour brighter than
            // 1 % within 2 R_f.
            let inside = t.0 - rf > 0.0
                && t.1 - rf > 0.0
                && t.0 + rf < (cfg.width - 1) as f64
                && t.1 + rf < (cfg.height - 1) as f64;
            let saturated = t.2 * pmax + cfg.sky_adu >= 0.9 * cfg.saturation_adu;
            // The detector's two neighbour rules (NEIGHBOUR flag), applied to the truth.
            let crowded = truth.iter().enumerate().any(|(j, u)| {
                let d = (u.0 - t.0).hypot(u.1 - t.1);
                j != i
                    && ((d < params.isolation_radius_rf * rf
                        && u.2 > params.isolation_flux_ratio * t.2)
                        || (d < params.halo_radius_rf * rf && u.2 > params.halo_flux_ratio * t.2))
            });
            let snr = center::predicted_snr(&noise, t.2 * frac, n_pix, cfg.sky_adu);
            isolated[i] = inside && !saturated && !crowded;
            if inside && !saturated && !crowded && snr > 10.0 {
                want += 1;
                if out
                    .detections
                    .iter()
                    .any(|d| (d.x - t.0).hypot(d.y - t.1) < 1.5)
                {
                    found += 1;
                }
            }
        }
        for d in &out.detections {
            // Cosmic rays and hot pixels are flagged; stars centred just outside the frame (not
            // in the truth) are flagged EDGE.
            if d.flags & flags::COSMIC != 0 && near(d.x, d.y, 1.5).is_some() {
                cosmic_stars += 1;
            }
            if d.flags & (flags::COSMIC | flags::EDGE) != 0 {
                cosmic += 1;
                continue;
            }
            real_dets += 1;
            // A detection within one FWHM of a star is that star (possibly merged with a close
            // companion), not a false detection.
            if near(d.x, d.y, out.fwhm_px).is_none() {
                false_dets += 1;
            }
        }
        let cparams = center::Params {
            methods: vec![Method::Gauss],
            ..Default::default()
        };
        let cs = center::run_analytic(&fr.image, &out.detections, sigma, &noise, &cparams)
            .expect("center");
        for (d, c) in out.detections.iter().zip(&cs) {
            if c.flags & !crate::flags::WIDE_WINDOW != 0 || c.snr <= 100.0 {
                continue;
            }
            if let Some(i) = near(d.x, d.y, 1.5).filter(|&i| isolated[i]) {
                dx.push(c.x - truth[i].0);
                // The bound of the generating profile for this star (docs/method/bounds.md#cramer-rao-bound), and the
                // per-star bound of the fitted Gaussian that the Center reports.
                let (bx, _) = center::cramer_rao(
                    psf.as_ref(),
                    truth[i].0,
                    truth[i].1,
                    truth[i].2,
                    cfg.sky_adu,
                    &noise,
                    rf,
                    true,
                )
                .expect("bound");
                crlb2.push(bx * bx);
                fitted2.push(c.crlb_px * c.crlb_px);
            }
        }
    }
    let (sx, mx) = std_mean(&dx);
    let bound = (crlb2.iter().sum::<f64>() / crlb2.len() as f64).sqrt();
    let fitted = (fitted2.iter().sum::<f64>() / fitted2.len() as f64).sqrt();
    eprintln!(
        "completeness {found}/{want}; false {false_dets}/{real_dets} (+{cosmic} flagged cosmic, {cosmic_stars} of them on a star); \
         gauss S/N > 100: n {} std {sx:.4} mean {mx:+.4} px, mean CR bound {bound:.4} px (fitted-Gaussian bound {fitted:.4}), ratio {:.3}",
        dx.len(),
        sx / bound
    );
    assert!(want > 200);
    assert!(
        found as f64 >= 0.99 * want as f64,
        "completeness {found}/{want}"
    );
    // The false ones are sky-noise peaks tens of pixels from any star (2 with the preset's old
    // sky, 3 with today's on these two frames): a rate per frame area, not per star.
    assert!(
        false_dets <= 2 * cfg.frames && (false_dets as f64) < 0.01 * real_dets as f64,
        "false {false_dets}/{real_dets}"
    );
    assert!(dx.len() >= 50);
    // 2 x (20 cosmic rays + 30 hot pixels) were injected; hardly any star may carry the flag.
    assert!(
        cosmic >= 90 && cosmic_stars <= 3,
        "cosmic {cosmic}, on stars {cosmic_stars}"
    );
    assert!(sx <= 1.5 * bound, "std {sx} vs bound {bound}");
}
