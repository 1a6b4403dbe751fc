//! The messages the processes exchange: fixed-layout `#[repr(C)]` types that iceoryx2 sends
//! without copying. Each type's iceoryx2 type name carries a layout version (`…/v2`), so a
//! process built with another layout refuses to connect instead of reading garbage. Maps
//! ([`map`]) and camera frames ([`frame`]) are dynamic `[u8]` payloads behind a header.
//! Every stamp is `CLOCK_MONOTONIC` ([`navone_runtime::clock`]). Everything read from shared memory
//! comes from another process: [`Validate`] checks a message before a node uses it.

mod frame;
pub mod layout;
mod map;
mod validate;

pub use frame::{
    frame_layers, frame_payload_len, read_frame_payload, write_frame_payload, CameraFrame,
    FrameHeader, FrameLayers, MAX_FRAME_SIDE,
};
pub use map::{
    map_layers, map_payload_len, read_map_payload, write_map_payload, MapHeader, MAX_MAP_SIDE,
};
pub use validate::Validate;

use iceoryx2::prelude::ZeroCopySend;
use navone_runtime::geometry::Pose;
use thiserror::Error;

/// Largest number of world waypoints a plan carries.
pub const MAX_WAYPOINTS: usize = 256;
/// Largest instruction, in UTF-8 bytes.
pub const MAX_INSTRUCTION_BYTES: usize = 1024;
/// Longest node name, bytes.
pub const MAX_NODE_NAME: usize = 32;
/// Channels whose rejected messages a heartbeat counts one by one.
pub const REJECT_SLOTS: usize = 6;
/// Longest channel name in a heartbeat's rejection counts, bytes.
pub const MAX_CHANNEL_NAME: usize = 24;

