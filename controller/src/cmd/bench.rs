//! `navone-controller bench`: the control step's time (median, p99) with the configured
//! samples.

use anyhow::Result;

#[derive(clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    settings: super::ConfigArgs,
    /// Control steps to time.
    #[arg(long, default_value_t = 2000)]
    steps: usize,
}

pub fn run(a: BenchArgs) -> Result<()> {
    let cfg = a.settings.load()?;
    print!("{}", navone_controller::follow::bench(cfg, a.steps));
    Ok(())
}
