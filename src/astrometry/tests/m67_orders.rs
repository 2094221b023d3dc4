//! Every one of the 72 M67 frames solves, mirrored, with the expected number of matches, scale,
//! orientation and rms per plate order; measured positions agree with Gaia to the O-C.

use super::m67::{m67, median, sep_mas};
use super::*;

/// Per-frame figures of one order and weighting.
#[derive(Debug, Clone, Default)]
struct OrderFigures {
    unclipped: Vec<f64>,
    clipped: Vec<f64>,
    rejected: Vec<f64>,
    sigma_extra: Vec<f64>,
}

/// Measured with inverse-variance weights (the default) and the default clipping (3 sigma, 5
/// passes): (order, median rms unclipped, median rms clipped (mas, both axes pooled), median
/// fraction rejected (%)), over the 72 frames (docs/method/plate.md#measured-m67). The M67 set has
/// neither centering nor catalogue errors, so every star weighs 1/sigma_extra^2: the fit is the
/// unit-weight one, and only the clipping differs (normalised residuals pooled over both axes
/// instead of each axis's rms).
const M67_WEIGHTED: [(usize, f64, f64, f64); 4] = [
    (1, 76.5, 47.0, 7.2),
    (2, 73.8, 47.7, 6.5),
    (3, 27.9, 16.6, 5.0),
    (4, 27.5, 16.3, 4.6),
];

