//! The least-squares core that detection, centering, the plate fit and the premium curve share:
//! the Levenberg-Marquardt solver, the fitting window S and the loop that rebuilds it, the
//! analytic models (Gaussian, Moffat) and the dense linear algebra behind every fit of the crate
//! (`linalg`).
//!
//! It sits below `detect`, `center`, `plate` and `premium` and imports none of them, so that
//! those stages can share it without importing one another.

pub mod fit;
pub mod hits;
pub mod levenberg_marquardt;
pub mod linalg;
pub mod models;
pub mod window;

pub use fit::{Scratch, WindowFit, fit_in_window};
pub use hits::HitTest;
pub use levenberg_marquardt::{LsqError, Model, Options, Pixel, Solution, solve};
pub use window::{Weighting, WindowInfo};
