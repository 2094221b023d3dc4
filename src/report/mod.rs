//! Plots and run reports. Text is drawn with the embedded DejaVu Sans, so no system font or
//! fontconfig is needed.

pub mod epsf_plots;
pub mod font;
pub mod lines;
pub mod plate_plots;