#[test]
fn m67_all_72_frames_solve_with_the_expected_rms_per_order() {
    let data = m67();
    assert_eq!(data.loaded.frames.len(), 72);
    assert_eq!(
        (data.loaded.width_px, data.loaded.height_px),
        (2048.0, 2048.0)
    );
    // rms[passes][order - 1][axis]: the default 5 clipping passes, and 2.
    let mut rms: Vec<Vec<[Vec<f64>; 2]>> = vec![vec![[Vec::new(), Vec::new()]; 4]; 2];
    // Per weighting (inverse variance, unit) and order: per-frame rms (both axes pooled) unclipped
    // and with the default clipping, and the fraction of the stars the clipping rejects.
    let mut per_weights: Vec<Vec<OrderFigures>> = vec![vec![OrderFigures::default(); 4]; 2];
    let mut n_matches = Vec::new();
    let mut scales = Vec::new();
    let mut rotations = Vec::new();
    for f in data.frames() {
        let s = data
            .solve(&f, &data.info(f.pointing_deg))
            .unwrap_or_else(|e| panic!("frame {}: {e}", f.name));
        let m = &s.matched;
        let p = &s.plates[0];
        assert_eq!(m.matching.parity, Parity::Mirrored, "frame {}", f.name);
        assert_eq!(p.solution.order, 4);
        n_matches.push(m.pairs.len() as f64);
        scales.push(m.matching.scale_arcsec_per_px);
        rotations.push(m.matching.rotation_deg);
        // Every order on the same stars, about the same tangent point.
        let (a1, d1) = m.tangent_rad;
        let inputs: Vec<PlateInput> = p
            .fitted
            .iter()
            .map(|fs| {
                let (ra, dec) = m.catalogue.at_epoch_deg[fs.catalog_index];
                let (xi, eta) =
                    project(ra.to_radians(), dec.to_radians(), a1, d1).expect("project");
                PlateInput::new(f.centers[fs.star].x, f.centers[fs.star].y, xi, eta, fs.mag)
            })
            .collect();
        for (k, passes) in [5u32, 2].into_iter().enumerate() {
            for order in 1..=4u8 {
                let pp = plate::Params {
                    order,
                    max_passes: passes,
                    ..plate::Params::default()
                };
                let sol = plate::fit(&inputs, 2048.0, 2048.0, &pp).expect("fit");
                rms[k][order as usize - 1][0].push(sol.rms_xi_mas);
                rms[k][order as usize - 1][1].push(sol.rms_eta_mas);
            }
        }
        for (k, weights) in [plate::Weights::InverseVariance, plate::Weights::Unit]
            .into_iter()
            .enumerate()
        {
            for order in 1..=4u8 {
                let fit = |max_passes: u32| {
                    let pp = plate::Params {
                        order,
                        max_passes,
                        weights,
                        ..plate::Params::default()
                    };
                    plate::fit(&inputs, 2048.0, 2048.0, &pp).expect("fit")
                };
                let pooled =
                    |s: &plate::PlateSolution| s.rms_xi_mas.hypot(s.rms_eta_mas) / 2f64.sqrt();
                let (raw, clipped) = (fit(0), fit(5));
                let o = &mut per_weights[k][order as usize - 1];
                o.unclipped.push(pooled(&raw));
                o.clipped.push(pooled(&clipped));
                o.rejected
                    .push(clipped.n_rejected as f64 / inputs.len() as f64);
                o.sigma_extra.push(clipped.errors.sigma_extra_mas);
            }
        }
        // Measured positions of matched stars agree with Gaia to the O-C.
        for (fs, r) in p.fitted.iter().zip(&p.solution.residuals) {
            let (ra, dec) = m.catalogue.at_epoch_deg[fs.catalog_index];
            let dra = (fs.ra_deg - ra) * dec.to_radians().cos() * 3.6e6;
            let ddec = (fs.dec_deg - dec) * 3.6e6;
            assert!(
                (dra - r.dxi_mas).abs() < 1.0 && (ddec - r.deta_mas).abs() < 1.0,
                "{dra} {}",
                r.dxi_mas
            );
            assert!(sep_mas((fs.ra_deg, fs.dec_deg), p.sky_deg[fs.star]) < 1e-6);
        }
    }
    let mut med = [[[0.0; 2]; 4]; 2];
    for (k, passes) in [5, 2].into_iter().enumerate() {
        for o in 0..4 {
            let r = &rms[k][o];
            med[k][o] = [median(r[0].clone()), median(r[1].clone())];
            let lo = r[0]
                .iter()
                .chain(&r[1])
                .copied()
                .fold(f64::INFINITY, f64::min);
            let hi = r[0].iter().chain(&r[1]).copied().fold(0.0, f64::max);
            eprintln!(
                "M67 order {} ({passes} clipping passes): median rms xi {:.1} mas, eta {:.1} mas (frames {lo:.1}-{hi:.1})",
                o + 1,
                med[k][o][0],
                med[k][o][1]
            );
        }
    }
    eprintln!(
        "M67 matches per frame: median {}, min {}, max {}; scale {:.5}-{:.5} \"/px; rotation {:.3} to {:.3} deg",
        median(n_matches.clone()),
        n_matches.iter().copied().fold(f64::INFINITY, f64::min),
        n_matches.iter().copied().fold(0.0, f64::max),
        scales.iter().copied().fold(f64::INFINITY, f64::min),
        scales.iter().copied().fold(0.0, f64::max),
        rotations.iter().copied().fold(f64::INFINITY, f64::min),
        rotations.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    // The per-order table of docs/method/plate.md (M67, both weightings): medians over the 72 frames.
    for (k, name) in ["inverse_variance", "unit"].iter().enumerate() {
        for o in 0..4 {
            let f = &per_weights[k][o];
            eprintln!(
                "M67 {name} order {}: rms unclipped {:.1} mas, clipped (5 passes) {:.1} mas, rejected {:.1} %, sigma_extra {:.1} mas",
                o + 1,
                median(f.unclipped.clone()),
                median(f.clipped.clone()),
                100.0 * median(f.rejected.clone()),
                median(f.sigma_extra.clone()),
            );
        }
    }
    // Measured (medians over the frames, mas and %), asserted to +-1 mas and +-1 percentage point:
    // (order, unclipped, clipped, rejected %) with inverse-variance weights, the default.
    for (order, unclipped, clipped, rejected) in M67_WEIGHTED {
        let f = &per_weights[0][order - 1];
        let (u, c, r) = (
            median(f.unclipped.clone()),
            median(f.clipped.clone()),
            100.0 * median(f.rejected.clone()),
        );
        assert!(
            (u - unclipped).abs() <= 1.0
                && (c - clipped).abs() <= 1.0
                && (r - rejected).abs() <= 1.0,
            "order {order}: unclipped {u:.1} (recorded {unclipped}), clipped {c:.1} ({clipped}), rejected {r:.1} % ({rejected})"
        );
    }
    // Order 4 with weights and the default clipping: <= 18 mas.
    assert!(median(per_weights[0][3].clipped.clone()) <= 18.0);
    let within = |v: [f64; 2], lo: f64, hi: f64| v.iter().all(|x| (lo..=hi).contains(x));
    // Order 4 at the defaults: <= 18 mas (README: median 17, range 12-28).
    assert!(within(med[0][3], 10.0, 18.0), "order 4: {:?}", med[0][3]);
    // Orders 1-2 carry the field's 3rd/4th-order distortion, so their residuals are not
    // Gaussian and each clipping pass trims the field edge: 50-65 mas (README: 55-60) holds
    // with 2 passes, while the 5 default passes give ~47 mas (docs/plate.md).
    for o in 0..2 {
        assert!(
            within(med[1][o], 50.0, 65.0),
            "order {} (2 passes): {:?}",
            o + 1,
            med[1][o]
        );
        assert!(
            within(med[0][o], 40.0, 55.0),
            "order {} (5 passes): {:?}",
            o + 1,
            med[0][o]
        );
    }
    assert!(
        within(med[1][3], 10.0, 18.0),
        "order 4 (2 passes): {:?}",
        med[1][3]
    );
    // Every frame at the same scale and orientation: 0.5797-0.5800 "/px and an x-reflection
    // with 0.57-0.62 deg rotation in the README, i.e. a y-reflection rotated by 180.6 deg here.
    for (&s, &r) in scales.iter().zip(&rotations) {
        assert!((0.5795..=0.5802).contains(&s), "scale {s}");
        let r180 = (r + 360.0).rem_euclid(360.0) - 180.0;
        assert!((0.3..=0.9).contains(&r180), "rotation {r}");
    }
    // README: 196-406 Gaia matches per frame, median 369.
    assert!(median(n_matches) >= 300.0);
}
