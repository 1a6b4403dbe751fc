//! The subcommands of `navone-mapper`.

pub mod bench;
pub mod build;
pub mod evaluate;
pub mod serve;
