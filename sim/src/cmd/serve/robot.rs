//! The simulated robot: on its interval it integrates the newest velocity command until that
//! command's deadline (zero when none holds), checks collisions against the true map and
//! publishes the pose; with a camera it offers the camera worker its pose at the camera's
//! rate. As a robot's base driver must, it refuses commands that are not finite, exceed its
//! limits or carry a deadline too far ahead, and counts them.

use super::{world, ServeArgs};
use anyhow::{bail, Result};
use navone_ipc::messages::{now_ns, NodeState, PoseMsg, VelocityMsg};
use navone_ipc::{NodeHarness, NodeRole, Offer, Receiver, Sender, Worker};
use navone_rgbd::Intrinsics;
use navone_runtime::exit::misconfigured;
use navone_runtime::TopDownMap;
use navone_sim::camera_node::{self, ViewPose};
use navone_sim::render::camera::CameraRig;
use navone_sim::robot::{Drift, Push, Robot};
use std::time::Duration;

/// At rest the pose goes out at a fifth of the rate: enough for the controller's staleness
/// check, little work for the loop while nothing changes.
const REST_POSE_EVERY: u64 = 5;

pub fn serve(args: &ServeArgs) -> Result<()> {
    let (map, start, scene_dir) = world(args).map_err(misconfigured)?;
    let body = args.body.load().map_err(misconfigured)?;
    let node = NodeHarness::new(NodeRole::SIM)?;
    let pose_tx = node.keep_latest(node.bus().sender(&node.names().pose())?);
    let cmd_rx = node.bus().receiver(&node.names().velocity())?;
    let camera = match args.camera {
        Some(size) => {
            Some(Camera::start(&node, &scene_dir, &map, size, args).map_err(misconfigured)?)
        }
        None => None,
    };
    let drift = Drift {
        yaw_rate: args.yaw_drift,
        speed_scale: args.speed_scale,
        noise_v: args.noise_v,
        noise_w: args.noise_w,
    };
    let pushes = args
        .push
        .iter()
        .map(|&[at_s, distance]| Push { at_s, distance })
        .collect();
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut sim = SimLoop {
        robot: Robot::new(&start, body.radius_m, drift, pushes, args.seed),
        map,
        camera,
        cmd: None,
        limits: Limits {
            max_v: body.max_v,
            max_w: body.max_w,
            horizon_ns: (args.max_horizon * 1e9) as u64,
            max_age_ns: (args.cmd_timeout * 1e9) as u64,
        },
        dt: period.as_secs_f64(),
        in_collision: false,
        ticks: 0,
        seq: 0,
    };
    let tick = node.every(period)?;
    tracing::info!(
        "sim: robot at ({:.2}, {:.2}), {} Hz, namespace {}",
        start.position.x,
        start.position.z,
        args.rate,
        node.names().namespace()
    );
    node.set_state(NodeState::READY);
    let result = node.run(|wake| -> Result<()> {
        if wake.fired(&tick) {
            sim.step(&node, &cmd_rx, &pose_tx)?;
        }
        Ok(())
    });
    let r = &sim.robot;
    tracing::info!(
        "sim: stopped after {:.1} s, {:.2} m driven, {} steps in collision",
        r.time,
        r.driven_m,
        r.collision_steps
    );
    result?;
    Ok(())
}

/// The camera worker and when to offer it a view.
struct Camera {
    worker: Worker<ViewPose>,
    /// A view every this many ticks while moving…
    every: u64,
    /// …and once a second at rest.
    idle_every: u64,
    /// The last view offered and the tick it was offered at.
    last: Option<(ViewPose, u64)>,
}

impl Camera {
    fn start(
        node: &NodeHarness,
        scene_dir: &std::path::Path,
        map: &TopDownMap,
        (w, h): (u32, u32),
        args: &ServeArgs,
    ) -> Result<Self> {
        if !(args.camera_hz.is_finite() && args.camera_hz > 0.0) {
            bail!("--camera-hz {}: expected a positive rate", args.camera_hz);
        }
        let rig = CameraRig {
            intrinsics: Intrinsics::from_hfov(w, h, 90.0),
            height_m: args.camera_height,
            pitch_deg: args.camera_pitch,
            max_range_m: 10.0,
        };
        Ok(Self {
            worker: camera_node::start(node, scene_dir, map, rig)?,
            every: (args.rate / args.camera_hz).round().max(1.0) as u64,
            idle_every: args.rate.round().max(1.0) as u64,
            last: None,
        })
    }

