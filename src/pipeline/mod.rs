//! (filled by the pipeline work)
