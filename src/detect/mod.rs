//! (filled by the detect work)
