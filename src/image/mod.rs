//! Frames: pixels with their mask, header metadata (time, instrument, pointing, WCS) and FITS I/O.

mod error;
pub mod fits;
mod frame;
mod header;
mod meta;
pub mod time;
pub mod wcs;

pub use error::Error;
pub use fits::{
    Bitpix, Compression, HduSelector, WriteOptions, read_image, write_image, write_image_with,
};
pub use frame::{Image, KEEP_BUFFERS_MAX_PX};
pub use header::{Card, CardValue, Header};
pub use meta::{Frame, FrameMeta, MetaOverrides, parse_sexagesimal, read_frame};
pub use wcs::{Projection, Sip, Tpv, Wcs};

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_real;
