//! Match + order-4 plate fit for a 2048^2 frame with 1000 detected stars, on one core.
//! Prints the median wall time per frame of: the hint path (pointing, rotation and parity
//! known, offset vote), the pattern path (scale only), and the plate fit alone.
//!
//! cargo bench --bench plate

use std::time::Instant;

use astroplate::crossmatch::{self, Detection, FrameGeometry, Hint, Parity, RefStar, Similarity};
use astroplate::plate::{self, PlateInput};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;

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
fn sky(truth: &Similarity, seed: u64) -> (Vec<RefStar>, Vec<Detection>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let half = 20.0 * 60.0 * AS;
    let cat: Vec<RefStar> = (0..5000)
        .map(|k| RefStar {
            xi_rad: rng.random_range(-half..half),
            eta_rad: rng.random_range(-half..half),
            mag: 12.0 + 8.0 * rng.random_range(0.0f64..1.0).powf(0.3),
            index: k,
        })
        .collect();
    let mut dets = Vec::new();
    for c in &cat {
        let (x, y) = inverse(truth, [c.xi_rad, c.eta_rad]);
        if (0.0..2048.0).contains(&x)
            && (0.0..2048.0).contains(&y)
            && rng.random_range(0.0..1.0) > 0.12
        {
            dets.push(Detection {
                x: x + 0.05 * rng.random_range(-1.0..1.0),
                y: y + 0.05 * rng.random_range(-1.0..1.0),
                flux: 1e8 * 10f64.powf(-0.4 * (c.mag + rng.random_range(-0.3..0.3))),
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
    let frame = FrameGeometry {
        width_px: 2048.0,
        height_px: 2048.0,
    };
    let params = crossmatch::Params::default();
    let plate_params = plate::Params::default();
    let runs = 41;
    let mut report = Vec::new();
    for (name, hint) in [
        (
            "hint (rotation + parity known, offset vote)",
            Hint {
                scale_arcsec_per_px: 0.58,
                rotation_deg: Some(0.0),
                parity: Some(Parity::Mirrored),
                wcs: None,
            },
        ),
        ("pattern (scale only)", Hint::scale_only(0.58)),
    ] {
        let mut times = Vec::new();
        let mut n_pairs = 0;
        for _ in 0..runs {
            let t0 = Instant::now();
            let m = crossmatch::run(&dets, &cat, &frame, &hint, &params).expect("match");
            let inputs: Vec<PlateInput> = m
                .pairs
                .iter()
                .map(|p| PlateInput {
                    x: dets[p.det].x,
                    y: dets[p.det].y,
                    xi_rad: cat[p.cat].xi_rad,
                    eta_rad: cat[p.cat].eta_rad,
                    mag: cat[p.cat].mag,
                    weight: None,
                })
                .collect();
            let sol = plate::fit(&inputs, 2048.0, 2048.0, &plate_params).expect("plate");
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            n_pairs = sol.n_used;
        }
        report.push(format!(
            "match + order-4 plate, {} detections, {}: {} ({} stars in the plate fit)",
            dets.len(),
            name,
            median_ms(times),
            n_pairs
        ));
    }
    let m = crossmatch::run(&dets, &cat, &frame, &Hint::scale_only(0.58), &params).expect("match");
    let inputs: Vec<PlateInput> = m
        .pairs
        .iter()
        .map(|p| PlateInput {
            x: dets[p.det].x,
            y: dets[p.det].y,
            xi_rad: cat[p.cat].xi_rad,
            eta_rad: cat[p.cat].eta_rad,
            mag: cat[p.cat].mag,
            weight: None,
        })
        .collect();
    let mut times = Vec::new();
    for _ in 0..runs {
        let t0 = Instant::now();
        let _ = plate::fit(&inputs, 2048.0, 2048.0, &plate_params).expect("plate");
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    report.push(format!(
        "order-4 plate fit alone, {} stars: {}",
        inputs.len(),
        median_ms(times)
    ));
    for line in report {
        println!("{line}");
    }
}
