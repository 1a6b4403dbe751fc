//! `navone-mapper evaluate`: renders the first N houses of a split with `navone-sim render`
//! (the binary beside this one), maps each render, scores the map against the generated
//! one and writes a JSON report with a `summary` and a row per house. With `--depth
//! multiview` each house is mapped from both depth sources and the figures are printed side
//! by side, with the stereo depth's error against the rendered depth.

use super::build::{build_sequence, Overrides};
use anyhow::{bail, ensure, Context, Result};
use navone_mapper::depth::DepthSource;
use navone_mapper::output::write_scene;
use navone_mapper::score::{disagreement, score, MistakeAreas, Score};
use navone_runtime::atomic_file::{write_json, write_png};
use navone_runtime::progress::ProgressBar;
use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(clap::Args)]
pub struct EvaluateArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Split whose houses are mapped.
    #[arg(long, default_value = "val_unseen")]
    split: String,
    /// Number of houses (the split's first, by scene id).
    #[arg(long, default_value_t = 10)]
    n: usize,
    /// Depth source: the renders' depth (sensor), or from RGB alone (multiview offline, or
    /// live: frame by frame as the live mapper), which maps every house both ways, side by
    /// side.
    #[arg(long, value_enum, default_value = "sensor")]
    depth: DepthSource,
    /// With `--depth live`: plane-sweep stereo on key frames (`--stereo false`: the floor
    /// and the feet of what stands on it only).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    stereo: bool,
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
    /// Render width, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Render height, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Downward tilt of the rendering camera, degrees.
    #[arg(long, default_value_t = 30.0)]
    pitch: f64,
    /// Stop each render after this many frames.
    #[arg(long, default_value_t = 4000)]
    max_frames: usize,
}

/// One depth source's result on one house.
#[derive(Serialize)]
struct Mapped {
    #[serde(flatten)]
    score: Score,
    #[serde(flatten)]
    mistakes: MistakeAreas,
    map_seconds: f64,
    frames_per_second: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    median_abs_depth_error_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    key_frames: Option<usize>,
}

#[derive(Serialize)]
struct House {
    scene: String,
    frames: usize,
    /// The requested depth source's figures.
    #[serde(flatten)]
    result: Mapped,
    /// With `--depth multiview`: the sensor-depth figures for comparison.
    #[serde(skip_serializing_if = "Option::is_none")]
    sensor: Option<Mapped>,
}

#[derive(Serialize)]
struct Summary {
    houses: usize,
    free_iou: f64,
    semantic_accuracy: f64,
    coverage: f64,
    /// The largest shift off the truth of any house's map (rows or columns, cells).
    misalignment_cells_max: i64,
    frames_per_second: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    median_abs_depth_error_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sensor: Option<Box<Summary>>,
}

#[derive(Serialize)]
struct Report {
    split: String,
    depth: DepthSource,
    summary: Summary,
    houses: Vec<House>,
}

