//! The supervisor's library part: its launch config, the node processes it runs, the run
//! report and the MCAP recording. The event loop is the `navone-supervisor` binary.

pub mod config;
pub mod procs;
pub mod record;
pub mod report;
