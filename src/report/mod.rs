//! (filled by the report work)
