//! A stop asked for from outside (SIGINT, SIGTERM; the binary installs the handler): in the frame
//! pass the run starts no new frame, finishes those in progress, keeps their products and says
//! how to go on (docs/products.md#the-output-folder); elsewhere it stops at once.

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

static IN_FRAMES: AtomicBool = AtomicBool::new(false);

/// While alive, the run is in its frame pass, where a stop waits for the frames in progress.
pub struct FramePass;

impl FramePass {
    pub fn start() -> FramePass {
        IN_FRAMES.store(true, Ordering::SeqCst);
        FramePass
    }
}

impl Drop for FramePass {
    fn drop(&mut self) {
        IN_FRAMES.store(false, Ordering::SeqCst);
    }
}

/// Whether a stop now can wait for frames in progress; outside the frame pass (simulation,
/// catalogue, premium, other commands) there is nothing to finish, and it is immediate.
pub fn in_frame_pass() -> bool {
    IN_FRAMES.load(Ordering::SeqCst)
}
