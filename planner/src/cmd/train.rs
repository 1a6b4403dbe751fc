//! `navone-planner train`: train NavOne on a dataset (configs/train/*.ron); Ctrl-C finishes
//! the step, writes the checkpoint and stops.

use anyhow::{Context, Result};
use navone_planner::text::default_dir;
use navone_planner::train::trainer::{train, TrainConfig, INTERRUPTED};
use std::path::PathBuf;
use std::sync::atomic::Ordering;

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Training config (RON): each of configs/train/ is named after the checkpoint it
    /// makes; the shipped one's four stages are navone-tiny-route, -mixed, -more-data and
    /// navone-tiny.
    #[arg(long, default_value = "configs/train/navone-tiny-route.ron")]
    config: PathBuf,
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Run folder: checkpoints, optimiser state, summary.
    #[arg(long)]
    out: PathBuf,
    /// Continue from OUT/last.safetensors and OUT/optimiser.safetensors.
    #[arg(long)]
    resume: bool,
    /// Model config to train instead of the train config's `model` (the ablations).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Seed instead of the train config's `seed` (the ablations' repeats).
    #[arg(long)]
    seed: Option<u64>,
}

pub fn run(a: TrainArgs) -> Result<()> {
    ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let mut cfg = TrainConfig::load(&a.config)?;
    if let Some(model) = a.model {
        cfg.model = model;
    }
    if let Some(seed) = a.seed {
        cfg.seed = seed;
    }
    let summary = train(&cfg, &a.data, &a.out, a.resume, &default_dir())?;
    println!(
        "{} steps, last loss {:.4}, best val_seen SR {}, {:.1} samples/s; checkpoints in {}",
        summary.steps,
        summary.last_loss,
        summary
            .best_val_sr
            .map_or("-".to_string(), |v| format!("{v:.3}")),
        summary.samples_per_s,
        a.out.display()
    );
    Ok(())
}
