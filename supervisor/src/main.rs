//! `navone-supervisor CONFIG.ron [--instruction TEXT] [--scene DIR] [--report FILE]`: launches the nodes a
//! launch config names, runs the mission and prints its result; with `--episodes
//! SPLIT[:FIRST-LAST]` it runs it on each of those episodes and scores the driven paths
//! (closed-loop evaluation); `navone-supervisor recover
//! BAG` rewrites a recording cut off by a crash. Exit codes:
//! [`navone_runtime::exit`] (0 reached, 1 failed, 2 aborted, 3 namespace in use, 78 bad
//! configuration).

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use navone_runtime::atomic_file::write_json;
use navone_runtime::exit;
use navone_supervisor::config::LaunchConfig;
use navone_supervisor::lock::LockError;
use navone_supervisor::mission::{self, Outcome};
use navone_supervisor::record;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "navone-supervisor",
    version,
    about = "Launches and watches the NavOne nodes and runs one mission",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Launch config (configs/sim.ron, configs/replay.ron, configs/robot.ron).
    #[arg(required = true)]
    config: Option<PathBuf>,
    /// Instruction; overrides the config's and the episode's.
    #[arg(long)]
    instruction: Option<String>,
    /// Also write the run report here (it always goes to the config's `out` folder).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Output folder; overrides the config's `out`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A prior map (a scene folder): `{scene}` in the config's node strings; overrides the
    /// config's `scene`.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Namespace; overrides the config's (two loops on one machine need two).
    #[arg(long)]
    namespace: Option<String>,
    /// Closed-loop evaluation: run the mission on each of these episodes of the config's
    /// dataset (`val_unseen` or `val_unseen:0-19`) and score the driven paths.
    #[arg(long, conflicts_with = "instruction")]
    episodes: Option<navone_supervisor::batch::Selection>,
}

#[derive(Subcommand)]
enum Command {
    /// Rewrite a recording that a crash cut off, with its index (everything up to the cut).
    Recover {
        /// The bag folder (its `.mcap` file and `metadata.yaml` are rewritten) or an `.mcap`
        /// file; each is replaced atomically.
        file: PathBuf,
    },
    /// Run a config's mission N times with faults at random moments and print the table.
    Chaos(navone_supervisor::chaos::ChaosArgs),
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    let cli = Cli::parse();
    match &cli.command {
        Some(Command::Recover { file }) => return exit::code(recover(file)),
        Some(Command::Chaos(args)) => {
            return exit::code(navone_supervisor::chaos::run(args).map(|t| print!("{t}")))
        }
        None => {}
    }
    if let Some(sel) = &cli.episodes {
        return exit::code(batch(&cli, sel));
    }
    match run(&cli) {
        Ok(outcome) => ExitCode::from(result_code(&outcome)),
        Err(e) if e.chain().any(|c| c.is::<LockError>()) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit::REFUSED)
        }
        Err(e) => exit::code(Err(e)),
    }
}

fn recover(file: &std::path::Path) -> Result<()> {
    let r = record::recover(file)?;
    println!(
        "{}: {} messages kept, index written",
        file.display(),
        r.messages
    );
    Ok(())
}

fn result_code(o: &Outcome) -> u8 {
    match o.report.result {
        "reached" | "explored" | "served" => exit::DONE,
        "failed" => exit::FAILED,
        _ if o.config_problem => exit::CONFIG,
        _ => exit::ABORTED,
    }
}

/// `--episodes`: every selected episode's mission, the batch report and its summary line.
fn batch(cli: &Cli, sel: &navone_supervisor::batch::Selection) -> Result<()> {
    let path = cli.config.as_ref().expect("clap requires the config");
    let cfg = config(cli)?;
    let out = cli
        .report
        .clone()
        .unwrap_or_else(|| cfg.out.join("batch.json"));
    let report = navone_supervisor::batch::run(path, &cfg, sel, &out)?;
    for h in &report.houses {
        println!(
            "house {}: {} ({}), {} of the reachable free area seen, built map free IoU {}",
            h.scene_id,
            h.result,
            h.reason,
            percent(h.exploration.as_ref().and_then(|e| e.coverage)),
            h.map
                .as_ref()
                .map_or("–".into(), |m| format!("{:.3}", m.free_iou))
        );
    }
    let s = &report.summary;
    println!(
        "closed loop on {} ({} episodes): SR {:.1}, SPL {:.1}, NE {:.2} m, TL {:.2} m, {} aborted, {:.1} s per episode, first plan {:.1} ms (p50; max {:.1}); report {}",
        report.split,
        s.metrics.episodes,
        100.0 * s.metrics.sr,
        100.0 * s.metrics.spl,
        s.metrics.ne,
        s.metrics.tl,
        s.aborted,
        s.mean_duration_s,
        s.first_plan_ms.p50,
        s.first_plan_ms.max,
        out.display()
    );
    Ok(())
}

/// A share as a percentage, or "–" where there is none.
fn percent(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{:.1} %", 100.0 * v))
}

/// The launch config with the command line's overrides.
fn config(cli: &Cli) -> Result<LaunchConfig> {
    let path = cli.config.as_ref().expect("clap requires the config");
    let mut cfg = LaunchConfig::load(path).map_err(exit::misconfigured)?;
    if let Some(out) = &cli.out {
        cfg.out = out.clone();
    }
    if let Some(scene) = &cli.scene {
        cfg.scene = Some(scene.clone());
    }
    if let Some(ns) = &cli.namespace {
        navone_ipc::Names::new(ns).map_err(exit::misconfigured)?;
        cfg.namespace = ns.clone();
    }
    Ok(cfg)
}

fn run(cli: &Cli) -> Result<Outcome> {
    let path = cli.config.as_ref().expect("clap requires the config");
    let cfg = config(cli)?;
    let outcome = if cfg.phases.is_empty() {
        mission::run(path, cfg, cli.instruction.clone())?
    } else {
        navone_supervisor::phases::run(path, &cfg, cli.instruction.clone())?
    };
    if let Some(path) = &cli.report {
        write_json(path, &outcome.report)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let r = &outcome.report;
    for p in &r.phases {
        println!(
            "phase {}: {} ({:.1} s, {:.1} m driven): {}",
            p.name, p.result, p.duration_s, p.driven_length_m, p.reason
        );
    }
    if let Some(e) = &r.exploration {
        println!(
            "explored: {} plans to frontiers, {:.1} m in {:.1} s, {} of the reachable free area seen",
            e.targets,
            e.path_length_m,
            e.duration_s,
            percent(e.coverage)
        );
    }
    if let Some(m) = &r.map {
        println!(
            "built map: free IoU {:.3}, semantic accuracy {:.3}, coverage {:.3}, {:?} cells off ({})",
            m.free_iou, m.semantic_accuracy, m.coverage, m.alignment_cells, m.path
        );
        let a = &m.mistakes;
        println!(
            "the house's floor {:.1} m² unseen, {:.1} m² marked an obstacle; {:.1} m² marked free that is not ({})",
            a.free_unseen_m2, a.free_as_obstacle_m2, a.obstacle_as_free_m2, m.disagreement
        );
    }
    println!(
        "mission {}: {} ({:.1} s, {:.1} m driven, {} plans, {} replans, {} restarts, {} pose samples in collision); report {}",
        r.result,
        r.reason,
        r.duration_s,
        r.driven_length_m,
        r.plans.len(),
        r.replans.len(),
        r.restarts,
        r.collision_samples,
        outcome.report_path.display()
    );
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
