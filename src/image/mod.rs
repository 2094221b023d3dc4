//! Frames: pixels with their mask, header metadata (time, instrument, pointing, WCS) and FITS I/O.

mod error;
pub mod fits;
mod frame;
mod header;

pub use error::ImageError;
pub use fits::{
    Bitpix, Compression, HduSelector, WriteOptions, read_image, write_image, write_image_with,
};
pub use frame::Image;
pub use header::{Card, CardValue, Header};

#[cfg(test)]
mod tests;
