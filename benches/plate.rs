//! Match + order-4 plate fit for a 2048^2 frame with 1000 detected stars, on one core, through
//! the path every frame takes (`astrometry::solve_frame`: catalogue propagated and projected,
//! match, plate). Prints the median wall time per frame of: the hint path (pointing, rotation
//! and parity known, offset vote), the pattern path (scale only), and the plate fit alone.
//!
//! cargo bench --bench plate

use std::time::Instant;

use astroplate::astrometry::{self, FrameInfo};
use astroplate::catalog::CatalogStar;
use astroplate::catalog::projection::{deproject, project};
use astroplate::center::Center;
use astroplate::crossmatch::{self, Detection, Parity, Similarity};
use astroplate::plate::{self, PlateInput};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;
/// The pointing: the tangent point of the synthetic sky.
const POINTING_DEG: (f64, f64) = (132.8, 11.8);

fn inverse(s: &Similarity, w: [f64; 2]) -> (f64, f64) {
    let dw = [w[0] - s.t[0], w[1] - s.t[1]];
    let c2 = s.c[0] * s.c[0] + s.c[1] * s.c[1];
    let u = [
        (dw[0] * s.c[0] + dw[1] * s.c[1]) / c2,
        (dw[1] * s.c[0] - dw[0] * s.c[1]) / c2,
    ];
    (s.xc_px + u[0], s.yc_px + s.parity.sign() * u[1])
}

/// A catalogue over 40' x 40' dense enough for ~1000 detections in the 19.8' frame.
fn sky(truth: &Similarity, seed: u64) -> (Vec<CatalogStar>, Vec<Detection>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let half = 20.0 * 60.0 * AS;
    let (a0, d0) = (POINTING_DEG.0.to_radians(), POINTING_DEG.1.to_radians());
    let mut cat = Vec::new();
    let mut dets = Vec::new();
    for k in 0..5000 {
        let (xi, eta) = (rng.random_range(-half..half), rng.random_range(-half..half));
        let mag = 12.0 + 8.0 * rng.random_range(0.0f64..1.0).powf(0.3);
        let (ra, dec) = deproject(xi, eta, a0, d0);
        cat.push(CatalogStar {
            g_mag: Some(mag),
            ..CatalogStar::new(k, ra.to_degrees(), dec.to_degrees(), 2016.0)
        });
        let (x, y) = inverse(truth, [xi, eta]);
        if (0.0..2048.0).contains(&x)
            && (0.0..2048.0).contains(&y)
            && rng.random_range(0.0..1.0) > 0.12
        {
            dets.push(Detection {
                x: x + 0.05 * rng.random_range(-1.0..1.0),
                y: y + 0.05 * rng.random_range(-1.0..1.0),
                flux: 1e8 * 10f64.powf(-0.4 * (mag + rng.random_range(-0.3..0.3))),
            });
        }
    }
    (cat, dets)
}

/// "median X ms (fastest Y ms)": on a shared machine the fastest run is the least disturbed.
fn median_ms(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!("median {:.2} ms (fastest {:.2} ms)", v[v.len() / 2], v[0])
}

fn main() {
    let truth = Similarity::new(
        1023.5,
        1023.5,
        0.58 * AS,
        0.6f64.to_radians(),
        Parity::Mirrored,
        [15.0 * AS, -9.0 * AS],
    );
    let (cat, dets) = sky(&truth, 1);
    let centers: Vec<Center> = dets
        .iter()
        .enumerate()
        .map(|(i, d)| Center {
            x: d.x,
            y: d.y,
            flux: d.flux,
            // The detections carry uniform +-0.05 px noise: sigma 0.029 px.
            x_err: 0.029,
            y_err: 0.029,
            ..Center::unmeasured(i, 0)
        })
        .collect();
    let frame = FrameInfo {
        width_px: 2048.0,
        height_px: 2048.0,
        epoch_jyear: Some(2016.0),
        pointing_rad: Some((POINTING_DEG.0.to_radians(), POINTING_DEG.1.to_radians())),
        scale_arcsec_per_px: Some(0.58),
        orientation: None,
        wcs: None,
        fwhm_px: None,
    };
    let params = crossmatch::Params::default();
    let plate_params = plate::Params::default();
    let runs = 41;
    let mut report = Vec::new();
    let solve = |frame: &FrameInfo| {
        astrometry::solve_frame(frame, &dets, &[&centers], &cat, &params, &plate_params)
            .expect("solve")
    };
    for (name, orientation) in [
        (
            "hint (rotation + parity known, offset vote)",
            Some((0.0, Parity::Mirrored)),
        ),
        ("pattern (scale only)", None),
    ] {
        let frame = FrameInfo {
            orientation,
            ..frame
        };
        let mut times = Vec::new();
        let mut n_pairs = 0;
        for _ in 0..runs {
            let t0 = Instant::now();
            let s = solve(&frame);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            n_pairs = s.plates[0].solution.n_used;
        }
        report.push(format!(
            "match + order-4 plate, {} detections, {}: {} ({} stars in the plate fit)",
            dets.len(),
            name,
            median_ms(times),
            n_pairs
        ));
    }
    let s = solve(&frame);
    let (a1, d1) = s.matched.tangent_rad;
    let inputs: Vec<PlateInput> = s.plates[0]
        .fitted
        .iter()
        .filter_map(|f| {
            let (ra, dec) = s.matched.catalogue.at_epoch_deg[f.catalog_index];
            let (xi, eta) = project(ra.to_radians(), dec.to_radians(), a1, d1)?;
            let c = &centers[f.star];
            Some(PlateInput {
                center_err_px: Some([c.x_err, c.y_err]),
                ..PlateInput::new(c.x, c.y, xi, eta, f.mag)
            })
        })
        .collect();
    for (label, weights) in [
        ("inverse-variance weights", plate::Weights::InverseVariance),
        ("unit weights", plate::Weights::Unit),
    ] {
        let p = plate::Params {
            weights,
            ..plate_params.clone()
        };
        let mut times = Vec::new();
        for _ in 0..runs {
            let t0 = Instant::now();
            let _ = plate::fit(&inputs, 2048.0, 2048.0, &p).expect("plate");
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        report.push(format!(
            "order-4 plate fit alone, {} stars, {label}: {}",
            inputs.len(),
            median_ms(times)
        ));
    }
    for line in report {
        println!("{line}");
    }
}