#[derive(Debug, Error, PartialEq)]
pub enum MessageError {
    #[error("instruction is {len} bytes; at most {MAX_INSTRUCTION_BYTES} fit in a message")]
    InstructionTooLong { len: usize },
    #[error("instruction is not valid UTF-8")]
    InstructionNotUtf8,
    #[error("plan has {len} waypoints; at most {MAX_WAYPOINTS} fit in a message")]
    TooManyWaypoints { len: usize },
    #[error("node name {name:?} is longer than {MAX_NODE_NAME} bytes")]
    NodeNameTooLong { name: String },
    #[error("map payload is {found} bytes; a {width}×{height} map needs {expected}")]
    MapPayloadSize {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
    #[error("map in the message is invalid: {0}")]
    Map(#[from] navone_runtime::map::MapError),
    #[error("camera frame payload is {found} bytes; its {width}×{height} header needs {expected}")]
    FramePayloadSize {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
    #[error("{what}: {problem}")]
    Invalid { what: &'static str, problem: String },
    #[error("{what} is not finite")]
    NotFinite { what: &'static str },
    #[error("{what} is stamped {ahead_ms:.1} ms in the future")]
    FromTheFuture { what: &'static str, ahead_ms: f64 },
    #[error("{what} {value} is not a known code")]
    UnknownCode { what: &'static str, value: u32 },
}

/// `CLOCK_MONOTONIC` in nanoseconds: every stamp in these messages.
pub fn now_ns() -> u64 {
    navone_runtime::clock::monotonic_ns()
}

/// `CLOCK_MONOTONIC` in seconds.
pub fn now_s() -> f64 {
    navone_runtime::clock::monotonic_s()
}

/// Defines a wire code: a `#[repr(transparent)]` `u32` newtype with named constants and a
/// `name()`, so that a field of one code cannot be given a value of another while the
/// message layout stays a plain `u32`. A value no constant names is `unknown`.
macro_rules! wire_code {
    ($(#[$doc:meta])* $ty:ident { $($(#[$cdoc:meta])* $c:ident = $v:literal => $s:literal),+ $(,)? }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        #[repr(transparent)]
        pub struct $ty(pub u32);

        // SAFETY: a plain `u32` (repr(transparent)): no pointers, every bit pattern valid.
        unsafe impl ZeroCopySend for $ty {}

        impl $ty {
            $($(#[$cdoc])* pub const $c: Self = Self($v);)+

            /// Every code's name and value.
            pub const NAMES: &'static [(&'static str, u32)] = &[$(($s, $v)),+];

            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$c => $s,)+
                    _ => "unknown",
                }
            }

            /// Whether a constant names this value.
            pub fn is_known(self) -> bool {
                matches!(self, $(Self::$c)|+)
            }
        }
    };
}

wire_code! {
    /// Which frame a pose is expressed in.
    PoseFrame {
        /// The map's world frame (what the planner and controller use).
        WORLD = 0 => "world",
        /// Odometry: continuous but drifting.
        ODOM = 1 => "odom",
    }
}

/// A robot pose.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::PoseMsg/v2")]
#[repr(C)]
pub struct PoseMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    /// `[x, y, z]`, metres.
    pub position: [f64; 3],
    /// `[x, y, z, w]`.
    pub orientation: [f64; 4],
    pub frame: PoseFrame,
    pub _pad: u32,
}

impl PoseMsg {
    pub fn new(pose: &Pose, seq: u64, stamp_ns: u64) -> Self {
        Self {
            stamp_ns,
            seq,
            position: pose.position_xyz(),
            orientation: pose.rotation_xyzw(),
            frame: PoseFrame::WORLD,
            _pad: 0,
        }
    }

    /// The pose, or `None` if the quaternion is degenerate.
    pub fn pose(&self) -> Option<Pose> {
        Pose::from_r2r(self.position, self.orientation)
    }
}

wire_code! {
    /// Which kind of planning produced a plan or a replan request asks for.
    PlanKind {
        /// The network ran on the instruction, the map and the pose.
        NETWORK = 0 => "network",
        /// A* re-ran from the current pose to the predicted goal on cached probability maps.
        REEXTRACT = 1 => "reextract",
        /// A plan to an exploration target (`navone-planner serve --planner frontier`): at
        /// its end the controller turns once round on the spot, then reports `reached`.
        EXPLORE = 2 => "explore",
        /// Exploration is over: one waypoint, where the robot is; nothing more to drive.
        EXPLORED = 3 => "explored",
        /// A* from the pose to a goal the instruction gave as a point (no network).
        GOAL = 4 => "goal",
    }
}

impl PlanKind {
    /// Of two requested kinds, the one that does more: the network wins.
    pub fn stronger(self, other: Self) -> Self {
        if self == Self::NETWORK || other == Self::NETWORK {
            Self::NETWORK
        } else {
            self
        }
    }
}

/// A plan: world waypoints `(x, z)` from the pose it was made at to the predicted goal.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("navone::PlanMsg/v2")]
#[repr(C)]
pub struct PlanMsg {
    pub stamp_ns: u64,
    /// Increases with every plan the planner publishes.
    pub id: u64,
    /// The instruction it answers.
    pub instruction_id: u64,
    /// Sequence number of the map it was made on.
    pub map_seq: u64,
    /// The replan request it answers (0 for the first plan of an instruction).
    pub request_id: u64,
    /// The predicted goal `[x, y, z]`.
    pub goal: [f64; 3],
    /// Planning time, ms (network and extraction).
    pub plan_ms: f64,
    pub kind: PlanKind,
    pub len: u32,
    pub waypoints: [[f64; 2]; MAX_WAYPOINTS],
}

impl PlanMsg {
    /// A plan from `[x, y, z]` waypoints; refused if there are more than [`MAX_WAYPOINTS`].
    pub fn new(waypoints: &[[f64; 3]]) -> Result<Self, MessageError> {
        if waypoints.len() > MAX_WAYPOINTS {
            return Err(MessageError::TooManyWaypoints {
                len: waypoints.len(),
            });
        }
        let mut msg = Self {
            stamp_ns: now_ns(),
            id: 0,
            instruction_id: 0,
            map_seq: 0,
            request_id: 0,
            goal: waypoints.last().copied().unwrap_or_default(),
            plan_ms: 0.0,
            kind: PlanKind::NETWORK,
            len: waypoints.len() as u32,
            waypoints: [[0.0; 2]; MAX_WAYPOINTS],
        };
        for (dst, w) in msg.waypoints.iter_mut().zip(waypoints) {
            *dst = [w[0], w[2]];
        }
        Ok(msg)
    }

    pub fn waypoints(&self) -> &[[f64; 2]] {
        &self.waypoints[..(self.len as usize).min(MAX_WAYPOINTS)]
    }

    /// Writes the waypoints as `[x, y, z]` into `out` (cleared first), with `y` the goal's.
    pub fn waypoints_xyz(&self, out: &mut Vec<[f64; 3]>) {
        out.clear();
        out.extend(self.waypoints().iter().map(|w| [w[0], self.goal[1], w[1]]));
    }
}

/// A velocity command: forward speed and turn rate, to be applied until its deadline.
///
/// A robot base driver applies a command only while its own `CLOCK_MONOTONIC` is before
/// `deadline_ns` and stops the robot when no command holds; a command whose deadline lies
/// further ahead than the driver allows (the simulated robot: 1 s) is refused. So a robot
/// whose controller dies, hangs or loses its link stops on its own within one deadline.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::VelocityMsg/v2")]
#[repr(C)]
pub struct VelocityMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    /// m/s.
    pub v: f64,
    /// rad/s, positive left.
    pub w: f64,
    /// `CLOCK_MONOTONIC` after which the command no longer holds, ns.
    pub deadline_ns: u64,
}

wire_code! {
    /// What the controller is doing ([`ControllerStatusMsg::state`]).
    ControllerState {
        FOLLOWING = 0 => "following",
        REACHED = 1 => "reached",
        BLOCKED = 2 => "blocked",
        STOPPED = 3 => "stopped",
    }
}

/// What the controller is doing, published every control step.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::ControllerStatusMsg/v2")]
#[repr(C)]
pub struct ControllerStatusMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    /// The plan being followed (0 for none).
    pub plan_id: u64,
    /// Distance from the robot to the plan, m.
    pub cross_track_m: f64,
    /// Arc length of the plan covered, m.
    pub progress_m: f64,
    pub plan_length_m: f64,
    pub state: ControllerState,
    /// Why it is blocked or stopped, as a short ASCII code (`no_plan`, `stale_pose`, …).
    pub reason: [u8; 24],
    pub _pad: u32,
}

impl ControllerStatusMsg {
    pub fn set_reason(&mut self, reason: &str) {
        self.reason = [0; 24];
        let n = reason.len().min(24);
        self.reason[..n].copy_from_slice(&reason.as_bytes()[..n]);
    }

    pub fn reason(&self) -> &str {
        text_of(&self.reason)
    }
}

/// A UTF-8 string held in a zero-padded byte array.
fn text_of(bytes: &[u8]) -> &str {
    let n = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    std::str::from_utf8(&bytes[..n]).unwrap_or("")
}

/// An instruction in plain language, or a goal to drive to without language (what a ROS 2
/// user's "2D Goal Pose" sends): then `has_goal` is 1, `goal` is the world point and the
/// text says it in words for the logs.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("navone::InstructionMsg/v4")]
#[repr(C)]
pub struct InstructionMsg {
    pub stamp_ns: u64,
    pub id: u64,
    /// `[x, y, z]`, world frame, when `has_goal` is 1.
    pub goal: [f64; 3],
    pub has_goal: u32,
    pub len: u32,
    pub text: [u8; MAX_INSTRUCTION_BYTES],
}

impl InstructionMsg {
    /// Refuses a text longer than [`MAX_INSTRUCTION_BYTES`] rather than cutting it.
    pub fn new(id: u64, text: &str) -> Result<Self, MessageError> {
        if text.len() > MAX_INSTRUCTION_BYTES {
            return Err(MessageError::InstructionTooLong { len: text.len() });
        }
        let mut msg = Self {
            stamp_ns: now_ns(),
            id,
            goal: [0.0; 3],
            has_goal: 0,
            len: text.len() as u32,
            text: [0; MAX_INSTRUCTION_BYTES],
        };
        msg.text[..text.len()].copy_from_slice(text.as_bytes());
        Ok(msg)
    }

    /// A goal to drive to, with `text` saying so for the logs.
    pub fn to_goal(id: u64, text: &str, goal: [f64; 3]) -> Result<Self, MessageError> {
        let mut msg = Self::new(id, text)?;
        (msg.goal, msg.has_goal) = (goal, 1);
        Ok(msg)
    }

    /// The goal, when this is a goal and not words.
    pub fn goal(&self) -> Option<[f64; 3]> {
        (self.has_goal == 1).then_some(self.goal)
    }

    pub fn text(&self) -> Result<&str, MessageError> {
        let n = (self.len as usize).min(MAX_INSTRUCTION_BYTES);
        std::str::from_utf8(&self.text[..n]).map_err(|_| MessageError::InstructionNotUtf8)
    }
}

wire_code! {
    /// Why a plan was asked for ([`ReplanMsg::reason`]).
    ReplanReason {
        CROSS_TRACK = 0 => "cross_track",
        NO_PROGRESS = 1 => "no_progress",
        BLOCKED = 2 => "blocked",
        MAP_UPDATE = 3 => "map_update",
        PERIODIC = 4 => "periodic",
        /// Not a replan: the first plan for a new instruction.
        INSTRUCTION = 5 => "instruction",
        /// The controller reached an exploration target (and looked around there): the
        /// explorer's next target, please.
        ARRIVED = 6 => "arrived",
    }
}

/// A request to plan again from the current pose.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::ReplanMsg/v2")]
#[repr(C)]
pub struct ReplanMsg {
    pub stamp_ns: u64,
    pub id: u64,
    pub instruction_id: u64,
    pub reason: ReplanReason,
    /// The kind asked for; the planner runs the network anyway when the map changed since
    /// its cached prediction.
    pub kind: PlanKind,
}

wire_code! {
    /// A node's life-cycle state ([`NodeStatusMsg::state`]).
    NodeState {
        STARTING = 0 => "starting",
        /// Has every input it needs and does its job. For the supervisor: every node of the
        /// loop is up and the mission runs; the controller may move the robot.
        READY = 1 => "ready",
        STOPPING = 2 => "stopping",
        /// The supervisor only: a node of the loop is down or not answering; the robot
        /// holds still until it is back.
        HOLDING = 3 => "holding",
    }
}

/// Messages of one channel a node rejected (a part of [`NodeStatusMsg`], named like the
/// messages rather than by its Rust path, which moves with the code).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::RejectCount/v1")]
#[repr(C)]
pub struct RejectCount {
    pub count: u64,
    /// The channel's topic (`map`, `cmd_vel`, …), zero-padded.
    pub channel: [u8; MAX_CHANNEL_NAME],
}

impl RejectCount {
    pub fn channel(&self) -> &str {
        text_of(&self.channel)
    }
}

/// A node's heartbeat: its life-cycle state, how many messages it rejected (in all, and
/// per channel for the first [`REJECT_SLOTS`] channels), and since when its worker has been
/// busy on its current job.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::NodeStatusMsg/v3")]
#[repr(C)]
pub struct NodeStatusMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    pub pid: u32,
    pub state: NodeState,
    pub name: [u8; MAX_NODE_NAME],
    /// `CLOCK_MONOTONIC` at which the worker took its current job; 0 while it is idle (or
    /// the node has no worker).
    pub busy_since_ns: u64,
    /// Inputs the node took in and let go unprocessed because it was behind (the live
    /// mapper's camera frames while its worker is busy), since it started.
    pub dropped: u64,
    pub rejected: u64,
    pub rejected_by: [RejectCount; REJECT_SLOTS],
}

impl NodeStatusMsg {
    pub fn new(name: &str, state: NodeState, seq: u64) -> Result<Self, MessageError> {
        if name.len() > MAX_NODE_NAME {
            return Err(MessageError::NodeNameTooLong { name: name.into() });
        }
        let mut msg = Self {
            stamp_ns: now_ns(),
            seq,
            pid: std::process::id(),
            state,
            name: [0; MAX_NODE_NAME],
            busy_since_ns: 0,
            dropped: 0,
            rejected: 0,
            rejected_by: [RejectCount::default(); REJECT_SLOTS],
        };
        msg.name[..name.len()].copy_from_slice(name.as_bytes());
        Ok(msg)
    }

