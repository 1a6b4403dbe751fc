//! `navone-planner bench`: the extractor against the `pathfinding` crate, end-to-end
//! planning against PyTorch, a training step against PyTorch, and logit parity.

mod model;
mod network;
mod torch;

use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum BenchWhat {
    /// This project's A* against the pathfinding crate's, on 256² and 1024² grids.
    Extract {
        /// Timed repetitions of each case.
        #[arg(long, default_value_t = 31)]
        reps: usize,
    },
    /// End-to-end planning by stage, FLOPs, memory, the PyTorch forward and
    /// sentence-transformers' text encoder (ratios; PyTorch from `NAVONE_TORCH_PYTHON`).
    Model {
        /// Model config (configs/model/*.ron).
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        /// Timed plans.
        #[arg(long, default_value_t = 20)]
        reps: usize,
        /// Skip the PyTorch comparisons (network and text encoder).
        #[arg(long)]
        no_torch: bool,
        /// Also write the rows (network f32 and bf16 beside PyTorch, the planning cases)
        /// to this JSON file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// One training step here and in PyTorch (same network, batch, thread count): the ratio.
    Train {
        /// Model config (configs/model/*.ron).
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        /// Samples per step.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 10)]
        reps: usize,
    },
    /// Largest logit difference between candle and the PyTorch rebuild on the same weights.
    Parity {
        /// Model config (configs/model/*.ron).
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        /// Folder for the weights and inputs both sides read.
        #[arg(long, default_value = "target/parity")]
        out: PathBuf,
    },
}

pub fn run(what: BenchWhat) -> Result<()> {
    let table = match what {
        BenchWhat::Extract { reps } => {
            navone_planner::bench::run(&[256, 1024], reps.max(1)).map_err(anyhow::Error::msg)?
        }
        BenchWhat::Model {
            model,
            reps,
            no_torch,
            json,
        } => model::model(&model, reps.max(1), !no_torch, json.as_deref())?,
        BenchWhat::Train { model, batch, reps } => model::train(&model, batch.max(1), reps.max(1))?,
        BenchWhat::Parity { model, out } => model::parity(&model, &out)?,
    };
    print!("{table}");
    Ok(())
}
