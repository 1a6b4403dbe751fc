//! `navone-ros2 serve`: the bridge node. One event loop wakes on the loop's channels, on the
//! DDS poll set ([`Wire::fd`]) and on a 50 Hz tick:
//!
//! - ROS 2 → loop: odometry and TF become the pose ([`Localisation`]); each instruction,
//!   and each goal pose (as an instruction that gives its goal as a point), becomes an
//!   instruction of the loop (the supervisor adopts it).
//! - ROS 2 → loop, with a camera: each colour image with its registered depth becomes a
//!   camera frame for the live mapper, placed where the camera was at the image's stamp
//!   (the odometry then, `map → odom`, and the mount from TF) ([`CameraInput`]).
//! - loop → ROS 2: commands become `cmd_vel` ([`CommandGate`]); the map, the plan and its
//!   goal go out as they change; the status (the supervisor's mission, the plan, the
//!   controller) on change and once a second.
//!
//! Every ROS 2 message is input from another machine: one that is malformed, wrongly
//! framed, not finite, stale or from the future is counted per topic (in the heartbeat) and
//! dropped. The bridge says `ready` once odometry flows. On every way out that runs code
//! (SIGINT, SIGTERM, the supervisor lost) a zero Twist goes out before it ends.

use crate::camera::{CameraInput, Pair};
use crate::command::{CommandGate, Out};
use crate::config::BridgeConfig;
use crate::localisation::{goal_point, optical_pose, Localisation};
use crate::stamp::{ros_ns, ros_time, StampLimits};
use crate::status::{Inputs, Mission};
use crate::tf_tree::TfTree;
use crate::wire::{domain_from_env, drain, CmdVel, Wire};
use anyhow::{Context, Result};
use navone_ipc::messages::{
    frame_payload_len, InstructionMsg, NodeState, PoseMsg, MAX_INSTRUCTION_BYTES,
};
use navone_ipc::{ForeignFd, FrameSender, NodeHarness, NodeRole, Sender, Supervision};
use navone_recording::encode;
use navone_recording::ros_msgs::{Header, PoseStamped, StringMsg, Twist, TwistStamped};
use navone_recording::{zup, BASE_FRAME};
use navone_runtime::body::{Body, BodyArgs};
use navone_runtime::clock::{monotonic_ns, wall_ns};
use navone_runtime::exit::misconfigured;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::{Duration, Instant};

const TICK: Duration = Duration::from_millis(20);
/// The status goes out at least this often.
const STATUS_PERIOD: Duration = Duration::from_secs(1);
/// After the last zero Twist, time for DDS to deliver it before the participant closes.
const LINGER: Duration = Duration::from_millis(200);

/// `navone-ros2 serve`'s arguments.
#[derive(clap::Args)]
pub struct ServeArgs {
    /// Bridge settings (RON): topics, frames, timeouts.
    #[arg(long, default_value = "configs/ros2.ron")]
    config: PathBuf,
    /// Also read the RGB-D camera (the config's `camera` topics) and send its frames to the
    /// live mapper.
    #[arg(long)]
    camera: bool,
    /// The command limits (`max_v`, `max_w`) beyond which a command is refused.
    #[command(flatten)]
    body: BodyArgs,
}

