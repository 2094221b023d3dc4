//! ePSF benchmark (issue 5): build to convergence + fit on the peer-baseline frame, one thread.
//!
//! 2048 x 2048 px, 225 Gaussian stars (sigma 3 px, F = 1e5) on a Poisson sky of 1000 ADU plus
//! read noise 10 ADU; the ePSF is built from those 225 stars. Prints the median time of
//! `center::epsf::run_frame` (sampling-star selection, build, fit of every star), std(x - x_true)
//! and the Cramer-Rao bound. Then runs benches/epsf_photutils.py (photutils EPSFBuilder +
//! PSFPhotometry) on the same frame when a Python with photutils is found (`PHOTUTILS_PYTHON`,
//! default target/photutils-venv/bin/python).

use astroplate::center::epsf::{Candidate, Params, run_frame};
use astroplate::center::{self, Method, NoiseModel};
use astroplate::image::write_image;
use astroplate::psf::Epsf;
use astroplate::simulate::paper::{PaperFrameSpec, SkyNoise, frame};
use astroplate::simulate::profile::PixelGaussian;
use astroplate::{detect, flags};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::io::Write;
use std::time::Instant;

fn main() {
    let sigma = 3.0;
    let fwhm = 2.354_820_045_030_949 * sigma;
    let spec = PaperFrameSpec {
        flux: 1e5,
        sky_noise: SkyNoise::Poisson,
        ..Default::default()
    };
    let (mut img, truth) = frame(&spec, 20260101).expect("frame");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let read = Normal::new(0.0, 10.0).expect("read noise");
    for v in img.data.iter_mut() {
        *v += read.sample(&mut rng);
    }
    let noise = NoiseModel {
        gain_e_per_adu: 1.0,
        read_noise_e: 10.0,
        sky_adu: None,
        quantisation_adu: 0.0,
    };
    let det = detect::run(
        &img,
        None,
        &detect::Params {
            fwhm_px: fwhm,
            ..Default::default()
        },
    )
    .expect("detect");
    let cp = center::Params {
        methods: vec![Method::Gauss],
        ..Default::default()
    };
    let g = center::run_analytic(&img, &det.detections, sigma, &noise, &cp).expect("gauss");
    let cands: Vec<Candidate> = g
        .iter()
        .zip(&det.detections)
        .filter(|(c, _)| c.flags & flags::FIT_FAILED == 0)
        .map(|(c, d)| Candidate {
            x: c.x,
            y: c.y,
            flags: d.flags,
            background: None,
        })
        .collect();
    let sigma_bg = 1100f64.sqrt();
    let params = Params::default();
    let mut times = Vec::new();
    let mut result = None;
    for _ in 0..7 {
        let t = Instant::now();
        let r = run_frame(&img, &cands, fwhm, sigma, sigma_bg, &noise, &params).expect("run_frame");
        times.push(t.elapsed().as_secs_f64());
        result = Some(r);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    let (fits, field) = result.expect("ran");
    let mut dx = Vec::new();
    for f in fits.iter().filter(|f| f.ok()) {
        if let Some(t) = truth.iter().find(|t| (t.x - f.x).hypot(t.y - f.y) < 1.5) {
            dx.push(f.x - t.x);
        }
    }
    let n = dx.len() as f64;
    let m = dx.iter().sum::<f64>() / n;
    let std = (dx.iter().map(|d| (d - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let psf = PixelGaussian::new(sigma);
    let var: f64 = truth
        .iter()
        .filter_map(|t| center::cramer_rao(&psf, t.x, t.y, t.flux, 1000.0, &noise, 7.5, false))
        .map(|(sx, _)| sx * sx)
        .sum::<f64>()
        / truth.len() as f64;
    let bound = var.sqrt();
    let b = &field.tables()[0];
    println!(
        "astroplate epsf: run_frame (select + build + fit {} stars) median {:.3} s (min {:.3}), {} iterations, \
         std(x - x_true) {std:.5} px over {} stars, CR bound {bound:.5} px, ratio {:.3}",
        cands.len(),
        times[times.len() / 2],
        times[0],
        b.log.len(),
        dx.len(),
        std / bound
    );
    let _ = psf.value(0.0, 0.0);

    // The same frame for photutils.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/epsf-bench");
    std::fs::create_dir_all(&dir).expect("bench dir");
    write_image(&dir.join("frame.fits"), &img, &[]).expect("write frame");
    let mut t = std::fs::File::create(dir.join("truth.csv")).expect("truth.csv");
    writeln!(t, "x,y").expect("write");
    for s in &truth {
        writeln!(t, "{},{}", s.x, s.y).expect("write");
    }
    let mut c = std::fs::File::create(dir.join("candidates.csv")).expect("candidates.csv");
    writeln!(c, "x,y").expect("write");
    for s in &cands {
        writeln!(c, "{},{}", s.x, s.y).expect("write");
    }
    let py = std::env::var("PHOTUTILS_PYTHON").unwrap_or_else(|_| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/target/photutils-venv/bin/python"
        )
        .to_string()
    });
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/epsf_photutils.py");
    match std::process::Command::new(&py)
        .arg(script)
        .arg(&dir)
        .status()
    {
        Ok(s) if s.success() => {}
        Ok(s) => println!("photutils script failed ({s})"),
        Err(e) => println!(
            "photutils not run ({py}: {e}); set PHOTUTILS_PYTHON to a Python with photutils"
        ),
    }
}
