//! `navone-sim render`: an egocentric RGB-D + labels sequence of one house along a frontier
//! exploration, in the TUM RGB-D layout.

use anyhow::Result;
use navone_runtime::DatasetLayout;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Scene id (a folder under the dataset's scenes).
    #[arg(long)]
    scene: String,
    /// Output sequence folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Image width, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height, pixels.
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
    /// Seed of the noise and the exploration's draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The explorer only drives where the body's footprint is clear.
    #[command(flatten)]
    body: navone_runtime::body::BodyArgs,
}

pub fn run(a: RenderArgs) -> Result<()> {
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
    cfg.rig.intrinsics = navone_rgbd::Intrinsics::from_hfov(a.width, a.height, a.hfov);
    cfg.rig.height_m = a.camera_height;
    cfg.rig.pitch_deg = a.pitch;
    cfg.depth_noise = a.depth_noise;
    cfg.pose_noise_m = a.pose_noise_m;
    cfg.pose_noise_deg = a.pose_noise_deg;
    cfg.explore.max_frames = a.max_frames;
    cfg.explore.robot_radius_m = a.body.load()?.radius_m;
    cfg.seed = a.seed;
    let scene_dir = DatasetLayout::new(&a.data).scene_dir(&a.scene);
    let started = std::time::Instant::now();
    let count = navone_runtime::progress::counter("frames");
    count.set_message(format!("rendering {}", a.scene));
    let s = render_scene(&scene_dir, &a.out, &cfg, |n| count.set_position(n as u64))?;
    count.finish_and_clear();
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
