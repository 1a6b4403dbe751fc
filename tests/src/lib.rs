//! Helpers for the end-to-end tests in `tests/tests/`: locating the workspace's built
//! binaries so that a test runs exactly what a user runs, and making a small dataset.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Path of a workspace binary built in the same profile as the running test. `cargo test
/// --workspace` builds every binary first (each crate's own tests need it).
pub fn binary(name: &str) -> PathBuf {
    let mut dir = std::env::current_exe().expect("test executable path");
    dir.pop();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is not built; run the tests with `cargo test --workspace --release`",
        path.display()
    );
    path
}

/// Runs a binary and returns its standard output; panics with its standard error on failure.
pub fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("binary starts");
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// Generates a small dataset (seed 5, scale 0.02) into `dir`.
pub fn small_dataset(dir: &Path) {
    run_ok(
        Command::new(binary("navone-sim"))
            .args(["generate", "--seed", "5", "--scale", "0.02", "--out"])
            .arg(dir),
    );
}