    pub fn name(&self) -> &str {
        text_of(&self.name)
    }
}

wire_code! {
    /// Where the supervisor's mission stands ([`MissionStatusMsg::state`]).
    MissionState {
        /// No mission runs: the loop starts, or (a serving launch) waits for an instruction.
        WAITING = 0 => "waiting",
        RUNNING = 1 => "running",
        REACHED = 2 => "reached",
        FAILED = 3 => "failed",
        /// Ended by a signal, an error or a node that could not be brought back.
        ABORTED = 4 => "aborted",
    }
}

/// Longest mission status reason, bytes.
pub const MAX_REASON: usize = 160;

/// The supervisor's mission: published when it changes and once a second, so that clients
/// (the ROS 2 bridge's `/navone/status`) know how the last instruction ended.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::MissionStatusMsg/v1")]
#[repr(C)]
pub struct MissionStatusMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    /// The instruction the mission runs or ran (0 before the first).
    pub instruction_id: u64,
    /// Missions ended since the launch.
    pub finished: u64,
    /// The robot's distance to the episode's goal, m; NaN where no goal is known.
    pub goal_distance_m: f64,
    pub state: MissionState,
    pub reason_len: u32,
    /// Why it ended, or what it waits for: UTF-8, `reason_len` bytes.
    pub reason: [u8; MAX_REASON],
}

