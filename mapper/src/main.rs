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
    /// The mapper node: publish a pre-built scene folder (and again when it changes), or
    /// with --frames map the camera channel's frames as they arrive.
    Serve {
        #[arg(long, required_unless_present = "frames", conflicts_with = "frames")]
        scene: Option<PathBuf>,
        /// How often the folder is checked for changes, s.
        #[arg(long, default_value_t = 1.0)]
        watch: f64,
        /// Live mode: integrate posed camera frames from the loop's camera channel.
        #[arg(long)]
        frames: bool,
        /// Mapper settings for the live mode (RON).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Floor radius under each camera pose marked free in the live mode, m.
        #[arg(long, default_value_t = 0.18)]
        footprint: f64,
        /// Smallest time between two published maps in the live mode, s.
        #[arg(long, default_value_t = 1.0)]
        publish_period: f64,
    },
}

fn main() -> Result<()> {
    navone_runtime::logging::init();
    match Cli::parse().command {
        Command::Build(a) => cmd::build::run(a),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Serve {
            scene,
            watch,
            frames,
            config,
            footprint,
            publish_period,
        } => match (scene, frames) {
            (Some(scene), false) => cmd::serve::serve(&scene, watch),
            _ => {
                let mut config = match config {
                    Some(p) => navone_mapper::MapperConfig::load(&p)?,
                    None => navone_mapper::MapperConfig::default(),
                };
                config.footprint_radius_m = footprint;
                config.validate()?;
                cmd::serve::serve_frames(cmd::serve::LiveOptions {
                    config,
                    publish_period,
                })
            }
        },
    }
}
