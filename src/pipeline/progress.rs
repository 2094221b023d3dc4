//! Progress over frames: a bar on a terminal, one plain line per frame otherwise.

use std::io::IsTerminal;

pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: usize,
    count: std::sync::atomic::AtomicUsize,
}

impl Progress {
    pub fn new(total: usize) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames {elapsed} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            total,
            count: Default::default(),
        }
    }

    pub fn done(&self, frame: &str, ok: bool) {
        let k = self
            .count
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            + 1;
        match &self.bar {
            Some(b) => {
                b.set_message(frame.to_string());
                b.inc(1);
            }
            None => eprintln!(
                "astroplate: [{k}/{}] {frame}: {}",
                self.total,
                if ok { "done" } else { "failed" }
            ),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