/// Runs the bridge; with `--camera`, the camera's frames go to the live mapper.
pub fn serve(a: &ServeArgs) -> Result<()> {
    let cfg = BridgeConfig::load(&a.config).map_err(misconfigured)?;
    let body = a.body.load().map_err(misconfigured)?;
    let camera = a.camera;
    let domain = domain_from_env().map_err(misconfigured)?;
    let node = NodeHarness::new(NodeRole::ROS2)?;
    let (bus, names) = (node.bus(), node.names());
    let ports = Ports {
        pose: node.keep_latest(bus.sender(&names.pose())?),
        instruction: bus.sender(&names.instruction())?,
    };
    let velocity_rx = bus.receiver(&names.velocity())?;
    let plan_rx = bus.receiver(&names.plan())?;
    let status_rx = bus.receiver(&names.controller_status())?;
    let mission_rx = bus.receiver(&names.mission())?;
    let instruction_rx = bus.receiver(&names.instruction())?;
    let map_rx = bus.map_receiver(&names.map())?;
    let mut wire = Wire::open(&cfg, domain, camera)?;
    let fd = ForeignFd::new(wire.fd()).context("the DDS poll set has no descriptor")?;
    let dds = node.wake_on_fd(&fd)?;
    let velocity = node.wake_on(&velocity_rx)?;
    let plan = node.wake_on(&plan_rx)?;
    let status = node.wake_on(&status_rx)?;
    let mission = node.wake_on(&mission_rx)?;
    let instruction = node.wake_on(&instruction_rx)?;
    let map = node.wake_on(&map_rx)?;
    let tick = node.every(TICK)?;
    tracing::info!(
        "ros2: DDS domain {domain}; odometry on {}, commands on {}, instructions on {}",
        cfg.topics.odom,
        cfg.topics.cmd_vel,
        cfg.topics.instruction
    );
    if camera {
        let c = &cfg.camera;
        tracing::info!(
            "ros2: camera frames from {} and {} (calibration on {}) go to the mapper",
            c.image,
            c.depth,
            c.camera_info
        );
    }
    let mut b = Bridge::new(cfg, &body, camera);
    let ended = node.run(|wake| -> Result<()> {
        if wake.fired(&dds) {
            b.take_ros(&node, &mut wire, &ports)?;
        }
        // History that reaches a receiver connected after the last send comes without an
        // event: the tick looks too.
        let ticked = wake.fired(&tick);
        if ticked || wake.fired(&instruction) {
            node.take(&instruction_rx, |m| b.mission.instruction(m))?;
        }
        if ticked || wake.fired(&plan) {
            node.take(&plan_rx, |m| b.plan(&wire, m))?;
        }
        if ticked || wake.fired(&status) {
            node.take(&status_rx, |m| b.mission.controller(m))?;
        }
        if ticked || wake.fired(&mission) {
            node.take(&mission_rx, |m| b.mission.supervisor(m))?;
        }
        if ticked || wake.fired(&map) {
            if let Some(Err(e)) = map_rx.peek_latest(|h, p| b.map(&wire, h, p))? {
                node.reject(map_rx.name(), e);
            }
        }
        if wake.fired(&velocity) {
            if let Some(c) = node.latest(&velocity_rx)? {
                let allowed = b.allowed(&node);
                let (out, refused) = b.gate.command(&c, monotonic_ns(), allowed);
                if let Some(why) = refused {
                    node.reject(velocity_rx.name(), why);
                }
                b.send(&wire, out);
            }
        }
        if ticked {
            let out = b.gate.tick(monotonic_ns(), b.allowed(&node));
            b.send(&wire, out);
            b.status(&node, &wire);
        }
        Ok(())
    });
    // Whatever ended the loop, the base gets a zero last.
    b.send(&wire, Out::Zero);
    std::thread::sleep(LINGER);
    tracing::info!(
        "ros2: stopped ({:?}); a zero Twist went out last",
        ended.as_ref().ok()
    );
    ended?;
    Ok(())
}

/// The loop's channels the bridge writes.
struct Ports {
    pose: Rc<Sender<PoseMsg>>,
    instruction: Sender<InstructionMsg>,
}

/// The camera's frames on their way to the mapper.
struct CameraFeed {
    input: CameraInput,
    /// The camera channel's publisher, made for the calibrated size.
    sender: Option<(FrameSender, (u32, u32))>,
    sent: u64,
}

struct Bridge {
    cfg: BridgeConfig,
    stamps: StampLimits,
    localisation: Localisation,
    /// The robot's own transforms (the camera's mount).
    tf_tree: TfTree,
    camera: Option<CameraFeed>,
    gate: CommandGate,
    mission: Mission,
    seq: u64,
    map_seq: Option<u64>,
    /// The status last published and when.
    status: Option<(crate::status::Status, Instant)>,
    said_unlocalised: bool,
}

impl Bridge {
    fn new(cfg: BridgeConfig, body: &Body, camera: bool) -> Self {
        Self {
            stamps: StampLimits::new(cfg.max_future_s, cfg.max_age_s),
            localisation: Localisation::new(cfg.frames.clone()),
            tf_tree: TfTree::default(),
            camera: camera.then(|| CameraFeed {
                input: CameraInput::new(cfg.camera.max_pair_dt_s, cfg.camera.max_rate_hz),
                sender: None,
                sent: 0,
            }),
            gate: CommandGate::new(body.max_v, body.max_w),
            mission: Mission::default(),
            seq: 0,
            map_seq: None,
            status: None,
            said_unlocalised: false,
            cfg,
        }
    }

