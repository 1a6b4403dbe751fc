//! `navone-planner plan`: NavOne on a scene folder from a start pose; the plan as JSON and,
//! with `--png`, the paper's Figure 5 panels.

use anyhow::{Context, Result};
use navone_planner::{CostModel, PlannerKind};
use navone_runtime::atomic_file::{write_json, write_png};
use navone_runtime::cli::numbers;
use navone_runtime::{Pose, TopDownMap};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Scene folder (rgb.png, sem.png, occ.png, map.ron).
    #[arg(long)]
    scene: PathBuf,
    /// The instruction, in plain language.
    #[arg(long)]
    instruction: String,
    /// Start as X,Z,YAW (metres, metres, radians about +Y).
    #[arg(long, value_name = "X,Z,YAW", allow_hyphen_values = true, value_parser = numbers::<f64, 3>)]
    start: [f64; 3],
    /// NavOne checkpoint.
    #[arg(long, default_value = "models/navone-tiny.safetensors")]
    checkpoint: PathBuf,
    /// Cost model of the extractor.
    #[arg(long, value_enum, default_value_t = CostModel::Paper)]
    cost: CostModel,
    /// Where the plan goes (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Also draw the map with the path, the goal probability and the path probability.
    #[arg(long)]
    png: Option<PathBuf>,
}

pub fn run(a: PlanArgs) -> Result<()> {
    let [x, z, yaw] = a.start;
    let map = TopDownMap::load(&a.scene)?;
    let pose = Pose::from_yaw(x, map.meta.floor_y, z, yaw);
    let mut planner = PlannerKind::navone(&a.checkpoint)?;
    let plan = planner.plan_map(&map, &pose, &a.instruction, a.cost)?;
    let report = serde_json::json!({
        "instruction": a.instruction,
        "start": [x, z, yaw],
        "goal": plan.goal,
        "waypoints": plan.waypoints,
        "extraction": plan.extraction,
        "times_ms": planner.last_times,
    });
    write_json(&a.out, &report).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!(
        "{} waypoints to goal ({:.2}, {:.2}) in {:.1} ms -> {}",
        plan.waypoints.len(),
        plan.goal[0],
        plan.goal[2],
        planner.last_times.total_ms(),
        a.out.display()
    );
    if let Some(png) = &a.png {
        let img = navone_planner::figure::plan_figure(&map, &plan);
        write_png(png, &img).with_context(|| format!("cannot write {}", png.display()))?;
    }
    Ok(())
}
