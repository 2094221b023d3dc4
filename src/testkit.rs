//! Support shared by the unit tests.

use std::path::{Path, PathBuf};

/// `shared/data/real`: the first ancestor of the crate root that holds it, so the tests find it
/// from a worktree as well as from the main checkout. Panics when there is none: the real-data
/// tests are acceptance tests and must not pass by skipping.
pub fn shared_real() -> PathBuf {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    loop {
        let cand = dir.join("shared/data/real");
        if cand.is_dir() {
            return cand;
        }
        if !dir.pop() {
            panic!("no shared/data/real above {}", env!("CARGO_MANIFEST_DIR"));
        }
    }
}

/// A file or folder below `shared/data/real`.
pub fn real(rel: &str) -> PathBuf {
    shared_real().join(rel)
}
