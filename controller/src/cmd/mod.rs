//! The controller's subcommands, one module each.

pub mod bench;
pub mod follow;
pub mod serve;
