//! The pipeline description file (TOML), its validation, and the stage runner.
//!
//! The file's stages are one closed enum; each variant holds its module's `Params` with the
//! defaults of docs/method/, so `pipeline.resolved.toml` is simply the parsed file written back.

pub mod advise;
pub mod cli;
pub mod compare;
pub mod config;
pub mod context;
pub mod describe;
pub mod error;
pub mod frames;
pub mod interrupt;
pub mod job;
pub mod keys;
pub mod log;
pub mod outdir;
pub mod plan;
pub mod products;
pub mod progress;
mod report;
pub mod resume;
pub mod rows;
pub mod runner;
pub mod shard;
mod stage_errors;
pub mod validate;

pub use config::{PipelineFile, Stage};
pub use error::PipelineError;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_fuzz;
