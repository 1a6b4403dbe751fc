//! `navone-planner`: extract a path from probability maps, plan with NavOne, evaluate
//! planners on a dataset, train, analyse, benchmark, and run as the planner node of the loop.

mod cmd;
mod malloc;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "navone-planner",
    version,
    about = "NavOne planning: path extraction, evaluation, training, benchmarks, the planner node"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Extract a path from a path and a goal probability map (16-bit PNGs) on an occupancy map.
    Extract(cmd::extract::ExtractArgs),
    /// Run a planner on every episode of a split and print SR / SPL / TL / NE.
    Eval(cmd::eval::EvalArgs),
    /// Train NavOne on a dataset (configs/train/*.ron).
    Train(cmd::train::TrainArgs),
    /// Angles between the visual, instruction, rotation and position features (paper Table 8).
    Analyze(cmd::analyze::AnalyzeArgs),
    /// Print the mean-pooled, L2-normalised sentence embedding of the text encoder (JSON).
    Embed(cmd::embed::EmbedArgs),
    /// Write a freshly initialised (untrained) checkpoint for a model config.
    Init(cmd::init::InitArgs),
    /// Plan with NavOne on a scene folder and draw the paper's Figure 5 panels.
    Plan(cmd::plan::PlanArgs),
    /// Run as the planner node of the loop: instruction, pose and map in; plans out.
    Serve(cmd::serve::ServeArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: cmd::bench::BenchWhat,
    },
}

fn main() -> ExitCode {
    malloc::keep_freed_pages();
    navone_runtime::logging::init();
    navone_runtime::exit::code(match Cli::parse().command {
        Command::Extract(a) => cmd::extract::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Embed(a) => cmd::embed::run(a),
        Command::Init(a) => cmd::init::run(a),
        Command::Plan(a) => cmd::plan::run(a),
        Command::Serve(a) => cmd::serve::serve(a),
        Command::Bench { what } => cmd::bench::run(what),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
