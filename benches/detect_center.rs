//! Background + detection on a 2048 x 2048 frame with ~330 stars, and `gauss` on all of them, one
//! thread (targets: < 60 ms and < 20 ms). Prints the median of several runs and writes the frame
//! (raw little-endian f32) and the detections for benches/detect_center_compare.py, which times
//! sep and photutils on the same data.
//!
//! cargo bench --bench detect_center

use astroplate::center::{self, Method, NoiseModel};
use astroplate::detect;
use astroplate::image::Image;
use astroplate::psf::Epsf;
use astroplate::simulate::noise::PixelNoise;
use astroplate::simulate::profile::PixelGaussian;
use astroplate::simulate::render::{Placed, add_star};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::io::Write;
use std::time::Instant;

const SIZE: usize = 2048;
const STARS: usize = 330;

fn frame() -> Image {
    let mut rng = Pcg64::seed_from_u64(2048);
    let psf = PixelGaussian::new(3.0 / 2.354_820_045_030_949);
    let mut buf = vec![0.0; SIZE * SIZE];
    for _ in 0..STARS {
        let x: f64 = rng.random_range(20.0..SIZE as f64 - 20.0);
        let y: f64 = rng.random_range(20.0..SIZE as f64 - 20.0);
        let u: f64 = rng.random_range(0.0..1.0);
        let flux = 1e3 * 1e3f64.powf(u);
        let s = Placed {
            x,
            y,
            flux,
            psf: &psf as &dyn Epsf,
        };
        add_star(&mut buf, SIZE, SIZE, &s, 1e-3);
    }
    let noise = PixelNoise {
        pedestal_adu: 0.0,
        sky_adu: 200.0,
        gain: 1.0,
        read_noise_adu: 5.0,
        poisson: true,
        clip_adu: Some(65535.0),
        quantise: false,
    };
    noise.apply(&mut buf, &mut rng);
    Image {
        width: SIZE,
        height: SIZE,
        data: buf,
        mask: Vec::new(),
    }
}

/// On-CPU time of this thread (ns) from /proc/thread-self/schedstat: on a machine shared with
/// other jobs the wall clock also counts the time spent waiting for a core.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// (wall ms, on-CPU ms) of f.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let (c0, t0) = (cpu_ns(), Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    let cpu = match (c0, cpu_ns()) {
        (Some(a), Some(b)) => (b - a) as f64 / 1e6,
        _ => f64::NAN,
    };
    (out, wall, cpu)
}

/// A reference loop to scale the figures by the machine's state: one 512-bin histogram pass over
/// 4M f32 values (about 3-4 ms on an idle 3 GHz core).
fn reference_pass(img: &Image) -> f64 {
    let v: Vec<f32> = img.data.iter().map(|&x| x as f32).collect();
    let (h, _, cpu) = timed(|| {
        let mut h = [0u32; 512];
        for &x in &v {
            let t = (x - 150.0) * 5.0;
            if (0.0..512.0).contains(&t) {
                h[t as usize] += 1;
            }
        }
        h
    });
    std::hint::black_box(h);
    cpu
}

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let img = frame();
    let dparams = detect::Params::default();
    let cparams = center::Params {
        methods: vec![Method::Gauss],
        ..Default::default()
    };
    let noise = NoiseModel {
        read_noise_e: 5.0,
        ..Default::default()
    };
    let runs = 9;
    let mut t: [Vec<f64>; 6] = Default::default();
    let mut last = None;
    for _ in 0..runs {
        let (bg, w, c) = timed(|| detect::Background::estimate(&img, 64, 3.0, 10, 3, 0.2));
        std::hint::black_box(bg);
        t[0].push(w);
        t[1].push(c);
        let (out, w, c) = timed(|| detect::run(&img, Some(65535.0), &dparams).expect("detect"));
        t[2].push(w);
        t[3].push(c);
        let sigma = out.fwhm_px / astroplate::psf::FWHM_PER_SIGMA;
        let (cs, w, c) = timed(|| {
            center::run_analytic(&img, &out.detections, sigma, &noise, &cparams).expect("center")
        });
        t[4].push(w);
        t[5].push(c);
        last = Some((out, cs));
    }
    let [b_w, b_c, d_w, d_c, g_w, g_c] = t;
    let reference = median_ms((0..runs).map(|_| reference_pass(&img)).collect());
    let (out, c) = last.expect("at least one run");
    let ok = c.iter().filter(|c| c.x.is_finite()).count();
    println!(
        "frame {SIZE}x{SIZE}, {STARS} stars injected: {} detected, FWHM {:.3} px, {ok} gauss fits",
        out.detections.len(),
        out.fwhm_px
    );
    println!("median of {runs} runs, one thread        wall ms   on-CPU ms");
    println!(
        "background only                   {:8.2}  {:8.2}",
        median_ms(b_w),
        median_ms(b_c)
    );
    println!(
        "background + detection (< 60)     {:8.2}  {:8.2}",
        median_ms(d_w),
        median_ms(d_c)
    );
    println!(
        "gauss on all detections (< 20)    {:8.2}  {:8.2}",
        median_ms(g_w),
        median_ms(g_c)
    );
    println!("reference: 4M-value histogram pass          {reference:8.2}");

    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench_detect_center");
    if std::fs::create_dir_all(&dir).is_ok() {
        let bytes: Vec<u8> = img
            .data
            .iter()
            .flat_map(|&v| (v as f32).to_le_bytes())
            .collect();
        let _ = std::fs::write(dir.join("frame.f32"), bytes);
        if let Ok(mut f) = std::fs::File::create(dir.join("detections.csv")) {
            let _ = writeln!(f, "x,y,flux,gauss_x,gauss_y");
            for (d, g) in out.detections.iter().zip(&c) {
                let _ = writeln!(f, "{},{},{},{},{}", d.x, d.y, d.flux, g.x, g.y);
            }
        }
        println!("frame and detections written to {}", dir.display());
    }
}
