//! The messages the processes exchange: fixed-layout `#[repr(C)]` types that iceoryx2 sends
//! without copying. Each type's iceoryx2 type name carries a layout version (`…/v1`), so a
//! process built with another layout refuses to connect instead of reading garbage. Maps are
//! dynamic `[u8]` payloads (RGB, then semantic, then occupancy, row-major) behind a
//! [`MapHeader`]; camera frames likewise (RGB, 16-bit depth, labels) behind a
//! [`FrameHeader`] that carries the intrinsics and the camera pose.

use crate::geometry::Pose;
use crate::map::{MapMeta, TopDownMap};
use crate::rgbd::{FrameView, Intrinsics, RgbdFrame};
use iceoryx2::prelude::ZeroCopySend;
use image::{GrayImage, RgbImage};
use thiserror::Error;

/// Largest number of world waypoints a plan carries.
pub const MAX_WAYPOINTS: usize = 256;
/// Largest instruction, in UTF-8 bytes.
pub const MAX_INSTRUCTION_BYTES: usize = 1024;
/// Longest node name, bytes.
pub const MAX_NODE_NAME: usize = 32;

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
    Map(#[from] crate::map::MapError),
    #[error("camera frame payload is {found} bytes; its {width}×{height} header needs {expected}")]
    FramePayloadSize {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
    #[error("camera frame header is invalid: {0}")]
    FrameHeader(String),
}

/// Nanoseconds since the Unix epoch (every stamp in these messages).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Seconds since the Unix epoch, for stamps compared across processes.
pub fn now_s() -> f64 {
    now_ns() as f64 * 1e-9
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

            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$c => $s,)+
                    _ => "unknown",
                }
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
#[type_name("navone::PoseMsg/v1")]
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
#[type_name("navone::PlanMsg/v1")]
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

/// A velocity command: forward speed and turn rate.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::VelocityMsg/v1")]
#[repr(C)]
pub struct VelocityMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    /// m/s.
    pub v: f64,
    /// rad/s, positive left.
    pub w: f64,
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
#[type_name("navone::ControllerStatusMsg/v1")]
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

/// An instruction in plain language.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("navone::InstructionMsg/v1")]
#[repr(C)]
pub struct InstructionMsg {
    pub stamp_ns: u64,
    pub id: u64,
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
            len: text.len() as u32,
            text: [0; MAX_INSTRUCTION_BYTES],
        };
        msg.text[..text.len()].copy_from_slice(text.as_bytes());
        Ok(msg)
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
    }
}

/// A request to plan again from the current pose.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::ReplanMsg/v1")]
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
        /// Has every input it needs and does its job.
        READY = 1 => "ready",
        STOPPING = 2 => "stopping",
    }
}

/// A node's heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("navone::NodeStatusMsg/v1")]
#[repr(C)]
pub struct NodeStatusMsg {
    pub stamp_ns: u64,
    pub seq: u64,
    pub pid: u32,
    pub state: NodeState,
    pub name: [u8; MAX_NODE_NAME],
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
        };
        msg.name[..name.len()].copy_from_slice(name.as_bytes());
        Ok(msg)
    }
}

/// The user header of a map sample; the payload is `rgb | sem | occ`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::MapHeader/v1")]
#[repr(C)]
pub struct MapHeader {
    pub stamp_ns: u64,
    /// Increases whenever the map changes.
    pub seq: u64,
    pub meters_per_pixel: f64,
    pub origin_x: f64,
    pub origin_z: f64,
    pub floor_y: f64,
    pub width: u32,
    pub height: u32,
}

impl MapHeader {
    pub fn new(meta: &MapMeta, seq: u64) -> Self {
        Self {
            stamp_ns: now_ns(),
            seq,
            meters_per_pixel: meta.meters_per_pixel,
            origin_x: meta.origin_x,
            origin_z: meta.origin_z,
            floor_y: meta.floor_y,
            width: meta.width,
            height: meta.height,
        }
    }

    /// Payload bytes of a map with this header.
    pub fn payload_len(&self) -> usize {
        map_payload_len(self.width, self.height)
    }

    pub fn meta(&self) -> MapMeta {
        MapMeta {
            meters_per_pixel: self.meters_per_pixel,
            origin_x: self.origin_x,
            origin_z: self.origin_z,
            width: self.width,
            height: self.height,
            floor_y: self.floor_y,
        }
    }
}

