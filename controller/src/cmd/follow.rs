//! `navone-controller follow`: drive a kinematic unicycle along each episode's reference
//! path with the DWA controller and report how many reached their goal.

use anyhow::{Context, Result};
use navone_controller::follow::{draw, drive_episodes, EpisodeDrive};
use navone_runtime::atomic_file::{write_json, write_png};
use navone_runtime::{DatasetLayout, Episode, EpisodeFile, TopDownMap};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct FollowArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Split whose episodes are driven.
    #[arg(long, default_value = "val_unseen")]
    split: String,
    /// Only the first N episodes.
    #[arg(long)]
    n: Option<usize>,
    #[command(flatten)]
    settings: super::ConfigArgs,
    /// Write the summary and every episode's drive here (JSON).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw the first episode's map, plan and driven trajectory.
    #[arg(long)]
    png: Option<PathBuf>,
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

impl Summary {
    fn of(runs: &[EpisodeDrive]) -> Self {
        let ok = runs.iter().filter(|r| r.drive.reached).count();
        Self {
            episodes: runs.len(),
            success_rate: ok as f64 / runs.len().max(1) as f64,
            collisions: runs.iter().filter(|r| r.drive.collision_steps > 0).count(),
            median_time_ratio: median(
                runs.iter()
                    .filter(|r| r.drive.reached)
                    .map(|r| r.drive.time_ratio)
                    .collect(),
            ),
        }
    }
}

pub fn run(a: FollowArgs) -> Result<()> {
    let cfg = a.settings.load()?;
    let layout = DatasetLayout::new(&a.data);
    let file = EpisodeFile::read(&layout.episodes_file(&a.split))?;
    let eps: Vec<&Episode> = file
        .episodes
        .iter()
        .take(a.n.unwrap_or(usize::MAX))
        .collect();
    let mut maps: HashMap<String, TopDownMap> = HashMap::new();
    for e in &eps {
        if !maps.contains_key(&e.scene_id) {
            let map = TopDownMap::load(&layout.scene_dir(&e.scene_id))?;
            maps.insert(e.scene_id.clone(), map);
        }
    }
    let bar = navone_runtime::progress::bar(eps.len() as u64, "episodes");
    bar.set_message("following");
    let runs = drive_episodes(cfg, eps.iter().map(|e| (*e, &maps[&e.scene_id])), |_| {
        bar.inc(1)
    });
    bar.finish_and_clear();
    let summary = Summary::of(&runs);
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
    if let Some(out) = &a.out {
        let report = serde_json::json!({ "summary": summary, "episodes": runs });
        write_json(out, &report).with_context(|| format!("cannot write {}", out.display()))?;
    }
    if let (Some(png), Some(first)) = (&a.png, runs.first()) {
        let ep = eps[0];
        let img = draw(
            &maps[&ep.scene_id],
            &ep.reference_path,
            &first.drive.trajectory,
        );
        write_png(png, &img).with_context(|| format!("cannot write {}", png.display()))?;
    }
    Ok(())
}
