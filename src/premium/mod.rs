//! (filled by the premium work)