fn summarise<'a>(rows: impl Iterator<Item = (&'a Mapped, usize)> + Clone) -> Summary {
    let n = rows.clone().count().max(1) as f64;
    let mean = |f: &dyn Fn(&Mapped) -> f64| rows.clone().map(|(m, _)| f(m)).sum::<f64>() / n;
    let errors: Vec<f64> = rows
        .clone()
        .filter_map(|(m, _)| m.median_abs_depth_error_m)
        .collect();
    Summary {
        houses: rows.clone().count(),
        free_iou: mean(&|m| m.score.free_iou),
        semantic_accuracy: mean(&|m| m.score.semantic_accuracy),
        coverage: mean(&|m| m.score.coverage),
        misalignment_cells_max: rows
            .clone()
            .map(|(m, _)| {
                m.score
                    .alignment_cells
                    .map(i64::abs)
                    .into_iter()
                    .max()
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0),
        frames_per_second: rows.clone().map(|(_, f)| f).sum::<usize>() as f64
            / rows.map(|(m, _)| m.map_seconds).sum::<f64>().max(1e-9),
        median_abs_depth_error_m: (!errors.is_empty())
            .then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        sensor: None,
    }
}

fn map_house(
    seq: &Path,
    truth: &TopDownMap,
    a: &EvaluateArgs,
    depth: DepthSource,
    out_dir: &Path,
) -> Result<(Mapped, usize)> {
    // The map is built on the true map's grid so that cells compare one to one.
    let overrides = Overrides {
        anchor: Some((truth.meta.origin_x, truth.meta.origin_z)),
        output_resolution: Some(truth.meta.meters_per_pixel),
        ..Default::default()
    };
    let cfg = overrides.config(a.config.as_deref())?;
    let built = build_sequence(seq, cfg, false, true, (depth, a.stereo))?;
    write_scene(&built.snapshot.map, out_dir)?;
    // Beside the map: where it disagrees with the house.
    let diff = disagreement(&built.snapshot.map, truth);
    let name = out_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    let diff_path = out_dir.with_file_name(format!("{}_vs_house.png", name.unwrap_or_default()));
    write_png(&diff_path, &diff.image)
        .with_context(|| format!("writing {}", diff_path.display()))?;
    let mv = built.multiview.as_ref();
    Ok((
        Mapped {
            score: score(&built.snapshot.map, truth),
            mistakes: diff.areas,
            map_seconds: built.seconds,
            frames_per_second: built.frames as f64 / built.seconds.max(1e-9),
            median_abs_depth_error_m: mv.and_then(|m| m.median_abs_error_m),
            key_frames: mv.map(|m| m.key_frames),
        },
        built.frames,
    ))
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

/// Renders `scene` into `seq` with `navone-sim render` (or reuses a render made with the same
/// arguments); returns what the renderer printed.
fn render(data: &Path, scene: &str, seq: &Path, a: &EvaluateArgs) -> Result<String> {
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
        "--pitch",
        &a.pitch.to_string(),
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
        return Ok(format!("{scene}: reusing the render in {}", seq.display()));
    }
    if seq.exists() {
        std::fs::remove_dir_all(seq).with_context(|| format!("clearing {}", seq.display()))?;
    }
    // Captured, so that the renderer's own progress does not draw over this command's.
    let out = Command::new(&sim)
        .args(&args)
        .output()
        .with_context(|| format!("running {}", sim.display()))?;
    if !out.status.success() {
        bail!(
            "{} render of {scene} failed ({}): {}",
            sim.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    navone_runtime::atomic_file::write_atomic(&stamp, wanted.as_bytes())?;
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn print_header(both: bool, depth: DepthSource) {
    let rgb = if depth == DepthSource::Live {
        "live"
    } else {
        "multi"
    };
    if both {
        println!(
            "{:<12} {:>7} {:>17} {:>17} {:>17} {:>11}",
            "", "", "free IoU", "sem acc", "coverage", "depth err"
        );
        println!(
            "{:<12} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>11}",
            "house", "frames", "sensor", rgb, "sensor", rgb, "sensor", rgb, "median m"
        );
    } else {
        println!(
            "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9}",
            "house", "frames", "free IoU", "sem acc", "coverage", "frames/s"
        );
    }
}

/// Renders, maps and scores one house (both ways with multiview depth), printing its row
/// above `bar`.
fn evaluate_house(
    a: &EvaluateArgs,
    layout: &DatasetLayout,
    work: &Path,
    scene: &str,
    bar: &ProgressBar,
) -> Result<House> {
    let truth = TopDownMap::load(&layout.scene_dir(scene))?;
    let seq = work.join(scene).join("seq");
    bar.set_message(format!("{scene}: rendering"));
    let rendered = render(&a.data, scene, &seq, a)?;
    bar.suspend(|| tracing::info!("{rendered}"));
    let map_dir = work.join(scene).join("map");
    bar.set_message(format!("{scene}: mapping with sensor depth"));
    let (sensor, frames) = map_house(&seq, &truth, a, DepthSource::Sensor, &map_dir)?;
    if a.depth == DepthSource::Sensor {
        let s = &sensor.score;
        bar.suspend(|| {
            println!(
                "{scene:<12} {frames:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.1}",
                s.free_iou, s.semantic_accuracy, s.coverage, sensor.frames_per_second
            )
        });
        return Ok(House {
            scene: scene.to_string(),
            frames,
            result: sensor,
            sensor: None,
        });
    }
    let mv_dir = work.join(scene).join(match a.depth {
        DepthSource::Live => "map-live",
        _ => "map-multiview",
    });
    bar.set_message(format!("{scene}: mapping from RGB alone"));
    let (mv, _) = map_house(&seq, &truth, a, a.depth, &mv_dir)?;
    let (s, m) = (&sensor.score, &mv.score);
    bar.suspend(|| {
        println!(
            "{scene:<12} {frames:>7} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>11.3}",
            s.free_iou,
            m.free_iou,
            s.semantic_accuracy,
            m.semantic_accuracy,
            s.coverage,
            m.coverage,
            mv.median_abs_depth_error_m.unwrap_or(f64::NAN)
        )
    });
    Ok(House {
        scene: scene.to_string(),
        frames,
        result: mv,
        sensor: Some(sensor),
    })
}

/// The summary over the houses, printed as the table's last row.
fn summary_row(houses: &[House], both: bool) -> Summary {
    let mut summary = summarise(houses.iter().map(|h| (&h.result, h.frames)));
    if !both {
        println!(
            "{:<12} {:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.1}",
            "mean",
            "",
            summary.free_iou,
            summary.semantic_accuracy,
            summary.coverage,
            summary.frames_per_second
        );
        return summary;
    }
    let sensor = summarise(
        houses
            .iter()
            .filter_map(|h| h.sensor.as_ref().map(|s| (s, h.frames))),
    );
    println!(
        "{:<12} {:>7} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>11.3}",
        "mean",
        "",
        sensor.free_iou,
        summary.free_iou,
        sensor.semantic_accuracy,
        summary.semantic_accuracy,
        sensor.coverage,
        summary.coverage,
        summary.median_abs_depth_error_m.unwrap_or(f64::NAN)
    );
    summary.sensor = Some(Box::new(sensor));
    summary
}

pub fn run(a: EvaluateArgs) -> Result<()> {
    let layout = DatasetLayout::new(&a.data);
    let scenes = scenes_of(&layout, &a.split, a.n)?;
    let work = a
        .work
        .clone()
        .unwrap_or_else(|| a.out.parent().unwrap_or(Path::new(".")).join("mapper-eval"));
    let both = a.depth != DepthSource::Sensor;
    print_header(both, a.depth);
    let bar = navone_runtime::progress::bar(scenes.len() as u64, "houses");
    let houses = scenes
        .iter()
        .map(|scene| {
            let house = evaluate_house(&a, &layout, &work, scene, &bar);
            bar.inc(1);
            house
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    let report = Report {
        split: a.split.clone(),
        depth: a.depth,
        summary: summary_row(&houses, both),
        houses,
    };
    write_json(&a.out, &report).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!("report -> {}", a.out.display());
    Ok(())
}
