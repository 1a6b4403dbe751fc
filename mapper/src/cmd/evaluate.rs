//! `navone-mapper evaluate`: renders the first N houses of a split with `navone-sim render`
//! (the binary beside this one), maps each render, scores the map against the generated
//! one and writes a JSON report with a `summary` and a row per house.

use super::build::{build_sequence, Overrides};
use anyhow::{bail, ensure, Context, Result};
use navone_mapper::output::write_scene;
use navone_mapper::score::{score, Score};
use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where depth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthSource {
    /// The frames' own (rendered) depth.
    Sensor,
}

#[derive(clap::Args)]
pub struct EvaluateArgs {
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "val_unseen")]
    split: String,
    /// Number of houses (the split's first, by scene id).
    #[arg(long, default_value_t = 10)]
    n: usize,
    #[arg(long, value_enum, default_value = "sensor")]
    depth: DepthSource,
    /// The JSON report.
    #[arg(long)]
    out: PathBuf,
    /// Folder for the renders and maps (kept; a house rendered with the same settings is
    /// reused). Default: `mapper-eval` beside the report.
    #[arg(long)]
    work: Option<PathBuf>,
    /// Mapper settings (RON).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    #[arg(long, default_value_t = 4000)]
    max_frames: usize,
}

#[derive(Serialize)]
struct House {
    scene: String,
    frames: usize,
    #[serde(flatten)]
    score: Score,
    map_seconds: f64,
    frames_per_second: f64,
}

#[derive(Serialize)]
struct Summary {
    houses: usize,
    free_iou: f64,
    semantic_accuracy: f64,
    coverage: f64,
    frames_per_second: f64,
}

#[derive(Serialize)]
struct Report {
    split: String,
    depth: DepthSource,
    summary: Summary,
    houses: Vec<House>,
}

fn scenes_of(layout: &DatasetLayout, split: &str, n: usize) -> Result<Vec<String>> {
    let file = EpisodeFile::read(&layout.episodes_file(split))?;
    let mut ids: Vec<String> = file.episodes.into_iter().map(|e| e.scene_id).collect();
    ids.sort();
    ids.dedup();
    ensure!(
        ids.len() >= n,
        "--n {n}: split {split} of {} has only {} houses",
        layout.root().display(),
        ids.len()
    );
    ids.truncate(n);
    Ok(ids)
}

fn render(data: &Path, scene: &str, seq: &Path, a: &EvaluateArgs) -> Result<()> {
    let sim = std::env::current_exe()?.with_file_name("navone-sim");
    ensure!(
        sim.is_file(),
        "{} not found (build the workspace: cargo build --release --workspace)",
        sim.display()
    );
    let args: Vec<String> = [
        "render",
        "--data",
        &data.display().to_string(),
        "--scene",
        scene,
        "--out",
        &seq.display().to_string(),
        "--width",
        &a.width.to_string(),
        "--height",
        &a.height.to_string(),
        "--max-frames",
        &a.max_frames.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let stamp = seq.join("render-args.txt");
    let wanted = args.join(" ");
    if std::fs::read_to_string(&stamp).is_ok_and(|s| s == wanted)
        && seq.join("render.json").is_file()
    {
        tracing::info!("{scene}: reusing the render in {}", seq.display());
        return Ok(());
    }
    if seq.exists() {
        std::fs::remove_dir_all(seq).with_context(|| format!("clearing {}", seq.display()))?;
    }
    let status = Command::new(&sim)
        .args(&args)
        .status()
        .with_context(|| format!("running {}", sim.display()))?;
    if !status.success() {
        bail!("{} render of {scene} failed ({status})", sim.display());
    }
    navone_runtime::atomic_file::write_atomic(&stamp, wanted.as_bytes())?;
    Ok(())
}

pub fn run(a: EvaluateArgs) -> Result<()> {
    let layout = DatasetLayout::new(&a.data);
    let scenes = scenes_of(&layout, &a.split, a.n)?;
    let work = a
        .work
        .clone()
        .unwrap_or_else(|| a.out.parent().unwrap_or(Path::new(".")).join("mapper-eval"));
    let mut houses = Vec::new();
    println!(
        "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9}",
        "house", "frames", "free IoU", "sem acc", "coverage", "frames/s"
    );
    for scene in &scenes {
        let scene_dir = layout.scene_dir(scene);
        let truth = TopDownMap::load(&scene_dir)?;
        let seq = work.join(scene).join("seq");
        render(&a.data, scene, &seq, &a)?;
        // The map is built on the true map's grid so that cells compare one to one.
        let overrides = Overrides {
            anchor: Some((truth.meta.origin_x, truth.meta.origin_z)),
            output_resolution: Some(truth.meta.meters_per_pixel),
            ..Default::default()
        };
        let cfg = overrides.config(a.config.as_deref())?;
        let built = build_sequence(&seq, cfg, false, true)?;
        write_scene(&built.snapshot.projection, &work.join(scene).join("map"))?;
        let s = score(&built.snapshot.projection, &truth);
        let fps = built.frames as f64 / built.seconds.max(1e-9);
        println!(
            "{scene:<12} {:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.1}",
            built.frames, s.free_iou, s.semantic_accuracy, s.coverage, fps
        );
        houses.push(House {
            scene: scene.clone(),
            frames: built.frames,
            score: s,
            map_seconds: built.seconds,
            frames_per_second: fps,
        });
    }
    let mean = |f: &dyn Fn(&House) -> f64| houses.iter().map(f).sum::<f64>() / houses.len() as f64;
    let summary = Summary {
        houses: houses.len(),
        free_iou: mean(&|h| h.score.free_iou),
        semantic_accuracy: mean(&|h| h.score.semantic_accuracy),
        coverage: mean(&|h| h.score.coverage),
        frames_per_second: houses.iter().map(|h| h.frames).sum::<usize>() as f64
            / houses.iter().map(|h| h.map_seconds).sum::<f64>().max(1e-9),
    };
    println!(
        "{:<12} {:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.1}",
        "mean",
        "",
        summary.free_iou,
        summary.semantic_accuracy,
        summary.coverage,
        summary.frames_per_second
    );
    let report = Report {
        split: a.split.clone(),
        depth: a.depth,
        summary,
        houses,
    };
    navone_runtime::atomic_file::write_atomic(&a.out, &serde_json::to_vec_pretty(&report)?)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    println!("report -> {}", a.out.display());
    Ok(())
}
