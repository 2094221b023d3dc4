//! astroplate: star centering by least squares (Gaussian, weighted Gaussian, effective PSF),
//! cross-match to Gaia, polynomial plate models and the precision-premium statistic.
//!
//! Every stage is a module with plain typed functions that work without the pipeline; the
//! `pipeline` module chains them as a TOML description file says.
//!
//! Pixel convention inside the crate: 0-based, pixel (i, j) = column i, row j, centred on (i, j).
//! Files use the FITS convention (first pixel centre at 1.0, 1.0); conversion happens only at I/O.

pub mod advise;
pub mod astrometry;
pub mod catalog;
pub mod center;
pub mod crossmatch;
pub mod detect;
pub mod experiment;
pub mod flags;
pub mod image;
pub mod load_centers;
pub mod lsq;
pub mod params_check;
pub mod pipeline;
pub mod plate;
pub mod premium;
pub mod psf;
pub mod report;
pub mod simulate;
pub mod stats;
#[cfg(test)]
mod testkit;
#[cfg(test)]
mod tests_module_graph;
pub mod timing;
