//! `navone-mapper`: the mapper's command line — `build` maps a recorded sequence or a point
//! cloud, `evaluate` renders, maps and scores generated houses, `bench` measures the voxel
//! grid, `serve` is the mapper node of the loop.

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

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
    /// Publish a pre-built scene folder as the loop's map, and again when it changes.
    Serve {
        #[arg(long)]
        scene: PathBuf,
        /// How often the folder is checked for changes, s.
        #[arg(long, default_value_t = 1.0)]
        watch: f64,
    },
}

fn main() -> Result<()> {
    navone_runtime::logging::init();
    match Cli::parse().command {
        Command::Build(a) => cmd::build::run(a),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Serve { scene, watch } => cmd::serve::serve(&scene, watch),
    }
}
