//! `navone-sim serve`: the simulated robot as a node (`robot`), or a replay of recorded
//! poses with their original timing (`replay`). With `--camera` the robot also renders and
//! publishes camera frames from its true pose.

mod replay;
mod robot;

use anyhow::{bail, Context, Result};
use clap::Args;
use navone_ipc::bus::RESUME_POSE_ENV;
use navone_runtime::body::BodyArgs;
use navone_runtime::cli::{numbers, EpisodeArgs};
use navone_runtime::exit::misconfigured;
use navone_runtime::{Pose, TopDownMap};
use std::path::PathBuf;

#[derive(Args)]
pub struct ServeArgs {
    /// The episode whose house and start pose the robot takes.
    #[command(flatten)]
    episode: EpisodeArgs,
    /// A scene folder (instead of --data/--episode), with --start.
    #[arg(long, conflicts_with = "data")]
    scene: Option<PathBuf>,
    /// Start pose `x,z,yaw` (metres, radians) with --scene.
    #[arg(long, value_name = "X,Z,YAW", allow_hyphen_values = true, value_parser = numbers::<f64, 3>)]
    start: Option<[f64; 3]>,
    /// Integration and pose rate, Hz.
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// The footprint (for collision checks) and the command limits beyond which a command
    /// is refused.
    #[command(flatten)]
    body: BodyArgs,
    /// Turn-rate bias, rad/s.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    yaw_drift: f64,
    /// Relative forward-speed error.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    speed_scale: f64,
    /// White noise on v, m/s (standard deviation).
    #[arg(long, default_value_t = 0.0)]
    noise_v: f64,
    /// White noise on ω, rad/s (standard deviation).
    #[arg(long, default_value_t = 0.0)]
    noise_w: f64,
    /// Push the robot sideways by up to `distance` metres (to the freer side, never into an
    /// obstacle) `at` seconds after it starts moving: `at,distance` (repeatable).
    #[arg(long, value_name = "AT,DISTANCE", value_parser = numbers::<f64, 2>)]
    push: Vec<[f64; 2]>,
    /// Commands older than this are treated as zero, s (a command also ends at its own
    /// deadline).
    #[arg(long, default_value_t = 0.5)]
    cmd_timeout: f64,
    /// Latest deadline a command may carry, s ahead; one further ahead is refused.
    #[arg(long, default_value_t = 1.0)]
    max_horizon: f64,
    /// Seed of the actuation noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Replay: publish the poses of a TUM trajectory (`timestamp tx ty tz qx qy qz qw`) or of
    /// the poses of a recording (a bag folder of this system, or an `.mcap` file another tool
    /// wrote: `/pose`, or its one `PoseStamped` topic) with their original timing.
    #[arg(long, conflicts_with_all = ["data", "scene"])]
    replay: Option<PathBuf>,
    /// Publish posed RGB-D + label frames of size `WxH` on the camera channel (for the
    /// mapper's live mode); needs the house's layout.ron.
    #[arg(long, value_parser = parse_size)]
    camera: Option<(u32, u32)>,
    /// Camera frame rate, Hz.
    #[arg(long, default_value_t = 5.0)]
    camera_hz: f64,
    /// Camera height above the floor, m.
    #[arg(long, default_value_t = 1.25)]
    camera_height: f64,
    /// Downward tilt of the camera, degrees.
    #[arg(long, default_value_t = 30.0)]
    camera_pitch: f64,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT"))?;
    match (w.parse::<u32>(), h.parse::<u32>()) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!("{s:?}: expected WIDTHxHEIGHT, both positive")),
    }
}

pub fn run(args: ServeArgs) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(misconfigured(format!(
            "--rate {}: expected a positive number of Hz",
            args.rate
        )));
    }
    match &args.replay {
        Some(path) => replay::serve(path, args.rate),
        None => robot::serve(&args),
    }
}

/// Where a restarted robot is: the pose in [`RESUME_POSE_ENV`] (the last one the supervisor
/// saw), if it is set and valid. A real robot does not move when its driver restarts; the
/// simulated one would otherwise jump back to the episode's start.
fn resume_pose() -> Option<Pose> {
    let text = std::env::var(RESUME_POSE_ENV).ok()?;
    let v = numbers::<f64, 7>(&text)
        .map_err(|e| tracing::warn!("sim: {RESUME_POSE_ENV}={text:?} ignored: {e}"))
        .ok()?;
    Pose::from_r2r([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]])
}

/// The true map, the start pose (or the pose to resume from) and the scene folder they
/// came from.
fn world(args: &ServeArgs) -> Result<(TopDownMap, Pose, PathBuf)> {
    let (map, start, dir) = episode_world(args)?;
    match resume_pose() {
        Some(p) => {
            tracing::info!(
                "sim: resuming at ({:.2}, {:.2})",
                p.position.x,
                p.position.z
            );
            Ok((map, p, dir))
        }
        None => Ok((map, start, dir)),
    }
}

fn episode_world(args: &ServeArgs) -> Result<(TopDownMap, Pose, PathBuf)> {
    if let Some((layout, ep)) = args.episode.load()? {
        let dir = layout.scene_dir(&ep.scene_id);
        let map = TopDownMap::load(&dir)?;
        let start = ep
            .start_pose()
            .with_context(|| format!("episode {}: degenerate start rotation", ep.episode_id))?;
        return Ok((map, start, dir));
    }
    if let (Some(scene), Some([x, z, yaw])) = (&args.scene, args.start) {
        let map = TopDownMap::load(scene)?;
        let start = Pose::from_yaw(x, map.meta.floor_y, z, yaw);
        return Ok((map, start, scene.clone()));
    }
    bail!("give --data DIR --episode ID, --scene DIR --start X,Z,YAW, or --replay FILE")
}
