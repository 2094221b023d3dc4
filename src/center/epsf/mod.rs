//! The effective PSF: gridded table, smoothing kernels, builder and fits (science.md 5, 4.3).

pub mod build;
pub mod fit;
pub mod grid;
pub mod kernel;
pub mod stats;
#[cfg(test)]
mod tests_build;
#[cfg(test)]
mod testutil;
