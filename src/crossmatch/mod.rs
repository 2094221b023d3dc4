//! (filled by the crossmatch work)
