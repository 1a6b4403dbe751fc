//! How every binary ends: one documented set of exit codes, and the marker that tells a
//! configuration problem (a missing file or folder, a bad value) from a failure. The
//! supervisor never restarts a node that exits with [`CONFIG`]: the same configuration
//! would fail the same way; the mission ends at once with that node's message.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | done (a node stopped cleanly; the supervisor: mission reached) |
//! | 1 | failed (a node's error; the supervisor: mission failed) |
//! | 2 | the supervisor: mission aborted (a node kept dying, not ready, a signal) |
//! | 3 | the supervisor: refused (another supervisor holds the namespace) |
//! | 78 | configuration (`EX_CONFIG`): a launch config, a node's file, folder or value |

use std::fmt::Display;
use std::process::ExitCode;

pub const DONE: u8 = 0;
pub const FAILED: u8 = 1;
pub const ABORTED: u8 = 2;
pub const REFUSED: u8 = 3;
pub const CONFIG: u8 = 78;

/// Marks an error as a problem of configuration (exit code [`CONFIG`]).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Misconfigured(pub String);

/// `e` as a configuration problem (its message and causes kept).
pub fn misconfigured(e: impl Display) -> anyhow::Error {
    anyhow::Error::new(Misconfigured(format!("{e:#}")))
}

/// The exit code of a binary's result: its error printed to standard error, [`CONFIG`] for
/// a configuration problem, [`FAILED`] for any other error.
pub fn code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::from(DONE),
        Err(e) => {
            eprintln!("error: {e:#}");
            let config = e.chain().any(|c| c.is::<Misconfigured>());
            ExitCode::from(if config { CONFIG } else { FAILED })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_configuration_problem_keeps_its_code_through_context() {
        let e = misconfigured("scene maps/building: no such folder").context("starting the mapper");
        assert!(e.chain().any(|c| c.is::<Misconfigured>()));
        assert!(format!("{e:#}").contains("maps/building"));
    }
}
