//! `navone-planner`: extract a path from probability maps, evaluate planners on a dataset,
//! benchmark the extractor.

mod analyze;
mod model_bench;
mod serve;

use anyhow::{bail, Context, Result};
use candle_core::Device;
use clap::{Parser, Subcommand, ValueEnum};
use navone_planner::baselines::{Blind, Oracle};
use navone_planner::eval::{evaluate, table, Report};
use navone_planner::infer::NavOnePlanner;
use navone_planner::model::{checkpoint, ModelConfig};
use navone_planner::prob_map::ProbMap;
use navone_planner::text::{default_dir, TextEncoder};
use navone_planner::{CostModel, Extractor, Grid, Planner};
use navone_runtime::{DatasetLayout, Pose, TopDownMap};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "navone-planner",
    version,
    about = "NavOne planning: path extraction, evaluation, benchmarks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum CostArg {
    Paper,
    Geometric,
    Both,
}

impl CostArg {
    fn models(self) -> Vec<CostModel> {
        match self {
            CostArg::Paper => vec![CostModel::Paper],
            CostArg::Geometric => vec![CostModel::Geometric],
            CostArg::Both => vec![CostModel::Paper, CostModel::Geometric],
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum PlannerArg {
    Oracle,
    Blind,
    Navone,
}

#[derive(Subcommand)]
enum Command {
    /// Extract a path from a path and a goal probability map (16-bit PNGs) on an occupancy map.
    Extract {
        #[arg(long)]
        path_prob: PathBuf,
        #[arg(long)]
        goal_prob: PathBuf,
        /// 8-bit occupancy PNG: 255 free, 0 obstacle.
        #[arg(long)]
        occ: PathBuf,
        /// Start cell as ROW,COL.
        #[arg(long)]
        start: String,
        #[arg(long, value_enum, default_value_t = CostArg::Paper)]
        cost: CostArg,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a planner on every episode of a split and print SR / SPL / TL / NE.
    Eval {
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "val_unseen")]
        split: String,
        #[arg(long, value_enum)]
        planner: PlannerArg,
        /// Cost model of the extractor; `both` runs each and reports both.
        #[arg(long, value_enum, default_value_t = CostArg::Both)]
        cost: CostArg,
        /// Only the first N episodes.
        #[arg(long)]
        limit: Option<usize>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Combined noise levels for extra navone rows (paper Table 5), e.g. 0.05,0.1,0.2,0.3.
        #[arg(long)]
        noise: Option<String>,
        /// NavOne checkpoint (for --planner navone).
        #[arg(long, default_value = "models/navone-tiny.safetensors")]
        checkpoint: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Train NavOne on a dataset (configs/train/*.ron).
    Train {
        #[arg(long, default_value = "configs/train/tiny.ron")]
        config: PathBuf,
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Continue from OUT/last.safetensors and OUT/optimiser.safetensors.
        #[arg(long)]
        resume: bool,
        /// Model config to train instead of the train config's `model` (the ablations).
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Angles between the visual, instruction, rotation and position features (paper Table 8).
    Analyze {
        #[arg(long, default_value = "models/navone-tiny.safetensors")]
        checkpoint: PathBuf,
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "val_seen")]
        split: String,
        /// Episodes to average over.
        #[arg(long, default_value_t = 100)]
        n: usize,
    },
    /// Print the mean-pooled, L2-normalised sentence embedding of the text encoder (JSON).
    Embed {
        #[arg(long)]
        text: String,
    },
    /// Write a freshly initialised (untrained) checkpoint for a model config.
    Init {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Plan with NavOne on a scene folder and draw the paper's Figure 5 panels.
    Plan {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        instruction: String,
        /// Start as X,Z,YAW (metres, metres, radians about +Y).
        #[arg(long, allow_hyphen_values = true)]
        start: String,
        #[arg(long, default_value = "models/navone-tiny.safetensors")]
        checkpoint: PathBuf,
        #[arg(long, value_enum, default_value_t = CostArg::Paper)]
        cost: CostArg,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Run as the planner node of the loop: instruction, pose and map in; plans out.
    Serve(serve::ServeArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// This project's A* against the pathfinding crate's, on 256² and 1024² grids.
    Extract {
        #[arg(long, default_value_t = 31)]
        reps: usize,
    },
    /// End-to-end planning by stage, FLOPs, memory, and the PyTorch forward (ratio).
    Model {
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        #[arg(long, default_value_t = 20)]
        reps: usize,
        /// Skip the PyTorch comparison.
        #[arg(long)]
        no_torch: bool,
    },
    /// One training step here and in PyTorch (same network, batch, thread count): the ratio.
    Train {
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        #[arg(long, default_value_t = 8)]
        batch: usize,
        #[arg(long, default_value_t = 10)]
        reps: usize,
    },
    /// Largest logit difference between candle and the PyTorch rebuild on the same weights.
    Parity {
        #[arg(long, default_value = "configs/model/tiny.ron")]
        model: PathBuf,
        #[arg(long, default_value = "target/parity")]
        out: PathBuf,
    },
}

fn parse_start(s: &str) -> Result<(i64, i64)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [r, c] = parts.as_slice() else {
        bail!("--start {s:?}: expected ROW,COL");
    };
    Ok((
        r.parse()
            .with_context(|| format!("--start {s:?}: row is not an integer"))?,
        c.parse()
            .with_context(|| format!("--start {s:?}: column is not an integer"))?,
    ))
}

fn read_occ(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let img = image::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let image::DynamicImage::ImageLuma8(img) = img else {
        bail!(
            "{} is {:?}; expected an 8-bit greyscale PNG (255 free, 0 obstacle)",
            path.display(),
            img.color()
        );
    };
    if let Some((x, y, p)) = img
        .enumerate_pixels()
        .find(|(_, _, p)| p.0[0] != 0 && p.0[0] != 255)
    {
        bail!(
            "{}: value {} at row {y}, column {x}; expected 0 (obstacle) or 255 (free)",
            path.display(),
            p.0[0]
        );
    }
    Ok((img.width() as usize, img.height() as usize, img.into_raw()))
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_vec_pretty(value)?;
    navone_runtime::atomic_file::write_atomic(path, &text)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// The network allocates and frees tensors of a few MB in every layer. glibc serves blocks
/// that large from fresh `mmap` pages and unmaps them on free, so each one costs hundreds of
/// page faults; serving blocks up to 64 MiB from the heap and trimming it only past 256 MiB
/// of free space keeps those pages mapped (a training step here: about 25 % faster), while
/// a whole-model buffer still goes back to the system when freed. One arena: the network
/// runs on rayon's workers, and with an arena per thread each kept its own free pages (the
/// paper model's inference peak: 2.5 GiB, against 1.6 GiB with one).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_pages() {
    // SAFETY: mallopt only changes allocator thresholds; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_pages() {}

fn main() -> Result<()> {
    keep_freed_pages();
    navone_runtime::logging::init();
    match Cli::parse().command {
        Command::Extract {
            path_prob,
            goal_prob,
            occ,
            start,
            cost,
            out,
        } => {
            let start = parse_start(&start)?;
            let p = ProbMap::read_png(&path_prob)?;
            let g = ProbMap::read_png(&goal_prob)?;
            let (w, h, occ_data) = read_occ(&occ)?;
            for (name, m) in [(&path_prob, &p), (&goal_prob, &g)] {
                if (m.width, m.height) != (w, h) {
                    bail!(
                        "{} is {}×{} but {} is {w}×{h}",
                        name.display(),
                        m.width,
                        m.height,
                        occ.display()
                    );
                }
            }
            let model = match cost {
                CostArg::Both => bail!("--cost both is for eval; extract takes paper or geometric"),
                c => c.models()[0],
            };
            let grid = Grid {
                width: w,
                height: h,
                path_prob: &p.data,
                goal_prob: &g.data,
                occ: &occ_data,
            };
            let e = Extractor::new().extract(&grid, start, model)?;
            write_json(&out, &e)?;
            println!(
                "{} cells, {} waypoints, cost {:.3}, goal {:?}{}, {} obstacle cells crossed -> {}",
                e.path.len(),
                e.waypoints.len(),
                e.total_cost,
                e.goal,
                if e.goal_snapped { " (snapped)" } else { "" },
                e.obstacle_cells_crossed,
                out.display()
            );
        }
        Command::Eval {
            data,
            split,
            planner,
            cost,
            limit,
            seed,
            checkpoint,
            noise,
            out,
        } => {
            let layout = DatasetLayout::new(&data);
            let levels: Vec<f64> = match &noise {
                None => Vec::new(),
                Some(list) => list
                    .split(',')
                    .map(|v| {
                        v.trim()
                            .parse::<f64>()
                            .ok()
                            .filter(|p| (0.0..=1.0).contains(p))
                    })
                    .collect::<Option<_>>()
                    .with_context(|| {
                        format!("--noise {list:?}: expected levels in [0, 1] separated by commas")
                    })?,
            };
            if !levels.is_empty() && !matches!(planner, PlannerArg::Navone) {
                bail!("--noise applies to --planner navone (it corrupts the network's input map)");
            }
            let mut planner: Box<dyn Planner> = match planner {
                PlannerArg::Oracle => Box::new(Oracle::default()),
                PlannerArg::Blind => Box::new(Blind::from_dataset(&layout, seed)?),
                PlannerArg::Navone => Box::new(NavOnePlanner::load(
                    &checkpoint,
                    &default_dir(),
                    &Device::Cpu,
                )?),
            };
            let mut runs = Vec::new();
            for model in cost.models() {
                runs.push(evaluate(
                    planner.as_mut(),
                    &layout,
                    &split,
                    model,
                    limit,
                    true,
                )?);
            }
            // Table 5 rows: the same network with combined noise on its input map.
            if !levels.is_empty() {
                let mut noisy = NavOnePlanner::load(&checkpoint, &default_dir(), &Device::Cpu)?;
                for &p in &levels {
                    noisy.noise = p;
                    let mut run =
                        evaluate(&mut noisy, &layout, &split, cost.models()[0], limit, true)?;
                    run.summary.planner = format!("navone+{p}");
                    runs.push(run);
                }
            }
            print!(
                "{}",
                table(&runs.iter().map(|r| &r.summary).collect::<Vec<_>>())
            );
            if let Some(out) = out {
                let report = Report {
                    summary: &runs[0].summary,
                    episodes: &runs[0].episodes,
                    other_runs: &runs[1..],
                };
                write_json(&out, &report)?;
                println!("report written to {}", out.display());
            }
        }
        Command::Serve(args) => serve::serve(args)?,
        Command::Bench {
            what: BenchWhat::Extract { reps },
        } => {
            let table = navone_planner::bench::run(&[256, 1024], reps.max(1))
                .map_err(anyhow::Error::msg)?;
            print!("{table}");
        }
        Command::Bench {
            what:
                BenchWhat::Model {
                    model,
                    reps,
                    no_torch,
                },
        } => {
            print!("{}", model_bench::model(&model, reps.max(1), !no_torch)?);
        }
        Command::Bench {
            what: BenchWhat::Train { model, batch, reps },
        } => {
            print!("{}", model_bench::train(&model, batch.max(1), reps.max(1))?);
        }
        Command::Bench {
            what: BenchWhat::Parity { model, out },
        } => {
            print!("{}", model_bench::parity(&model, &out)?);
        }
        Command::Train {
            config,
            data,
            out,
            resume,
            model,
        } => {
            // Ctrl-C: finish the step, write the checkpoint, stop.
            ctrlc::set_handler(|| {
                navone_planner::train::trainer::INTERRUPTED
                    .store(true, std::sync::atomic::Ordering::Relaxed)
            })
            .context("cannot install the Ctrl-C handler")?;
            let mut cfg = navone_planner::train::trainer::TrainConfig::load(&config)?;
            if let Some(model) = model {
                cfg.model = model;
            }
            let summary =
                navone_planner::train::trainer::train(&cfg, &data, &out, resume, &default_dir())?;
            println!(
                "{} steps, last loss {:.4}, best val_seen SR {}, {:.1} samples/s; checkpoints in {}",
                summary.steps,
                summary.last_loss,
                summary.best_val_sr.map_or("-".to_string(), |v| format!("{v:.3}")),
                summary.samples_per_s,
                out.display()
            );
        }
        Command::Analyze {
            checkpoint,
            data,
            split,
            n,
        } => {
            let planner = NavOnePlanner::load(&checkpoint, &default_dir(), &Device::Cpu)?;
            let m = analyze::angle_matrix(&planner, &DatasetLayout::new(&data), &split, n.max(1))?;
            print!("{}", analyze::table(&m));
        }
        Command::Embed { text } => {
            let enc = TextEncoder::load(&default_dir(), 512, &Device::Cpu)?;
            println!(
                "{}",
                serde_json::to_string(&enc.sentence_embedding(&text)?)?
            );
        }
        Command::Init { model, out } => {
            let config = ModelConfig::load(&model)?;
            let m = checkpoint::init(&config, &Device::Cpu)?;
            checkpoint::save(&m.vars, &config, &out)?;
            println!(
                "untrained {} checkpoint written to {}",
                model.display(),
                out.display()
            );
        }
        Command::Plan {
            scene,
            instruction,
            start,
            checkpoint,
            cost,
            out,
            png,
        } => {
            let parts: Vec<f64> = start
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("--start {start:?}: expected X,Z,YAW numbers"))?;
            let [x, z, yaw] = parts[..] else {
                bail!("--start {start:?}: expected X,Z,YAW");
            };
            let map = TopDownMap::load(&scene)?;
            let pose = Pose::from_yaw(x, map.meta.floor_y, z, yaw);
            let model = match cost {
                CostArg::Both => bail!("--cost both is for eval; plan takes paper or geometric"),
                c => c.models()[0],
            };
            let mut planner = NavOnePlanner::load(&checkpoint, &default_dir(), &Device::Cpu)?;
            let plan = planner.plan_map(&map, &pose, &instruction, model)?;
            let report = serde_json::json!({
                "instruction": instruction,
                "start": [x, z, yaw],
                "goal": plan.goal,
                "waypoints": plan.waypoints,
                "extraction": plan.extraction,
                "times_ms": planner.last_times,
            });
            write_json(&out, &report)?;
            println!(
                "{} waypoints to goal ({:.2}, {:.2}) in {:.1} ms -> {}",
                plan.waypoints.len(),
                plan.goal[0],
                plan.goal[2],
                planner.last_times.total_ms(),
                out.display()
            );
            if let Some(png) = png {
                let img = navone_planner::figure::plan_figure(&map, &plan);
                img.save(&png)
                    .with_context(|| format!("cannot write {}", png.display()))?;
            }
        }
    }
    Ok(())
}
