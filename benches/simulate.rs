//! Time to simulate and write one `ynao-1m-m35` frame (2048 x 2048, about 330 stars) on one
//! thread (target < 0.5 s), split into rendering and FITS writing. Prints wall-clock time and the
//! thread's CPU time (from /proc/thread-self/stat), since on a loaded machine the wall clock
//! also counts the time the thread waited for a core. `SIMBENCH` may add stage keys
//! (not `frames`), e.g. `n_stars = 0` to time the sky alone; `SIMBENCH_PRESET` picks another
//! night preset.

use std::time::Instant;

use astroplate::simulate::{Params, Resolved, night, output};

/// CPU time (user + system, s) of the calling thread; None where /proc is not available.
fn thread_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() {
    let keys = std::env::var("SIMBENCH").unwrap_or_default();
    let preset = std::env::var("SIMBENCH_PRESET").unwrap_or("ynao-1m-m35".into());
    let params: Params =
        toml::from_str(&format!("preset = \"{preset}\"\nframes = 5\n{keys}")).expect("params");
    let Resolved::Night(cfg) = params.resolve().expect("preset") else {
        panic!("the benchmark needs a night preset")
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| {
        let t0 = Instant::now();
        let n = night::Night::new(&cfg).expect("night");
        let t_setup = t0.elapsed().as_secs_f64();
        let cpu0 = thread_cpu_s();
        let mut best = f64::INFINITY;
        let (mut best_render, mut best_write, mut stars) = (0.0, 0.0, 0);
        for k in 0..cfg.frames {
            let t1 = Instant::now();
            let f = n.frame(k).expect("frame");
            let t_render = t1.elapsed().as_secs_f64();
            let path = dir.path().join(&f.name);
            output::write_frame(&path, &f.image, &f.cards).expect("write");
            let total = t1.elapsed().as_secs_f64();
            if total < best {
                best = total;
                best_render = t_render;
                best_write = total - t_render;
                stars = f.truth.len();
            }
        }
        let cpu = match (cpu0, thread_cpu_s()) {
            (Some(a), Some(b)) => format!("{:.3} s", (b - a) / cfg.frames as f64),
            _ => "n/a".into(),
        };
        println!(
            "simulate {preset}: one {}x{} frame ({stars} stars on the frame), 1 thread: \
             wall {best:.3} s (render {best_render:.3} s, write {best_write:.3} s; best of {}), \
             CPU {cpu} per frame (mean); sky set-up once per night {t_setup:.3} s",
            cfg.width, cfg.height, cfg.frames
        );
    });
}
