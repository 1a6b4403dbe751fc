//! A loop's recording as a ROS 2 bag: the ROS 2 message structs (the bridge's too), their CDR,
//! the MCAP writer's topics and schemas, the readers, and the frame change to ROS's Z up.
//! It stands on the message layouts (`navone-ipc`); it must not depend on a node or the supervisor.
//!
//! The supervisor writes it and the simulated robot replays it: a rosbag2 folder
//! (`metadata.yaml` beside one MCAP file with the `ros2` profile, zstd chunks), so that
//! `ros2 bag play` replays it into a ROS 2 system and Foxglove draws it without set-up. Every
//! channel is a topic of a standard ROS 2 type where one fits ([`TOPICS`]), CDR-encoded, with
//! its `ros2msg` schema ([`schemas`]); the rest are `navone_msgs` types whose definitions
//! travel the same way. Positions are in ROS's Z-up frame ([`zup`]); `map` is the world
//! frame, `base_link` the robot and `camera_optical` the camera.

pub mod bag;
mod control;
pub mod encode;
mod read;
pub mod ros_msgs;
pub mod schemas;
pub mod zup;

pub use control::{read_control, Logged, RecordedPlan, Seen};
pub use read::read_poses;
use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RecordingError {
    #[error("recording {path}: {detail}")]
    Mcap { path: PathBuf, detail: String },
}

/// A recorded topic: its name, ROS 2 type and whether a late subscriber gets the last
/// message (`transient_local` durability, as a map server offers its map).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    pub name: &'static str,
    pub ty: &'static str,
    pub latched: bool,
}

const fn topic(name: &'static str, ty: &'static str, latched: bool) -> Topic {
    Topic { name, ty, latched }
}

pub const POSE: Topic = topic("/pose", "geometry_msgs/msg/PoseStamped", false);
/// `map → base_link` with every pose, `map → camera_optical` with every camera frame.
pub const TF: Topic = topic("/tf", "tf2_msgs/msg/TFMessage", false);
pub const PLAN: Topic = topic("/plan", "nav_msgs/msg/Path", true);
pub const PLAN_INFO: Topic = topic("/plan_info", "navone_msgs/msg/PlanInfo", true);
pub const VELOCITY: Topic = topic("/cmd_vel", "geometry_msgs/msg/TwistStamped", false);
pub const CONTROLLER_STATUS: Topic = topic(
    "/controller_status",
    "navone_msgs/msg/ControllerStatus",
    false,
);
pub const INSTRUCTION: Topic = topic("/instruction", "navone_msgs/msg/Instruction", true);
pub const REPLAN: Topic = topic("/replan", "navone_msgs/msg/Replan", false);
/// Every node's heartbeat (and the supervisor's), the node named in the message.
pub const HEARTBEAT: Topic = topic("/heartbeat", "navone_msgs/msg/Heartbeat", false);
pub const MAP: Topic = topic("/map", "nav_msgs/msg/OccupancyGrid", true);
/// The map's RGB layer, rows as in the scene folder's `rgb.png`.
pub const MAP_RGB: Topic = topic("/map/rgb", "sensor_msgs/msg/Image", true);
/// The map's semantic layer (`mono8` category ids), rows as in `sem.png`.
pub const MAP_SEMANTIC: Topic = topic("/map/semantic", "sensor_msgs/msg/Image", true);
pub const CAMERA_IMAGE: Topic = topic("/camera/image", "sensor_msgs/msg/Image", false);
/// Depth in metres (`32FC1`); 0 where the camera saw nothing.
pub const CAMERA_DEPTH: Topic = topic("/camera/depth", "sensor_msgs/msg/Image", false);
/// Per-pixel category ids (`mono8`), when the camera sends labels.
pub const CAMERA_LABELS: Topic = topic("/camera/labels", "sensor_msgs/msg/Image", false);
pub const CAMERA_INFO: Topic = topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo", false);

/// Every topic of a recording without the camera.
pub const TOPICS: [Topic; 12] = [
    POSE,
    TF,
    PLAN,
    PLAN_INFO,
    VELOCITY,
    CONTROLLER_STATUS,
    INSTRUCTION,
    REPLAN,
    HEARTBEAT,
    MAP,
    MAP_RGB,
    MAP_SEMANTIC,
];

/// The camera's topics, recorded unless a launch config leaves the camera out.
pub const CAMERA_TOPICS: [Topic; 4] = [CAMERA_IMAGE, CAMERA_DEPTH, CAMERA_LABELS, CAMERA_INFO];

/// The world frame.
pub const MAP_FRAME: &str = "map";
/// The robot's body frame.
pub const BASE_FRAME: &str = "base_link";
/// The camera's optical frame (X right, Y down, Z forward).
pub const CAMERA_FRAME: &str = "camera_optical";
