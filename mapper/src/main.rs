//! `navone-mapper`: the mapper's command line — `build` maps a recorded sequence or a point
//! cloud, `evaluate` renders, maps and scores generated houses, `bench` measures the voxel
//! grid, `serve` is the mapper node of the loop.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

#[derive(Parser)]
#[command(name = "navone-mapper", version, about = "NavOne mapper")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build top-down maps from posed RGB-D frames (TUM layout) or a PLY cloud.
    Build(cmd::build::BuildArgs),
    /// Render houses of a split, map them and score the maps against the generated ones.
    Evaluate(cmd::evaluate::EvaluateArgs),
    /// Integration throughput and memory of the voxel grid against a plain hash map.
    Bench(cmd::bench::BenchArgs),
    /// The mapper node: publish a pre-built scene folder (and again when it changes), or
    /// with --frames map the camera channel's frames as they arrive.
    Serve(cmd::serve::ServeArgs),
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    navone_runtime::exit::code(match Cli::parse().command {
        Command::Build(a) => cmd::build::run(a),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Serve(a) => cmd::serve::run(a),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
