//! Helpers for the end-to-end tests in `tests/tests/`: locating the workspace's built
//! binaries so that a test runs exactly what a user runs.

use std::path::PathBuf;

/// Path of a workspace binary built in the same profile as the running test.
pub fn binary(name: &str) -> PathBuf {
    let mut dir = std::env::current_exe().expect("test executable path");
    dir.pop();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}
