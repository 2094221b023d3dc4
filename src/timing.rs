//! Time per stage, for finding where a run's time goes on one's own frames
//! (docs/performance.md#time-per-stage): with `ASTROPLATE_STAGE_TIMES=1` in the environment a run
//! prints on stderr, at its end, the seconds each stage took, summed over frames and threads, and
//! how many times it ran. A stage's span includes the spans inside it. Unset, a span costs one
//! load of a flag.

use std::sync::{Mutex, OnceLock};
use std::time::Instant;

fn enabled() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("ASTROPLATE_STAGE_TIMES").is_some_and(|v| v != "0"))
}

/// (stage, seconds, spans), in the order the stages first ran.
static TOTALS: Mutex<Vec<(&'static str, f64, usize)>> = Mutex::new(Vec::new());

/// Counts the time until it is dropped towards `stage`.
pub struct Span {
    stage: &'static str,
    start: Option<Instant>,
}

pub fn span(stage: &'static str) -> Span {
    Span {
        stage,
        start: enabled().then(Instant::now),
    }
}

impl Drop for Span {
    fn drop(&mut self) {
        let Some(start) = self.start else { return };
        let s = start.elapsed().as_secs_f64();
        let mut t = TOTALS.lock().unwrap_or_else(|p| p.into_inner());
        match t.iter_mut().find(|e| e.0 == self.stage) {
            Some(e) => {
                e.1 += s;
                e.2 += 1;
            }
            None => t.push((self.stage, s, 1)),
        }
    }
}

/// The table of the stages' times so far, when asked for; None otherwise.
pub fn report() -> Option<String> {
    if !enabled() {
        return None;
    }
    let t = TOTALS.lock().unwrap_or_else(|p| p.into_inner());
    let mut text = String::from("stage times (s, summed over frames and threads):\n");
    for (stage, s, n) in t.iter() {
        text.push_str(&format!("  {stage}: {s:.4} s in {n} spans\n"));
    }
    Some(text)
}