/// Bytes of a `width × height` map payload (RGB 3 + semantic 1 + occupancy 1 per cell).
pub fn map_payload_len(width: u32, height: u32) -> usize {
    5 * width as usize * height as usize
}

/// Writes `map` as a payload into `out` (exactly [`map_payload_len`] bytes).
pub fn write_map_payload(map: &TopDownMap, out: &mut [u8]) {
    let n = map.width() as usize * map.height() as usize;
    out[..3 * n].copy_from_slice(map.rgb.as_raw());
    out[3 * n..4 * n].copy_from_slice(map.sem.as_raw());
    out[4 * n..5 * n].copy_from_slice(map.occ.as_raw());
}

/// Reads a map back from a header and its payload, validating it.
pub fn read_map_payload(header: &MapHeader, payload: &[u8]) -> Result<TopDownMap, MessageError> {
    let expected = header.payload_len();
    if payload.len() != expected {
        return Err(MessageError::MapPayloadSize {
            width: header.width,
            height: header.height,
            expected,
            found: payload.len(),
        });
    }
    let (w, h) = (header.width, header.height);
    let n = w as usize * h as usize;
    let rgb = RgbImage::from_raw(w, h, payload[..3 * n].to_vec());
    let sem = GrayImage::from_raw(w, h, payload[3 * n..4 * n].to_vec());
    let occ = GrayImage::from_raw(w, h, payload[4 * n..].to_vec());
    match (rgb, sem, occ) {
        (Some(rgb), Some(sem), Some(occ)) => Ok(TopDownMap::new(header.meta(), rgb, sem, occ)?),
        _ => Err(MessageError::MapPayloadSize {
            width: w,
            height: h,
            expected,
            found: payload.len(),
        }),
    }
}

/// The user header of a camera-frame sample; the payload is `rgb | depth (u16 LE, scaled
/// by depth_scale) | labels (when has_labels)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::FrameHeader/v1")]
#[repr(C)]
pub struct FrameHeader {
    pub stamp_ns: u64,
    pub seq: u64,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub depth_scale: f64,
    pub position: [f64; 3],
    /// `[x, y, z, w]`.
    pub rotation: [f64; 4],
    pub width: u32,
    pub height: u32,
    pub has_labels: u32,
    pub _pad: u32,
}

/// Bytes of a camera-frame payload.
pub fn frame_payload_len(width: u32, height: u32, labels: bool) -> usize {
    (3 + 2 + labels as usize) * width as usize * height as usize
}

impl FrameHeader {
    pub fn new(f: &FrameView, seq: u64) -> Self {
        let c = f.camera;
        Self {
            stamp_ns: (f.t * 1e9).round() as u64,
            seq,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            depth_scale: c.depth_scale,
            position: f.pose.position_xyz(),
            rotation: f.pose.rotation_xyzw(),
            width: c.width,
            height: c.height,
            has_labels: f.labels.is_some() as u32,
            _pad: 0,
        }
    }

    pub fn payload_len(&self) -> usize {
        frame_payload_len(self.width, self.height, self.has_labels != 0)
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            depth_scale: self.depth_scale,
        }
    }
}

/// Writes a frame into `out` (exactly [`FrameHeader::payload_len`] bytes).
pub fn write_frame_payload(f: &FrameView, out: &mut [u8]) {
    let n = f.rgb.as_raw().len() / 3;
    out[..3 * n].copy_from_slice(f.rgb.as_raw());
    let scale = f.camera.depth_scale as f32;
    for (o, &d) in out[3 * n..5 * n].chunks_exact_mut(2).zip(f.depth) {
        let v = (d * scale).round().clamp(0.0, u16::MAX as f32) as u16;
        o.copy_from_slice(&v.to_le_bytes());
    }
    if let Some(l) = f.labels {
        out[5 * n..6 * n].copy_from_slice(l.as_raw());
    }
}

/// A received camera frame, decoded.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    pub stamp_ns: u64,
    pub seq: u64,
    pub camera: Intrinsics,
    /// `t` is the stamp in seconds.
    pub frame: RgbdFrame,
}

impl CameraFrame {
    pub fn view(&self) -> FrameView<'_> {
        self.frame.view(&self.camera)
    }
}