    /// Whether the loop may move the robot: the supervisor says so and odometry is fresh.
    fn allowed(&self, node: &NodeHarness) -> bool {
        node.supervision() == Supervision::Ready && self.odometry_fresh()
    }

    fn odometry_fresh(&self) -> bool {
        let limit = (self.cfg.odom_timeout_s * 1e9) as u64;
        self.localisation
            .odometry_stamp()
            .is_some_and(|s| monotonic_ns().saturating_sub(s) <= limit)
    }

    /// Everything DDS brought since the last wake-up.
    fn take_ros(&mut self, node: &NodeHarness, wire: &mut Wire, ports: &Ports) -> Result<()> {
        wire.clear();
        let moved = self.take_tf(node, wire);
        if self.take_odometry(node, wire) || moved {
            self.publish_pose(node, ports)?;
        }
        if self.take_instructions(node, wire, ports)? {
            // The user sees `planning` at once, not a tick later.
            self.status(node, wire);
        }
        self.take_camera(node, wire)?;
        Ok(())
    }

    /// The camera's calibration and images; a frame to the mapper when a pair is complete.
    fn take_camera(&mut self, node: &NodeHarness, wire: &Wire) -> Result<()> {
        let (Some(subs), Some(feed)) = (&wire.camera, &mut self.camera) else {
            return Ok(());
        };
        let input = &mut feed.input;
        drain(&subs.info, |m| {
            if let Err(why) = m.and_then(|m| input.info(&m).map_err(|e| e.to_string())) {
                node.reject("camera_info", why);
            }
        });
        drain(&subs.image, |m| {
            if let Err(why) = m.and_then(|m| input.colour(m).map_err(|e| e.to_string())) {
                node.reject("camera.image", why);
            }
        });
        drain(&subs.depth, |m| {
            if let Err(why) = m.and_then(|m| input.depth(m).map_err(|e| e.to_string())) {
                node.reject("camera.depth", why);
            }
        });
        let Some(pair) = input.pair() else {
            return Ok(());
        };
        let placed = camera_pose(
            &self.stamps,
            &self.localisation,
            &self.tf_tree,
            &self.cfg,
            &pair,
        );
        match placed {
            Ok((pose, stamp_ns)) => feed.send(node, &pose, stamp_ns),
            Err(why) => {
                node.reject("camera", why);
                Ok(())
            }
        }
    }

    /// The instructions and goal poses; whether one was taken.
    fn take_instructions(
        &mut self,
        node: &NodeHarness,
        wire: &Wire,
        ports: &Ports,
    ) -> Result<bool> {
        let mut texts = Vec::new();
        drain(&wire.instruction, |m| match m {
            Ok(m) => texts.push(m.data),
            Err(why) => node.reject("instruction", why),
        });
        let mut goals = Vec::new();
        drain(&wire.goal_pose, |m| {
            let goal =
                m.and_then(|m| goal_point(&m, &self.cfg.frames.map).map_err(|e| e.to_string()));
            match goal {
                Ok(g) => goals.push(g),
                Err(why) => node.reject("goal_pose", why),
            }
        });
        let taken = !texts.is_empty() || !goals.is_empty();
        for text in texts {
            self.instruct(node, ports, text.trim(), None)?;
        }
        for goal in goals {
            let [x, y, _] = zup::point(goal);
            let text = format!("go to ({x:.2}, {y:.2}) in {}", self.cfg.frames.map);
            self.instruct(node, ports, &text, Some(goal))?;
        }
        Ok(taken)
    }

    /// The TF messages; whether `map → odom` moved.
    fn take_tf(&mut self, node: &NodeHarness, wire: &Wire) -> bool {
        let mut moved = false;
        let camera = self.camera.is_some();
        for sub in [&wire.tf_static, &wire.tf] {
            drain(sub, |m| {
                let taken = m.and_then(|m| {
                    if camera {
                        self.tf_tree.insert(&m).map_err(|e| e.to_string())?;
                    }
                    self.localisation.tf(&m).map_err(|e| e.to_string())
                });
                match taken {
                    Ok(m) => moved |= m,
                    Err(why) => node.reject("tf", why),
                }
            });
        }
        moved
    }

