//! `navone-sim`: generate the synthetic R2R-TopDown-style dataset, draw an episode, print
//! the dataset's statistics.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap, SPLITS};
use std::path::PathBuf;

mod serve;

#[derive(Parser)]
#[command(
    name = "navone-sim",
    version,
    about = "Synthetic houses and the R2R-TopDown-style dataset for NavOne"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate houses (scene folders) and train / val_seen / val_unseen episodes.
    Generate {
        /// Output folder (created; existing files are replaced).
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Scales the paper's house and episode counts (1.0: 61 + 11 houses, 6196 / 439 /
        /// 1003 episodes).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
    },
    /// Draw the four panels of the paper's Figure 2 for one episode.
    Show {
        #[arg(long)]
        data: PathBuf,
        /// Episode id; with --split, looked up in that split only.
        #[arg(long)]
        episode: String,
        #[arg(long)]
        split: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Render an egocentric RGB-D + labels sequence of one house along a frontier
    /// exploration, in the TUM RGB-D layout.
    Render(RenderArgs),
    /// Run the simulated robot (or a pose replay) as a node of the loop.
    Serve(serve::ServeArgs),
    /// Print the paper's Table 1 for a dataset.
    Stats {
        #[arg(long)]
        data: PathBuf,
    },
}

#[derive(clap::Args)]
struct RenderArgs {
    #[arg(long)]
    data: PathBuf,
    /// Scene id (a folder under the dataset's scenes).
    #[arg(long)]
    scene: String,
    /// Output sequence folder (created).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 90.0)]
    hfov: f64,
    /// Camera height above the floor, m.
    #[arg(long, default_value_t = 1.25)]
    camera_height: f64,
    /// Downward tilt of the camera, degrees.
    #[arg(long, default_value_t = 0.0)]
    pitch: f64,
    /// Depth noise σ = k·d² (m); 0 for exact depth.
    #[arg(long, default_value_t = 0.0)]
    depth_noise: f64,
    /// Pose noise in groundtruth.txt: translation σ, m.
    #[arg(long, default_value_t = 0.0)]
    pose_noise_m: f64,
    /// Pose noise in groundtruth.txt: rotation σ, degrees.
    #[arg(long, default_value_t = 0.0)]
    pose_noise_deg: f64,
    /// Stop after this many frames.
    #[arg(long, default_value_t = 4000)]
    max_frames: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn render(a: RenderArgs) -> Result<()> {
    use navone_sim::render::{render_scene, RenderConfig};
    anyhow::ensure!(
        a.hfov > 1.0 && a.hfov < 179.0,
        "--hfov {}: expected degrees in (1, 179)",
        a.hfov
    );
    anyhow::ensure!(
        a.width > 0 && a.height > 0,
        "--width / --height must be positive"
    );
    let mut cfg = RenderConfig::default();
    cfg.rig.intrinsics = navone_runtime::rgbd::Intrinsics::from_hfov(a.width, a.height, a.hfov);
    cfg.rig.height_m = a.camera_height;
    cfg.rig.pitch_deg = a.pitch;
    cfg.depth_noise = a.depth_noise;
    cfg.pose_noise_m = a.pose_noise_m;
    cfg.pose_noise_deg = a.pose_noise_deg;
    cfg.explore.max_frames = a.max_frames;
    cfg.seed = a.seed;
    let scene_dir = DatasetLayout::new(&a.data).scene_dir(&a.scene);
    let started = std::time::Instant::now();
    let s = render_scene(&scene_dir, &a.out, &cfg)?;
    println!(
        "{}: {} frames, {} exploration targets, {:.1} % of the free area seen ({:.1} s) -> {}",
        s.scene,
        s.frames,
        s.targets,
        100.0 * s.coverage,
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}

fn main() -> Result<()> {
    navone_runtime::logging::init();
    match Cli::parse().command {
        Command::Generate { out, seed, scale } => {
            let started = std::time::Instant::now();
            let m = navone_sim::dataset::generate(&out, seed, scale)?;
            tracing::info!(
                houses = m.counts.train_houses + m.counts.unseen_houses,
                seconds = format!("{:.1}", started.elapsed().as_secs_f64()),
                "dataset written to {}",
                out.display()
            );
            let stats = navone_sim::stats::split_stats(&DatasetLayout::new(&out))?;
            print!("{}", navone_sim::stats::table(&stats));
        }
        Command::Show {
            data,
            episode,
            split,
            out,
        } => {
            let layout = DatasetLayout::new(&data);
            let splits: Vec<&str> = match &split {
                Some(s) if SPLITS.contains(&s.as_str()) => vec![s.as_str()],
                Some(s) => bail!("--split {s}: expected one of {}", SPLITS.join(", ")),
                None => SPLITS.to_vec(),
            };
            let mut found = None;
            for s in splits {
                let file = EpisodeFile::read(&layout.episodes_file(s))?;
                if let Some(e) = file
                    .episodes
                    .into_iter()
                    .find(|e| e.episode_id.to_string() == episode)
                {
                    found = Some((s, e));
                    break;
                }
            }
            let Some((s, ep)) = found else {
                bail!("episode {episode} is in no split of {}", data.display());
            };
            let map = TopDownMap::load(&layout.scene_dir(&ep.scene_id))?;
            let img = navone_sim::show::figure(&map, &ep);
            navone_runtime::atomic_file::write_atomic_with(&out, |w| {
                img.write_to(w, image::ImageFormat::Png)
                    .map_err(std::io::Error::other)
            })
            .with_context(|| format!("cannot write {}", out.display()))?;
            println!(
                "{s} episode {episode} ({}) drawn to {}",
                ep.scene_id,
                out.display()
            );
            println!("{}", ep.instruction.instruction_text);
        }
        Command::Render(args) => render(args)?,
        Command::Serve(args) => serve::serve(args)?,
        Command::Stats { data } => {
            let stats = navone_sim::stats::split_stats(&DatasetLayout::new(&data))?;
            print!("{}", navone_sim::stats::table(&stats));
        }
    }
    Ok(())
}
