//! `navone-supervisor CONFIG.ron [--instruction TEXT] [--report FILE]`: launches the nodes a
//! launch config names, runs the mission and prints its result.

use anyhow::{Context, Result};
use clap::Parser;
use navone_runtime::atomic_file::write_json;
use navone_supervisor::config::LaunchConfig;
use navone_supervisor::mission;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "navone-supervisor",
    version,
    about = "Launches and watches the NavOne nodes and runs one mission"
)]
struct Cli {
    /// Launch config (configs/sim.ron, configs/replay.ron, configs/robot.ron).
    config: PathBuf,
    /// Instruction; overrides the config's and the episode's.
    #[arg(long)]
    instruction: Option<String>,
    /// Also write the run report here (it always goes to the config's `out` folder).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Output folder; overrides the config's `out`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Namespace; overrides the config's (two loops on one machine need two).
    #[arg(long)]
    namespace: Option<String>,
}

fn main() -> Result<()> {
    navone_runtime::logging::init();
    let cli = Cli::parse();
    let mut cfg = LaunchConfig::load(&cli.config)?;
    if let Some(out) = cli.out {
        cfg.out = out;
    }
    if let Some(ns) = cli.namespace {
        navone_runtime::ipc::Names::new(&ns)?;
        cfg.namespace = ns;
    }
    let outcome = mission::run(&cli.config, cfg, cli.instruction)?;
    if let Some(path) = &cli.report {
        write_json(path, &outcome.report)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let r = &outcome.report;
    println!(
        "mission {}: {} ({:.1} s, {:.1} m driven, {} plans, {} replans, {} restarts, {} pose samples in collision); report {}",
        r.result,
        r.reason,
        r.duration_s,
        r.driven_length_m,
        r.plans.len(),
        r.replans.len(),
        r.restarts.len(),
        r.collision_samples,
        outcome.report_path.display()
    );
    if r.result != "reached" {
        std::process::exit(1);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