    /// The odometry messages, each stamped on arrival; whether one was taken.
    fn take_odometry(&mut self, node: &NodeHarness, wire: &Wire) -> bool {
        let mut taken_any = false;
        drain(&wire.odom, |m| {
            let taken = m.and_then(|m| {
                let stamp = self
                    .stamps
                    .to_monotonic(m.header.stamp, wall_ns(), monotonic_ns())
                    .map_err(|e| format!("odometry {e}"))?;
                self.localisation
                    .odometry(&m, stamp)
                    .map_err(|e| e.to_string())
            });
            match taken {
                Ok(()) => taken_any = true,
                Err(why) => node.reject("odom", why),
            }
        });
        taken_any
    }

    fn publish_pose(&mut self, node: &NodeHarness, ports: &Ports) -> Result<()> {
        let Some((pose, stamp)) = self.localisation.pose() else {
            return Ok(());
        };
        if !self.localisation.localised() && !self.said_unlocalised {
            tracing::warn!(
                "ros2: no {} → {} transform on {} yet; taking it as identity",
                self.cfg.frames.map,
                self.cfg.frames.odom,
                self.cfg.topics.tf
            );
            self.said_unlocalised = true;
        }
        self.seq += 1;
        ports.pose.send(PoseMsg::new(&pose, self.seq, stamp))?;
        if node.state() != NodeState::READY {
            tracing::info!("ros2: odometry flows; the bridge is ready");
            node.set_state(NodeState::READY);
        }
        Ok(())
    }

    /// An instruction (or, with `goal`, a goal pose said in words) for the loop.
    fn instruct(
        &mut self,
        node: &NodeHarness,
        ports: &Ports,
        text: &str,
        goal: Option<[f64; 3]>,
    ) -> Result<()> {
        if text.is_empty() {
            node.reject("instruction", "an empty instruction");
            return Ok(());
        }
        let id = navone_ipc::messages::now_ns();
        let msg = match goal {
            Some(g) => InstructionMsg::to_goal(id, text, g),
            None => InstructionMsg::new(id, text),
        };
        match msg {
            Ok(m) => {
                tracing::info!("ros2: instruction: {text}");
                ports.instruction.send(m)?;
                self.mission.instruction(&m);
            }
            Err(e) => node.reject(
                "instruction",
                format!("{e} (at most {MAX_INSTRUCTION_BYTES} bytes)"),
            ),
        }
        Ok(())
    }

    fn send(&self, wire: &Wire, out: Out) {
        let (v, w) = match out {
            Out::Drive { v, w } => (v, w),
            Out::Zero => (0.0, 0.0),
            Out::Nothing => return,
        };
        let twist = Twist {
            linear: [v, 0.0, 0.0].into(),
            angular: [0.0, 0.0, w].into(),
        };
        let sent = match &wire.cmd_vel {
            CmdVel::Twist(p) => p.publish(twist).map_err(|e| format!("{e:?}")),
            CmdVel::Stamped(p) => p
                .publish(TwistStamped {
                    header: Header {
                        stamp: ros_time(wall_ns()),
                        frame_id: BASE_FRAME.into(),
                    },
                    twist,
                })
                .map_err(|e| format!("{e:?}")),
        };
        if let Err(e) = sent {
            tracing::warn!("ros2: cmd_vel not sent: {e}");
        }
    }

    fn plan(&mut self, wire: &Wire, m: &navone_ipc::messages::PlanMsg) {
        self.mission.plan(m);
        let (path, _) = encode::plan(m, wall_ns());
        let goal = PoseStamped {
            header: path.header.clone(),
            pose: navone_recording::ros_msgs::Pose {
                position: zup::point(m.goal).into(),
                orientation: [0.0, 0.0, 0.0, 1.0].into(),
            },
        };
        if let Err(e) = wire.plan.publish(path) {
            tracing::warn!("ros2: plan not sent: {e:?}");
        }
        if let Err(e) = wire.goal.publish(goal) {
            tracing::warn!("ros2: goal not sent: {e:?}");
        }
    }

