//! (filled by the plate work)