/// Decodes and validates a camera frame.
pub fn read_frame_payload(h: &FrameHeader, payload: &[u8]) -> Result<CameraFrame, MessageError> {
    let camera = h.intrinsics();
    camera.validate().map_err(MessageError::FrameHeader)?;
    let pose = Pose::from_r2r(h.position, h.rotation)
        .ok_or_else(|| MessageError::FrameHeader("the pose is not finite".into()))?;
    let expected = h.payload_len();
    let size_err = || MessageError::FramePayloadSize {
        width: h.width,
        height: h.height,
        expected,
        found: payload.len(),
    };
    if payload.len() != expected {
        return Err(size_err());
    }
    let n = (h.width * h.height) as usize;
    let rgb =
        RgbImage::from_raw(h.width, h.height, payload[..3 * n].to_vec()).ok_or_else(size_err)?;
    let k = 1.0 / h.depth_scale as f32;
    let depth = payload[3 * n..5 * n]
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]) as f32 * k)
        .collect();
    let labels = if h.has_labels != 0 {
        Some(
            GrayImage::from_raw(h.width, h.height, payload[5 * n..].to_vec())
                .ok_or_else(size_err)?,
        )
    } else {
        None
    };
    Ok(CameraFrame {
        stamp_ns: h.stamp_ns,
        seq: h.seq,
        camera,
        frame: RgbdFrame {
            t: h.stamp_ns as f64 * 1e-9,
            rgb,
            depth,
            labels,
            pose,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_frame_round_trips_through_its_payload() {
        let camera = Intrinsics::from_hfov(4, 3, 90.0);
        let pose = Pose::from_yaw(1.0, 1.25, -2.0, 0.3);
        let rgb = RgbImage::from_fn(4, 3, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let depth: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
        let labels = GrayImage::from_fn(4, 3, |x, _| image::Luma([x as u8 + 1]));
        let view = FrameView {
            t: 42e-9,
            camera: &camera,
            pose: &pose,
            rgb: &rgb,
            depth: &depth,
            labels: Some(&labels),
        };
        let h = FrameHeader::new(&view, 9);
        let mut bytes = vec![0u8; h.payload_len()];
        write_frame_payload(&view, &mut bytes);
        let f = read_frame_payload(&h, &bytes).unwrap();
        assert_eq!((f.seq, f.stamp_ns), (9, 42));
        assert_eq!(f.camera, camera);
        let f = f.frame;
        assert_eq!(f.rgb, rgb);
        assert_eq!(f.labels.unwrap(), labels);
        assert!(f
            .depth
            .iter()
            .zip(&depth)
            .all(|(a, b)| (a - b).abs() < 1e-3));
        assert!((f.pose.position - pose.position).norm() < 1e-12);
        let err = read_frame_payload(&h, &bytes[1..]).unwrap_err().to_string();
        assert!(err.contains("4×3") && err.contains("needs 72"), "{err}");
    }

    #[test]
    fn instruction_round_trips_and_refuses_overlong_text() {
        let m = InstructionMsg::new(3, "go to the fridge, then stop").unwrap();
        assert_eq!(m.text().unwrap(), "go to the fridge, then stop");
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
    fn map_payload_round_trips_and_wrong_size_is_refused() {
        let meta = MapMeta {
            meters_per_pixel: 0.05,
            origin_x: -1.0,
            origin_z: 2.0,
            width: 3,
            height: 2,
            floor_y: 0.0,
        };
        let rgb = RgbImage::from_fn(3, 2, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let sem = GrayImage::from_fn(3, 2, |x, _| image::Luma([if x == 0 { 1 } else { 2 }]));
        let occ = GrayImage::from_fn(3, 2, |x, _| image::Luma([if x == 0 { 0 } else { 255 }]));
        let map = TopDownMap::new(meta, rgb, sem, occ).unwrap();
        let header = MapHeader::new(&meta, 4);
        let mut buf = vec![0u8; header.payload_len()];
        write_map_payload(&map, &mut buf);
        let back = read_map_payload(&header, &buf).unwrap();
        assert_eq!(back.rgb, map.rgb);
        assert_eq!(back.sem, map.sem);
        assert_eq!(back.occ, map.occ);
        assert_eq!(back.meta, meta);
        assert!(matches!(
            read_map_payload(&header, &buf[1..]),
            Err(MessageError::MapPayloadSize { .. })
        ));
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
