//! `navone-controller`: drive a simulated robot along episodes' reference paths with the DWA
//! controller, and benchmark its control step.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use navone_controller::follow::{draw, drive_episodes};
use navone_controller::ControllerConfig;
use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;

mod serve;

#[derive(Parser)]
#[command(
    name = "navone-controller",
    version,
    about = "DWA local controller for NavOne"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Drive a kinematic unicycle along each episode's reference path and report.
    Follow {
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "val_unseen")]
        split: String,
        /// Only the first N episodes.
        #[arg(long)]
        n: Option<usize>,
        #[arg(long, default_value = "configs/controller.ron")]
        config: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        /// Draw the first episode's map, plan and driven trajectory.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Run as a node of the loop: pose, plan and map in; velocity commands and status out.
    Serve {
        #[arg(long, default_value = "configs/controller.ron")]
        config: PathBuf,
    },
    /// Time the control step (median, p99) with the configured samples.
    Bench {
        #[arg(long, default_value = "configs/controller.ron")]
        config: PathBuf,
        #[arg(long, default_value_t = 2000)]
        steps: usize,
    },
}

#[derive(Serialize)]
struct Summary {
    episodes: usize,
    success_rate: f64,
    /// Episodes with at least one control step in collision.
    collisions: usize,
    median_time_ratio: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<()> {
    navone_runtime::logging::init();
    match Cli::parse().command {
        Command::Follow {
            data,
            split,
            n,
            config,
            out,
            png,
        } => {
            let cfg = ControllerConfig::load(&config)?;
            let layout = DatasetLayout::new(&data);
            let file = EpisodeFile::read(&layout.episodes_file(&split))?;
            let eps: Vec<_> = file.episodes.iter().take(n.unwrap_or(usize::MAX)).collect();
            let mut maps: HashMap<String, TopDownMap> = HashMap::new();
            for e in &eps {
                if !maps.contains_key(&e.scene_id) {
                    maps.insert(
                        e.scene_id.clone(),
                        TopDownMap::load(&layout.scene_dir(&e.scene_id))?,
                    );
                }
            }
            let bar = ProgressBar::new(eps.len() as u64).with_style(
                ProgressStyle::with_template(
                    "following [{bar:40}] {pos}/{len} episodes, ETA {eta}",
                )?
                .progress_chars("=> "),
            );
            let runs = drive_episodes(cfg, eps.iter().map(|e| (*e, &maps[&e.scene_id])), |_| {
                bar.inc(1)
            });
            bar.finish_and_clear();
            let ok = runs.iter().filter(|r| r.drive.reached).count();
            let summary = Summary {
                episodes: runs.len(),
                success_rate: ok as f64 / runs.len().max(1) as f64,
                collisions: runs.iter().filter(|r| r.drive.collision_steps > 0).count(),
                median_time_ratio: median(
                    runs.iter()
                        .filter(|r| r.drive.reached)
                        .map(|r| r.drive.time_ratio)
                        .collect(),
                ),
            };
            println!(
                "{} episodes: {:.1} % reached, {} with collisions, median time {:.2}× (plan length / v_max)",
                summary.episodes,
                100.0 * summary.success_rate,
                summary.collisions,
                summary.median_time_ratio
            );
            for r in runs.iter().filter(|r| !r.drive.reached) {
                println!(
                    "  episode {} ({}): {:?}, {:.2} m from the goal",
                    r.episode_id, r.scene_id, r.drive.status, r.drive.final_goal_distance
                );
            }
            if let Some(out) = out {
                let report = serde_json::json!({ "summary": summary, "episodes": runs });
                navone_runtime::atomic_file::write_atomic(
                    &out,
                    &serde_json::to_vec_pretty(&report)?,
                )
                .with_context(|| format!("cannot write {}", out.display()))?;
            }
            if let (Some(png), Some(first)) = (png, runs.first()) {
                let ep = eps[0];
                let img = draw(
                    &maps[&ep.scene_id],
                    &ep.reference_path,
                    &first.drive.trajectory,
                );
                img.save(&png)
                    .with_context(|| format!("cannot write {}", png.display()))?;
            }
        }
        Command::Serve { config } => serve::serve(&config)?,
        Command::Bench { config, steps } => {
            let cfg = ControllerConfig::load(&config)?;
            print!("{}", navone_controller::follow::bench(cfg, steps));
        }
    }
    Ok(())
}
