//! `navone-sim`: generate the synthetic R2R-TopDown-style dataset, draw an episode, print
//! the dataset's statistics, render a camera sequence, and run the simulated robot as a node.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "navone-sim",
    version,
    about = "Synthetic houses and the R2R-TopDown-style dataset for NavOne"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate houses (scene folders) and train / val_seen / val_unseen episodes.
    Generate(cmd::generate::GenerateArgs),
    /// Draw the four panels of the paper's Figure 2 for one episode.
    Show(cmd::show::ShowArgs),
    /// Render an egocentric RGB-D + labels sequence of one house along a frontier
    /// exploration, in the TUM RGB-D layout.
    Render(cmd::render::RenderArgs),
    /// Run the simulated robot (or a pose replay) as a node of the loop.
    Serve(cmd::serve::ServeArgs),
    /// Print the paper's Table 1 for a dataset.
    Stats(cmd::stats::StatsArgs),
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    navone_runtime::exit::code(match Cli::parse().command {
        Command::Generate(a) => cmd::generate::run(a),
        Command::Show(a) => cmd::show::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Stats(a) => cmd::stats::run(a),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