    /// Offers the view at `tick` if it is due: on the camera's ticks, when the robot moved
    /// or the last view is a second old.
    fn maybe_offer(&mut self, view: ViewPose, tick: u64) {
        let moved = self.last.is_none_or(|((x, z, yaw), _)| {
            (view.0 - x).hypot(view.1 - z) > 0.01 || (view.2 - yaw).abs() > 0.01
        });
        let stale = self.last.is_some_and(|(_, t)| tick >= t + self.idle_every);
        if tick.is_multiple_of(self.every) && (moved || stale) {
            if self.worker.offer(view) == Offer::Gone {
                tracing::warn!("sim: the camera thread has stopped");
            }
            self.last = Some((view, tick));
        }
    }
}

/// What commands the robot takes.
struct Limits {
    max_v: f64,
    max_w: f64,
    /// Latest deadline ahead of now, and oldest stamp behind it, ns.
    horizon_ns: u64,
    max_age_ns: u64,
}

impl Limits {
    /// Why `c` is refused, if it is.
    fn refuse(&self, c: &VelocityMsg, now: u64) -> Option<String> {
        if c.v.abs() > self.max_v || c.w.abs() > self.max_w {
            return Some(format!(
                "command ({:.3} m/s, {:.3} rad/s) exceeds the limits ({} m/s, {} rad/s)",
                c.v, c.w, self.max_v, self.max_w
            ));
        }
        if c.deadline_ns > now.saturating_add(self.horizon_ns) {
            let ahead = (c.deadline_ns - now) as f64 * 1e-9;
            return Some(format!(
                "command deadline {ahead:.3} s ahead; at most {:.3} s",
                self.horizon_ns as f64 * 1e-9
            ));
        }
        None
    }

    /// Whether `c` still holds at `now`.
    fn holds(&self, c: &VelocityMsg, now: u64) -> bool {
        now < c.deadline_ns && now.saturating_sub(c.stamp_ns) <= self.max_age_ns
    }
}

struct SimLoop {
    robot: Robot,
    map: TopDownMap,
    camera: Option<Camera>,
    /// The newest command taken.
    cmd: Option<VelocityMsg>,
    limits: Limits,
    dt: f64,
    in_collision: bool,
    ticks: u64,
    seq: u64,
}

impl SimLoop {
    fn step(
        &mut self,
        node: &NodeHarness,
        cmd_rx: &Receiver<VelocityMsg>,
        pose_tx: &Sender<PoseMsg>,
    ) -> Result<()> {
        let now = now_ns();
        if let Some(c) = node.latest(cmd_rx)? {
            match self.limits.refuse(&c, now) {
                Some(why) => node.reject(cmd_rx.name(), why),
                None => self.cmd = Some(c),
            }
        }
        let (v, w) = match self.cmd {
            Some(c) if self.limits.holds(&c, now) => (c.v, c.w),
            _ => (0.0, 0.0),
        };
        let hit = self.robot.step(v, w, self.dt, &self.map);
        if hit && !self.in_collision {
            let s = &self.robot.state;
            tracing::warn!("sim: collision at ({:.2}, {:.2})", s.x, s.z);
        }
        self.in_collision = hit;
        if let Some(cam) = &mut self.camera {
            let s = &self.robot.state;
            cam.maybe_offer((s.x, s.z, s.yaw), self.ticks);
        }
        let still = v == 0.0 && w == 0.0;
        self.ticks += 1;
        if !still || self.ticks.is_multiple_of(REST_POSE_EVERY) {
            self.seq += 1;
            let msg = PoseMsg::new(&self.robot.pose(), self.seq, now_ns());
            if let Err(e) = pose_tx.send(msg) {
                tracing::warn!("sim: pose not sent: {e}");
            }
        }
        Ok(())
    }
}
