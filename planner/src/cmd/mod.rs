//! The planner's subcommands, one module each.

pub mod analyze;
pub mod bench;
pub mod embed;
pub mod eval;
pub mod extract;
pub mod init;
pub mod plan;
pub mod serve;
pub mod train;
