//! The real data of the tests: `../shared/data` beside the project (or `$LIDARCAL_DATA`).
//!
//! * The folder is absent (a fresh clone elsewhere): [`dataset`] prints one `SKIPPED real
//!   data:` line naming the test's data and returns `None`; the test returns early.
//! * The folder is present but the test's data are not in it, or `LIDARCAL_REQUIRE_DATA=1`
//!   is set and the folder is absent: the test fails. So a machine that has the data (this
//!   one, CI) cannot pass a real-data test by skipping it.

use std::path::PathBuf;

/// The data root: `$LIDARCAL_DATA`, else `../shared/data` relative to the workspace root.
pub fn root() -> PathBuf {
    std::env::var_os("LIDARCAL_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"))
}

/// `root()/relative` when the data root exists (see the crate doc for what happens
/// otherwise).
///
/// # Panics
/// When the root exists but `relative` does not, or when `LIDARCAL_REQUIRE_DATA=1` and the
/// root does not exist.
pub fn dataset(relative: &str) -> Option<PathBuf> {
    let root = root();
    if !root.is_dir() {
        assert!(
            std::env::var_os("LIDARCAL_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "LIDARCAL_REQUIRE_DATA=1 but the real data folder {} is absent",
            root.display()
        );
        eprintln!(
            "SKIPPED real data: {} not found (needs {relative}; set LIDARCAL_DATA to run this test)",
            root.display()
        );
        return None;
    }
    let path = root.join(relative);
    assert!(
        path.exists(),
        "the real data folder {} exists but {relative} is missing: a real-data test may not skip here",
        root.display()
    );
    Some(path)
}
