//! A stop asked for from outside (SIGINT, SIGTERM; the binary installs the handler): the run
//! starts no new frame, finishes those in progress, keeps their products and says how to go on
//! (docs/products.md#the-output-folder).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks the running pipeline to stop after the frames in progress.
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
