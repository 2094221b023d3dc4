//! Synthetic frames and nights with known truth (science.md section 3).

pub mod profile;
