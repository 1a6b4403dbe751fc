//! The NavOne supervisor: the launch config (which nodes run, how they restart, the mission
//! and its replan rules), the node processes, the mission's event loop, the MCAP recording
//! and the run report. Nodes never depend on this crate: it sits on top of
//! `navone-runtime` and talks to them only over the loop's channels.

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
