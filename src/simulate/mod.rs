//! Synthetic frames and nights with known truth (science.md section 3).

mod error;
pub mod noise;
pub mod paper;
pub mod profile;
pub mod render;
pub mod spec;

pub use error::Error;
pub use spec::{Part, ProfileSpec};
