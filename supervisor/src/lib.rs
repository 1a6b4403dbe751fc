//! The NavOne supervisor: the launch config, the node processes and their restarts, the
//! mission's event loop and replan rules, the recording and the run report. It stands on the
//! IPC layer, the recording and the mapper's scoring; no node may depend on it.
//!
//! It talks to the nodes only over the loop's channels.

pub mod batch;
pub mod chaos;
pub mod config;
pub mod lock;
pub mod mission;
pub mod phases;
pub mod procs;
pub mod record;
pub mod report;
pub mod watch;
