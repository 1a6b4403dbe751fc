//! `navone-controller`: drive a simulated robot along episodes' reference paths with the DWA
//! controller, run as the controller node of the loop, benchmark its control step, and replay
//! the node along a run's recording.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

#[derive(Parser)]
#[command(
    name = "navone-controller",
    version,
    about = "DWA local controller for NavOne"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Drive a kinematic unicycle along each episode's reference path and report.
    Follow(cmd::follow::FollowArgs),
    /// Run as a node of the loop: pose, plan and map in; velocity commands and status out.
    Serve(cmd::ConfigArgs),
    /// Time the control step (median, p99) with the configured samples.
    Bench(cmd::bench::BenchArgs),
    /// Step the controller again along a run's recording and set its commands beside the
    /// recorded ones.
    Replay(cmd::replay::ReplayArgs),
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    navone_runtime::exit::code(match Cli::parse().command {
        Command::Follow(a) => cmd::follow::run(a),
        Command::Serve(a) => cmd::serve::serve(&a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Replay(a) => cmd::replay::run(a),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
