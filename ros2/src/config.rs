//! The bridge's settings (`configs/ros2.ron`): the ROS 2 topic of each stream, the frames of
//! the robot's TF tree, the command message type, and the limits by which input is judged.
//! Every field has the default a Nav2 robot expects, so an empty `()` file is a whole config.

use navone_runtime::ron_file::{read_ron, RonFileError};
use serde::Deserialize;
use std::path::Path;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] RonFileError),
    #[error("{path}: {field} {value:?}: {expected}")]
    Field {
        path: String,
        field: &'static str,
        value: String,
        expected: &'static str,
    },
}

/// The ROS 2 topic names, as `ros2 topic list` shows them.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Topics {
    /// In: `nav_msgs/Odometry`, `odom → base_link`.
    pub odom: String,
    /// In: `tf2_msgs/TFMessage`, where the localiser's `map → odom` comes from.
    pub tf: String,
    pub tf_static: String,
    /// In: `std_msgs/String`, one instruction a message.
    pub instruction: String,
    /// In: `geometry_msgs/PoseStamped` in the map frame (RViz's "2D Goal Pose"): drive
    /// there without language.
    pub goal_pose: String,
    /// Out: `geometry_msgs/Twist` (or `TwistStamped`, see [`BridgeConfig::cmd_vel_stamped`]).
    pub cmd_vel: String,
    /// Out: `nav_msgs/OccupancyGrid` (transient local).
    pub map: String,
    /// Out: `nav_msgs/Path`.
    pub plan: String,
    /// Out: `geometry_msgs/PoseStamped`, the predicted goal.
    pub goal: String,
    /// Out: `std_msgs/String`, one JSON object.
    pub status: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            odom: "/odom".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            instruction: "/navone/instruction".into(),
            goal_pose: "/goal_pose".into(),
            cmd_vel: "/cmd_vel".into(),
            map: "/map".into(),
            plan: "/navone/plan".into(),
            goal: "/navone/goal".into(),
            status: "/navone/status".into(),
        }
    }
}

/// The frames of REP 105.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Frames {
    pub map: String,
    pub odom: String,
    pub base: String,
}

impl Default for Frames {
    fn default() -> Self {
        Self {
            map: "map".into(),
            odom: "odom".into(),
            base: "base_link".into(),
        }
    }
}

/// An RGB-D camera whose frames go to the live mapper: a colour image, its calibration and a
/// depth image registered to it (same size and stamp, as RealSense's `aligned_depth_to_color`
/// and OAK's `stereo/depth` aligned to RGB give). The camera's pose comes from TF, the
/// colour image's frame to the robot's base (usually on `/tf_static`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CameraTopics {
    /// In: `sensor_msgs/Image`, `rgb8` or `bgr8` (rectified).
    pub image: String,
    /// In: `sensor_msgs/CameraInfo` of the colour image (its `k` is taken).
    pub camera_info: String,
    /// In: `sensor_msgs/Image`, `16UC1` (mm) or `32FC1` (m), registered to the colour image.
    pub depth: String,
    /// Colour and depth stamps further apart than this are not one frame, s.
    pub max_pair_dt_s: f64,
    /// At most about this many frames a second go to the mapper, Hz: a frame stamped less
    /// than 0.8 / this after the last one is skipped (the mapper needs a few a second).
    pub max_rate_hz: f64,
}

impl Default for CameraTopics {
    fn default() -> Self {
        Self {
            image: "/camera/color/image_raw".into(),
            camera_info: "/camera/color/camera_info".into(),
            depth: "/camera/aligned_depth_to_color/image_raw".into(),
            max_pair_dt_s: 0.02,
            max_rate_hz: 10.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub topics: Topics,
    pub frames: Frames,
    /// The RGB-D camera's topics (RealSense's names by default), read when the bridge
    /// runs with `--camera` (a launch whose live mapper builds the map from it).
    pub camera: CameraTopics,
    /// Publish `geometry_msgs/TwistStamped` on `cmd_vel` (Jazzy's `diff_drive_controller`)
    /// instead of `Twist`.
    pub cmd_vel_stamped: bool,
    /// Odometry older than this stops the robot (a zero Twist) until it flows again, s.
    pub odom_timeout_s: f64,
    /// A stamp further ahead of this computer's clock than this is refused, s.
    pub max_future_s: f64,
    /// A stamp older than this on arrival is refused, s.
    pub max_age_s: f64,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            frames: Frames::default(),
            camera: CameraTopics::default(),
            cmd_vel_stamped: false,
            odom_timeout_s: 0.3,
            max_future_s: 0.5,
            max_age_s: 1.0,
        }
    }
}

