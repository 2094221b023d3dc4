//! Frames: pixels with their mask, header metadata (time, instrument, pointing, WCS) and FITS I/O.

mod frame;

pub use frame::Image;
