//! Plots and run reports. Text is drawn with the embedded DejaVu Sans, so no system font or
//! fontconfig is needed.

pub mod epsf_plots;
pub mod font;
pub mod html;
pub mod lines;
pub mod plate_plots;

use std::path::PathBuf;

/// A plot that could not be drawn or written. plotters' error type is generic over the backend,
/// so its text is kept rather than the error itself.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    #[error("plate plot {}: {message}", path.display())]
    PlatePlot { path: PathBuf, message: String },
}
