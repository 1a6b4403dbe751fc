//! `navone-sim stats`: the paper's Table 1 for a dataset.

use anyhow::Result;
use navone_runtime::DatasetLayout;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct StatsArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
}

pub fn run(a: StatsArgs) -> Result<()> {
    print(&DatasetLayout::new(&a.data))
}

/// Prints the table of the dataset at `layout`.
pub fn print(layout: &DatasetLayout) -> Result<()> {
    let stats = navone_sim::stats::split_stats(layout)?;
    print!("{}", navone_sim::stats::table(&stats));
    Ok(())
}
