//! The simulator's subcommands, one module each.

pub mod generate;
pub mod render;
pub mod serve;
pub mod show;
pub mod stats;
