//! `navone-planner eval`: a planner on every episode of a split, SR / SPL / TL / NE per cost
//! model, and with `--noise` the network on noisy maps (the paper's Table 5 rows).

use anyhow::{bail, Context, Result};
use navone_planner::eval::{evaluate, scenes_table, styles_table, table, Report};
use navone_planner::{CostModel, PlannerKind};
use navone_runtime::atomic_file::write_json;
use navone_runtime::cli::numbers;
use navone_runtime::DatasetLayout;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Split whose episodes are planned.
    #[arg(long, default_value = "val_unseen")]
    split: String,
    /// The planner to evaluate.
    #[arg(long, value_enum)]
    planner: PlannerKind,
    /// Cost models of the extractor, each run and reported (comma-separated).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "paper,geometric"
    )]
    cost: Vec<CostModel>,
    /// Only the first N episodes.
    #[arg(long)]
    limit: Option<usize>,
    /// Seed of the blind planner's draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Combined noise levels for extra navone rows (paper Table 5), e.g. 0.05,0.1,0.2,0.3.
    #[arg(long, value_name = "LEVELS", value_delimiter = ',', value_parser = noise_level)]
    noise: Vec<f64>,
    /// Plan on these scene folders instead of the dataset's: a path in which `{scene}`
    /// stands for the house's id, e.g. a batch's `out/batch/explore_{scene}/map` (the maps
    /// the robot built).
    #[arg(long, value_parser = scene_template)]
    maps: Option<String>,
    /// NavOne checkpoint (for --planner navone).
    #[arg(long, default_value = "models/navone-tiny.safetensors")]
    checkpoint: PathBuf,
    /// Write the first run's summary and episodes, and the other runs' summaries (JSON).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// A path that names each house's folder through `{scene}`.
fn scene_template(text: &str) -> Result<String, String> {
    if text.contains("{scene}") {
        Ok(text.to_owned())
    } else {
        Err(format!(
            "{text:?} has no {{scene}}; expected a path such as out/batch/explore_{{scene}}/map"
        ))
    }
}

/// One noise level: a number in [0, 1].
fn noise_level(text: &str) -> Result<f64, String> {
    let [p] = numbers::<f64, 1>(text)?;
    match (0.0..=1.0).contains(&p) {
        true => Ok(p),
        false => Err(format!("level {p} is outside [0, 1]")),
    }
}

pub fn run(a: EvalArgs) -> Result<()> {
    let layout = DatasetLayout::new(&a.data);
    let levels = a.noise;
    if !levels.is_empty() && a.planner != PlannerKind::Navone {
        bail!("--noise applies to --planner navone (it corrupts the network's input map)");
    }
    let mut planner = a.planner.load(&a.checkpoint, Some(&layout), a.seed)?;
    let mut runs = Vec::new();
    for &model in &a.cost {
        runs.push(evaluate(
            planner.as_mut(),
            &layout,
            a.maps.as_deref(),
            &a.split,
            model,
            a.limit,
            true,
        )?);
    }
    // Table 5 rows: the same network with combined noise on its input map.
    if !levels.is_empty() {
        let mut noisy = PlannerKind::navone(&a.checkpoint)?;
        for &p in &levels {
            noisy.noise = p;
            let mut run = evaluate(
                &mut noisy,
                &layout,
                a.maps.as_deref(),
                &a.split,
                a.cost[0],
                a.limit,
                true,
            )?;
            run.summary.planner = format!("navone+{p}");
            runs.push(run);
        }
    }
    print!(
        "{}",
        table(&runs.iter().map(|r| &r.summary).collect::<Vec<_>>())
    );
    print!("{}", styles_table(&runs[0].summary));
    print!("{}", scenes_table(&runs[0].summary));
    if let Some(out) = &a.out {
        let report = Report {
            summary: &runs[0].summary,
            episodes: &runs[0].episodes,
            other_runs: &runs[1..],
        };
        write_json(out, &report).with_context(|| format!("cannot write {}", out.display()))?;
        println!("report written to {}", out.display());
    }
    Ok(())
}