impl BridgeConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: Self = read_ron(path)?;
        cfg.check(path)?;
        Ok(cfg)
    }

    fn check(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |field, value: String, expected| ConfigError::Field {
            path: path.display().to_string(),
            field,
            value,
            expected,
        };
        let t = &self.topics;
        let c = &self.camera;
        for (field, name) in [
            ("topics.odom", &t.odom),
            ("topics.tf", &t.tf),
            ("topics.tf_static", &t.tf_static),
            ("topics.instruction", &t.instruction),
            ("topics.goal_pose", &t.goal_pose),
            ("topics.cmd_vel", &t.cmd_vel),
            ("topics.map", &t.map),
            ("topics.plan", &t.plan),
            ("topics.goal", &t.goal),
            ("topics.status", &t.status),
        ]
        .into_iter()
        .chain([
            ("camera.image", &c.image),
            ("camera.camera_info", &c.camera_info),
            ("camera.depth", &c.depth),
        ]) {
            if ros2_client::Name::parse(name).is_err() || !name.starts_with('/') {
                return Err(bad(
                    field,
                    name.clone(),
                    "an absolute ROS 2 topic name such as /cmd_vel",
                ));
            }
        }
        let f = &self.frames;
        for (field, name) in [
            ("frames.map", &f.map),
            ("frames.odom", &f.odom),
            ("frames.base", &f.base),
        ] {
            if name.is_empty() || name.starts_with('/') {
                return Err(bad(
                    field,
                    name.clone(),
                    "a TF frame id without a leading slash",
                ));
            }
        }
        for (field, v) in [
            ("odom_timeout_s", self.odom_timeout_s),
            ("max_future_s", self.max_future_s),
            ("max_age_s", self.max_age_s),
        ]
        .into_iter()
        .chain([
            ("camera.max_pair_dt_s", c.max_pair_dt_s),
            ("camera.max_rate_hz", c.max_rate_hz),
        ]) {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, v.to_string(), "a positive number"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<BridgeConfig, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ros2.ron");
        std::fs::write(&path, text).unwrap();
        BridgeConfig::load(&path)
    }

    #[test]
    fn an_empty_config_is_nav2s_defaults_and_the_shipped_one_loads() {
        let cfg = load("()").unwrap();
        assert_eq!(cfg, BridgeConfig::default());
        assert_eq!(cfg.topics.cmd_vel, "/cmd_vel");
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ros2.ron");
        BridgeConfig::load(&shipped).unwrap();
    }

    #[test]
    fn a_bad_field_is_named_with_what_was_expected() {
        let e = load(r#"(topics: (cmd_vel: "cmd vel"))"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("topics.cmd_vel") && e.contains("absolute ROS 2 topic"),
            "{e}"
        );
        let e = load("(odom_timeout_s: -1.0)").unwrap_err().to_string();
        assert!(
            e.contains("odom_timeout_s") && e.contains("positive"),
            "{e}"
        );
        let e = load("(odom_timeout: 1.0)").unwrap_err().to_string();
        assert!(
            e.contains("ros2.ron:1:") && e.contains("odom_timeout"),
            "{e}"
        );
        let e = load(r#"(frames: (base: "/base_link"))"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("frames.base"), "{e}");
        let e = load(r#"(camera: (depth: "depth"))"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("camera.depth"), "{e}");
        let e = load("(camera: (max_rate_hz: 0.0))")
            .unwrap_err()
            .to_string();
        assert!(e.contains("camera.max_rate_hz"), "{e}");
    }

    #[test]
    fn the_camera_takes_realsense_names_unless_renamed() {
        let c = load("()").unwrap().camera;
        assert_eq!(c.image, "/camera/color/image_raw");
        assert_eq!(c.depth, "/camera/aligned_depth_to_color/image_raw");
        let c = load(r#"(camera: (image: "/oak/rgb/image_raw"))"#)
            .unwrap()
            .camera;
        assert_eq!(
            (c.image.as_str(), c.max_rate_hz),
            ("/oak/rgb/image_raw", 10.0)
        );
    }
}