    fn map(
        &mut self,
        wire: &Wire,
        h: &navone_ipc::messages::MapHeader,
        payload: &[u8],
    ) -> Result<(), navone_ipc::messages::MessageError> {
        if self.map_seq == Some(h.seq) {
            return Ok(());
        }
        let record = encode::map(h, payload, wall_ns())?;
        self.map_seq = Some(h.seq);
        if let Err(e) = wire.map.publish(record.occupancy) {
            tracing::warn!("ros2: map not sent: {e:?}");
        }
        Ok(())
    }

    /// The status, when it changed or a period passed.
    fn status(&mut self, node: &NodeHarness, wire: &Wire) {
        let s = self.mission.status(&Inputs {
            odom_topic: &self.cfg.topics.odom,
            instruction_topic: &self.cfg.topics.instruction,
            odometry: self.odometry_fresh(),
            map: self.map_seq.is_some(),
            localised: self.localisation.localised(),
            pose: self.localisation.pose().map(|(p, _)| p),
            rejected: node.rejected(),
            camera: self
                .camera
                .as_ref()
                .map(|f| (self.cfg.camera.image.as_str(), f.sent)),
        });
        let due = self
            .status
            .as_ref()
            .is_none_or(|(last, at)| *last != s || at.elapsed() >= STATUS_PERIOD);
        if !due {
            return;
        }
        // Each change of state or reason goes to the log too: what the bridge waits for.
        let said = self
            .status
            .as_ref()
            .map(|(l, _)| (l.state, l.reason.as_str()));
        if said != Some((s.state, s.reason.as_str())) {
            tracing::info!(
                "ros2: {}{}{}",
                s.state,
                if s.reason.is_empty() { "" } else { ": " },
                s.reason
            );
        }
        let data = serde_json::to_string(&s).unwrap_or_default();
        if let Err(e) = wire.status.publish(StringMsg { data }) {
            tracing::warn!("ros2: status not sent: {e:?}");
        }
        self.status = Some((s, Instant::now()));
    }
}

/// Where the camera was when it took `pair` (its optical frame in the loop's world), and
/// the frame's monotonic stamp: the odometry at that stamp, the newest `map → odom`, and
/// the mount from TF.
fn camera_pose(
    stamps: &StampLimits,
    localisation: &Localisation,
    tf: &TfTree,
    cfg: &BridgeConfig,
    pair: &Pair,
) -> Result<(navone_runtime::Pose, u64), String> {
    let stamp_ns = stamps
        .to_monotonic(pair.stamp, wall_ns(), monotonic_ns())
        .map_err(|e| format!("camera frame {e}"))?;
    let base = localisation
        .base_at(ros_ns(pair.stamp))
        .map_err(|e| format!("camera frame {e}"))?;
    let mount = tf
        .lookup(&cfg.frames.base, &pair.frame_id)
        .map_err(|e| e.to_string())?;
    let pose = optical_pose(&(base * mount)).ok_or("camera pose is not finite")?;
    Ok((pose, stamp_ns))
}

impl CameraFeed {
    /// The frame last paired, from `pose`, to the mapper (the channel made for the camera's
    /// size on the first frame, and again if the calibration changes size).
    fn send(
        &mut self,
        node: &NodeHarness,
        pose: &navone_runtime::Pose,
        stamp_ns: u64,
    ) -> Result<()> {
        let Some(view) = self.input.view(stamp_ns as f64 * 1e-9, pose) else {
            return Ok(());
        };
        let size = (view.camera.width, view.camera.height);
        let tx = match &self.sender {
            Some((tx, s)) if *s == size => tx,
            _ => {
                let bytes = frame_payload_len(size.0, size.1, false).context("camera size")?;
                let tx = node.bus().frame_sender(&node.names().camera(), bytes)?;
                tracing::info!(
                    "ros2: camera frames ({}×{}) go to the mapper",
                    size.0,
                    size.1
                );
                &self.sender.insert((tx, size)).0
            }
        };
        self.sent += 1;
        if let Err(e) = tx.send_frame(&view, self.sent) {
            tracing::warn!("ros2: camera frame {} not sent: {e}", self.sent);
        }
        Ok(())
    }
}
