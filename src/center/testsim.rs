//! The grid frames live in `crate::testkit`; these names stay for the detect tests that import
//! them from here.

pub use crate::testkit::{nearest, std_mean};
