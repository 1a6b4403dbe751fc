//! `navone-planner init`: a freshly initialised (untrained) checkpoint for a model config.

use anyhow::Result;
use candle_core::Device;
use navone_planner::model::{checkpoint, ModelConfig};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct InitArgs {
    /// Model config (configs/model/*.ron).
    #[arg(long)]
    model: PathBuf,
    /// Where the checkpoint goes (.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// The weights' seed: the same seed gives the same checkpoint.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(a: InitArgs) -> Result<()> {
    let config = ModelConfig::load(&a.model)?;
    let m = checkpoint::init(&config, a.seed, &Device::Cpu)?;
    checkpoint::save(&m.vars, &config, &a.out)?;
    println!(
        "untrained {} checkpoint written to {}",
        a.model.display(),
        a.out.display()
    );
    Ok(())
}