impl MissionStatusMsg {
    /// A status; a longer reason is cut at a character boundary.
    pub fn new(state: MissionState, instruction_id: u64, reason: &str) -> Self {
        let mut n = reason.len().min(MAX_REASON);
        while !reason.is_char_boundary(n) {
            n -= 1;
        }
        let mut msg = Self {
            stamp_ns: now_ns(),
            seq: 0,
            instruction_id,
            finished: 0,
            goal_distance_m: f64::NAN,
            state,
            reason_len: n as u32,
            reason: [0; MAX_REASON],
        };
        msg.reason[..n].copy_from_slice(&reason.as_bytes()[..n]);
        msg
    }

    pub fn reason(&self) -> Result<&str, MessageError> {
        let n = (self.reason_len as usize).min(MAX_REASON);
        std::str::from_utf8(&self.reason[..n]).map_err(|_| MessageError::Invalid {
            what: "mission status reason",
            problem: "not UTF-8".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instruction_round_trips_and_refuses_overlong_text() {
        let m = InstructionMsg::new(3, "go to the fridge, then stop").unwrap();
        assert_eq!(m.text().unwrap(), "go to the fridge, then stop");
        assert_eq!(m.goal(), None);
        let g = InstructionMsg::to_goal(4, "go to (1.0, 2.0)", [2.0, 0.0, -1.0]).unwrap();
        assert_eq!(
            (g.goal(), g.text().unwrap()),
            (Some([2.0, 0.0, -1.0]), "go to (1.0, 2.0)")
        );
        let long = "a".repeat(MAX_INSTRUCTION_BYTES + 1);
        assert_eq!(
            InstructionMsg::new(1, &long).unwrap_err(),
            MessageError::InstructionTooLong {
                len: MAX_INSTRUCTION_BYTES + 1
            }
        );
    }

    #[test]
    fn plan_keeps_waypoints_and_refuses_too_many() {
        let pts = [[0.0, 0.1, 1.0], [2.0, 0.1, 3.0]];
        let p = PlanMsg::new(&pts).unwrap();
        assert_eq!(p.waypoints(), &[[0.0, 1.0], [2.0, 3.0]]);
        let mut back = Vec::new();
        p.waypoints_xyz(&mut back);
        assert_eq!(back, pts.to_vec());
        let many = vec![[0.0; 3]; MAX_WAYPOINTS + 1];
        assert!(matches!(
            PlanMsg::new(&many),
            Err(MessageError::TooManyWaypoints { .. })
        ));
    }

    #[test]
    fn a_mission_reason_is_cut_at_a_character_boundary() {
        let m = MissionStatusMsg::new(MissionState::FAILED, 4, &"é".repeat(100));
        assert_eq!(m.reason().unwrap(), "é".repeat(MAX_REASON / 2));
        let m = MissionStatusMsg::new(MissionState::REACHED, 4, "reached the goal");
        assert_eq!(
            (m.reason().unwrap(), m.state.name()),
            ("reached the goal", "reached")
        );
    }

    #[test]
    fn controller_reason_is_cut_to_its_field() {
        let mut s = ControllerStatusMsg::default();
        s.set_reason("stale_pose");
        assert_eq!(s.reason(), "stale_pose");
        s.set_reason("a_reason_that_is_much_longer_than_the_field");
        assert_eq!(s.reason().len(), 24);
    }
}
