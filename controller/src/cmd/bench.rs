//! `navone-controller bench`: the control step's time (median, p99) with the configured
//! samples.

use anyhow::Result;
use navone_controller::ControllerConfig;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Controller settings (RON).
    #[arg(long, default_value = "configs/controller.ron")]
    config: PathBuf,
    /// Control steps to time.
    #[arg(long, default_value_t = 2000)]
    steps: usize,
}

pub fn run(a: BenchArgs) -> Result<()> {
    let cfg = ControllerConfig::load(&a.config)?;
    print!("{}", navone_controller::follow::bench(cfg, a.steps));
    Ok(())
}
