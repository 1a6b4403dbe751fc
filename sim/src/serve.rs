//! `navone-sim serve`: the simulated robot as a node. On its interval it integrates the
//! newest velocity command (zero when commands stop coming), checks collisions against the
//! true map and publishes the pose; in replay mode it publishes a recorded TUM trajectory with
//! its original timing instead. With `--camera` it also renders and publishes camera frames
//! from the robot's true pose.

use anyhow::{bail, Context, Result};
use clap::Args;
use navone_runtime::ipc::iceoryx2::prelude::*;
use navone_runtime::ipc::messages::{node_state, now_ns, PoseMsg};
use navone_runtime::ipc::{NodeHarness, HEARTBEAT_PERIOD};
use navone_runtime::rgbd::Intrinsics;
use navone_runtime::tum::read_trajectory;
use navone_runtime::{DatasetLayout, Pose, TopDownMap};
use navone_sim::camera_node::CameraNode;
use navone_sim::render::camera::CameraRig;
use navone_sim::robot::{Drift, Push, Robot};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct ServeArgs {
    /// Dataset whose episode gives the house and the start pose.
    #[arg(long)]
    data: Option<PathBuf>,
    #[arg(long, default_value = "val_unseen")]
    split: String,
    #[arg(long)]
    episode: Option<String>,
    /// A scene folder (instead of --data/--episode), with --start.
    #[arg(long, conflicts_with = "data")]
    scene: Option<PathBuf>,
    /// Start pose `x,z,yaw` (metres, radians) with --scene.
    #[arg(long)]
    start: Option<String>,
    /// Integration and pose rate, Hz.
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// Footprint radius, m (for collision checks).
    #[arg(long, default_value_t = 0.18)]
    radius: f64,
    /// Turn-rate bias, rad/s.
    #[arg(long, default_value_t = 0.0)]
    yaw_drift: f64,
    /// Relative forward-speed error.
    #[arg(long, default_value_t = 0.0)]
    speed_scale: f64,
    /// White noise on v (m/s) and ω (rad/s), standard deviations.
    #[arg(long, default_value_t = 0.0)]
    noise_v: f64,
    #[arg(long, default_value_t = 0.0)]
    noise_w: f64,
    /// Push the robot sideways by up to `distance` metres (to the freer side, never into an
    /// obstacle) `at` seconds after it starts moving: `at,distance`.
    #[arg(long)]
    push: Vec<String>,
    /// Commands older than this are treated as zero, s.
    #[arg(long, default_value_t = 0.5)]
    cmd_timeout: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Replay: publish the poses of a TUM trajectory (`timestamp tx ty tz qx qy qz qw`) or of
    /// the `/pose` topic of a recording of this system (`.mcap`) with their original timing.
    #[arg(long, conflicts_with_all = ["data", "scene"])]
    replay: Option<PathBuf>,
    /// Publish posed RGB-D + label frames of size `WxH` on the camera channel (for the
    /// mapper's live mode); needs the house's layout.ron.
    #[arg(long, value_parser = parse_size)]
    camera: Option<(u32, u32)>,
    /// Camera frame rate, Hz.
    #[arg(long, default_value_t = 5.0)]
    camera_hz: f64,
    /// Camera height above the floor, m, and downward tilt, degrees.
    #[arg(long, default_value_t = 1.25)]
    camera_height: f64,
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

fn numbers(text: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = text
        .split(',')
        .map(|f| f.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == n && v.iter().all(|x| x.is_finite()))
        .with_context(|| format!("{what} {text:?}: expected {n} numbers separated by commas"))?;
    Ok(v)
}

/// The true map, the start pose and the scene folder they came from.
fn world(args: &ServeArgs) -> Result<(TopDownMap, Pose, PathBuf)> {
    if let (Some(data), Some(id)) = (&args.data, &args.episode) {
        let layout = DatasetLayout::new(data);
        let ep = layout.episode(&args.split, id)?;
        let dir = layout.scene_dir(&ep.scene_id);
        let map = TopDownMap::load(&dir)?;
        let start = ep
            .start_pose()
            .with_context(|| format!("episode {id}: degenerate start rotation"))?;
        return Ok((map, start, dir));
    }
    if let (Some(scene), Some(start)) = (&args.scene, &args.start) {
        let map = TopDownMap::load(scene)?;
        let v = numbers(start, 3, "--start")?;
        let start = Pose::from_yaw(v[0], map.meta.floor_y, v[1], v[2]);
        return Ok((map, start, scene.clone()));
    }
    bail!("give --data DIR --episode ID, --scene DIR --start X,Z,YAW, or --replay FILE")
}

pub fn serve(args: ServeArgs) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate {}: expected a positive number of Hz", args.rate);
    }
    let mut node = NodeHarness::new("sim")?;
    let names = node.names.clone();
    let pose_tx = node.bus.sender(&names.pose())?;
    let waitset = node.waitset()?;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let tick = waitset.attach_interval(period).context("sim interval")?;
    let beat = waitset
        .attach_interval(HEARTBEAT_PERIOD)
        .context("heartbeat")?;
    let mut seq = 0u64;

    if let Some(path) = &args.replay {
        let poses = if path.extension().is_some_and(|e| e == "mcap") {
            navone_runtime::supervisor::record::read_poses(path)?
        } else {
            read_trajectory(path)?
        };
        tracing::info!(
            "sim: replaying {} poses from {}",
            poses.len(),
            path.display()
        );
        let t0 = poses[0].t;
        let started = Instant::now();
        let mut next = 0usize;
        node.set_state(node_state::READY);
        waitset
            .wait_and_process(|id| {
                if id.has_event_from(&beat) {
                    node.beat();
                }
                if id.has_event_from(&tick) {
                    let elapsed = started.elapsed().as_secs_f64();
                    let mut due = None;
                    while next < poses.len() && poses[next].t - t0 <= elapsed {
                        due = Some(poses[next].pose);
                        next += 1;
                    }
                    if let Some(p) = due {
                        seq += 1;
                        let _ = pose_tx.send(PoseMsg::new(&p, seq, now_ns()));
                    }
                    if next == poses.len() {
                        tracing::info!("sim: replay finished");
                        return CallbackProgression::Stop;
                    }
                }
                CallbackProgression::Continue
            })
            .map_err(|e| anyhow::anyhow!("sim event loop: {e:?}"))?;
        return Ok(());
    }

    let (map, start, scene_dir) = world(&args)?;
    let camera = match args.camera {
        Some((w, h)) => {
            if !(args.camera_hz.is_finite() && args.camera_hz > 0.0) {
                bail!("--camera-hz {}: expected a positive rate", args.camera_hz);
            }
            let rig = CameraRig {
                intrinsics: Intrinsics::from_hfov(w, h, 90.0),
                height_m: args.camera_height,
                pitch_deg: args.camera_pitch,
                max_range_m: 10.0,
            };
            Some(CameraNode::start(&scene_dir, &map, rig, &names)?)
        }
        None => None,
    };
    let camera_every = (args.rate / args.camera_hz.max(1e-9)).round().max(1.0) as u64;
    let camera_idle_every = args.rate.round().max(1.0) as u64;
    let mut last_view: Option<(f64, f64, f64, u64)> = None;
    let pushes = args
        .push
        .iter()
        .map(|p| {
            numbers(p, 2, "--push").map(|v| Push {
                at_s: v[0],
                distance: v[1],
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let drift = Drift {
        yaw_rate: args.yaw_drift,
        speed_scale: args.speed_scale,
        noise_v: args.noise_v,
        noise_w: args.noise_w,
    };
    let mut robot = Robot::new(&start, args.radius, drift, pushes, args.seed);
    let cmd_rx = node.bus.receiver(&names.velocity())?;
    let dt = period.as_secs_f64();
    let mut cmd = (0.0, 0.0, 0u64);
    let mut in_collision = false;
    let mut ticks = 0u64;
    tracing::info!(
        "sim: robot at ({:.2}, {:.2}), {} Hz, namespace {}",
        start.position.x,
        start.position.z,
        args.rate,
        names.namespace()
    );
    node.set_state(node_state::READY);
    let result = waitset.wait_and_process(|id| {
        if id.has_event_from(&beat) {
            node.beat();
        }
        if id.has_event_from(&tick) {
            if let Ok(Some(c)) = cmd_rx.latest() {
                cmd = (c.v, c.w, c.stamp_ns);
            }
            let age = now_ns().saturating_sub(cmd.2) as f64 * 1e-9;
            let (v, w) = if age <= args.cmd_timeout {
                (cmd.0, cmd.1)
            } else {
                (0.0, 0.0)
            };
            let hit = robot.step(v, w, dt, &map);
            if hit && !in_collision {
                tracing::warn!(
                    "sim: collision at ({:.2}, {:.2})",
                    robot.state.x,
                    robot.state.z
                );
            }
            in_collision = hit;
            if let Some(cam) = &camera {
                // At rest the same view goes out once a second, not at the camera rate.
                let st = &robot.state;
                let moved = last_view.is_none_or(|(x, z, yaw, _): (f64, f64, f64, u64)| {
                    (st.x - x).hypot(st.z - z) > 0.01 || (st.yaw - yaw).abs() > 0.01
                });
                let stale = last_view.is_some_and(|v| ticks >= v.3 + camera_idle_every);
                if ticks.is_multiple_of(camera_every) && (moved || stale) {
                    cam.offer((st.x, st.z, st.yaw));
                    last_view = Some((st.x, st.z, st.yaw, ticks));
                }
            }
            // At rest the pose goes out at a fifth of the rate: enough for the controller's
            // staleness check, little work for the loop while nothing changes.
            let still = v == 0.0 && w == 0.0;
            ticks += 1;
            if !still || ticks.is_multiple_of(5) {
                seq += 1;
                if let Err(e) = pose_tx.send(PoseMsg::new(&robot.pose(), seq, now_ns())) {
                    tracing::warn!("sim: pose not sent: {e}");
                }
            }
        }
        CallbackProgression::Continue
    });
    tracing::info!(
        "sim: stopped after {:.1} s, {:.2} m driven, {} steps in collision",
        robot.time,
        robot.driven_m,
        robot.collision_steps
    );
    result.map_err(|e| anyhow::anyhow!("sim event loop: {e:?}"))?;
    Ok(())
}
