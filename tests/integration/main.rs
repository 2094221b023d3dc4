//! One integration-test binary for the command line and the shipped pipelines. A new test goes
//! into the module of what it exercises.

mod advise;
mod bad_input;
mod check;
mod epochs;
mod fail_alone;
mod golden;
mod paper;
mod pipelines;
mod premium_expected;
mod report;
mod resume;
mod shard;
mod support;
