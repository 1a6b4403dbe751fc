//! `navone-sim generate`: houses (scene folders) and train / val_seen / val_unseen episodes,
//! then the dataset's Table 1.

use anyhow::Result;
use navone_runtime::DatasetLayout;
use navone_sim::instruction::styles::StyleMix;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct GenerateArgs {
    /// Output folder (created; existing files are replaced).
    #[arg(long)]
    out: PathBuf,
    /// Seed of every random draw (the same seed gives byte-identical files).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scales the paper's house and episode counts (1.0: 61 + 11 houses, 6196 / 439 /
    /// 1003 episodes).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Instruction styles: `mixed` (full routes, goal requests, partial routes, landmarks,
    /// casual; shares in the README: the shipped checkpoint's training data) or `route`
    /// (R2R's full route descriptions only).
    #[arg(long, value_enum, default_value_t = StyleMix::Mixed)]
    styles: StyleMix,
}

pub fn run(a: GenerateArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let m = navone_sim::dataset::generate(&a.out, a.seed, a.scale, a.styles)?;
    tracing::info!(
        houses = m.counts.train_houses + m.counts.unseen_houses,
        seconds = format!("{:.1}", started.elapsed().as_secs_f64()),
        "dataset written to {}",
        a.out.display()
    );
    super::stats::print(&DatasetLayout::new(&a.out))
}
