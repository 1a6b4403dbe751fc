//! The robot's pose in the map from REP 105's two transforms (and a goal pose's point): `map → odom` from whatever
//! localiser publishes it on `/tf` (AMCL, slam_toolbox; identity while there is none) and
//! `odom → base_link` from the odometry. The pose is their product, turned into the loop's
//! Habitat frame at this one place ([`navone_recording::zup`]). A new `map → odom`
//! (a relocalisation) moves the pose at once, with the odometry already in hand.
//!
//! A localiser stamps `map → odom` ahead of time on purpose (AMCL by its
//! `transform_tolerance`), so only the odometry's stamp decides how fresh the pose is.

use crate::config::Frames;
use crate::history::{HistoryError, OdomHistory};
use crate::stamp::ros_ns;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use navone_recording::ros_msgs::{self as ros, Odometry, TfMessage};
use navone_recording::zup;
use navone_runtime::Pose;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum PoseError {
    #[error("{what} in frame {found:?}; expected {expected:?}")]
    Frame {
        what: &'static str,
        found: String,
        expected: String,
    },
    #[error("{what} is not finite")]
    NotFinite { what: &'static str },
    #[error("{what}: a quaternion of norm {norm:.3} is not a rotation")]
    NotRotation { what: &'static str, norm: f64 },
}

/// A ROS position and orientation as a rigid transform, refused when not finite or when the
/// quaternion is not (close to) unit length.
pub(crate) fn isometry(
    what: &'static str,
    t: &ros::Vector3,
    q: &ros::Quaternion,
) -> Result<Isometry3<f64>, PoseError> {
    let all = [t.x, t.y, t.z, q.x, q.y, q.z, q.w];
    if !all.iter().all(|v| v.is_finite()) {
        return Err(PoseError::NotFinite { what });
    }
    let q = Quaternion::new(q.w, q.x, q.y, q.z);
    let norm = q.norm();
    if !(0.9..=1.1).contains(&norm) {
        return Err(PoseError::NotRotation { what, norm });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn frame(what: &'static str, found: &str, expected: &str) -> Result<(), PoseError> {
    match found == expected {
        true => Ok(()),
        false => Err(PoseError::Frame {
            what,
            found: found.into(),
            expected: expected.into(),
        }),
    }
}

/// A goal pose (RViz's "2D Goal Pose") as a point of the loop's world; refused unless it is
/// in the map frame and finite. Its heading is not kept: the robot stops where it arrives.
pub fn goal_point(m: &ros::PoseStamped, map_frame: &str) -> Result<[f64; 3], PoseError> {
    frame("goal pose", &m.header.frame_id, map_frame)?;
    let p = &m.pose.position;
    if ![p.x, p.y, p.z].iter().all(|v| v.is_finite()) {
        return Err(PoseError::NotFinite { what: "goal pose" });
    }
    Ok(zup::point_back([p.x, p.y, 0.0]))
}

pub struct Localisation {
    frames: Frames,
    map_odom: Option<Isometry3<f64>>,
    /// `odom → base_link` and its monotonic stamp.
    odom_base: Option<(Isometry3<f64>, u64)>,
    /// `odom → base_link` of the last seconds by ROS stamp (for camera frames).
    history: OdomHistory,
}

impl Localisation {
    pub fn new(frames: Frames) -> Self {
        Self {
            frames,
            map_odom: None,
            odom_base: None,
            history: OdomHistory::default(),
        }
    }

    /// Takes an odometry message stamped (monotonic) `stamp_ns`.
    pub fn odometry(&mut self, m: &Odometry, stamp_ns: u64) -> Result<(), PoseError> {
        frame("odometry", &m.header.frame_id, &self.frames.odom)?;
        frame("odometry's child", &m.child_frame_id, &self.frames.base)?;
        let p = &m.pose.pose;
        let t = isometry("odometry pose", &p.position, &p.orientation)?;
        self.odom_base = Some((t, stamp_ns));
        self.history.push(ros_ns(m.header.stamp), t);
        Ok(())
    }

    /// `map → base_link` when the robot was where it was at ROS time `ros_ns` (the newest
    /// `map → odom` with the odometry of that moment).
    pub fn base_at(&self, ros_ns: u64) -> Result<Isometry3<f64>, HistoryError> {
        let odom_base = self.history.at(ros_ns)?;
        Ok(self.map_odom.unwrap_or_else(Isometry3::identity) * odom_base)
    }

    /// Takes the `map → odom` of a TF message, if it holds one; other transforms are not the
    /// pose's business. Returns whether `map → odom` moved.
    pub fn tf(&mut self, m: &TfMessage) -> Result<bool, PoseError> {
        let mut moved = false;
        for t in &m.transforms {
            let ours = t.header.frame_id == self.frames.map && t.child_frame_id == self.frames.odom;
            if !ours {
                continue;
            }
            let tf = &t.transform;
            let iso = isometry("map → odom", &tf.translation, &tf.rotation)?;
            moved |= self.map_odom.is_none_or(|old| {
                let d = old.inverse() * iso;
                d.translation.vector.norm() > 1e-6 || d.rotation.angle() > 1e-6
            });
            self.map_odom = Some(iso);
        }
        Ok(moved)
    }

    /// Whether a localiser's `map → odom` has been heard (else it is taken as identity).
    pub fn localised(&self) -> bool {
        self.map_odom.is_some()
    }

    /// The stamp of the newest odometry, monotonic ns.
    pub fn odometry_stamp(&self) -> Option<u64> {
        self.odom_base.map(|(_, s)| s)
    }

    /// The robot in the map, in the loop's frame, and its odometry's stamp.
    pub fn pose(&self) -> Option<(Pose, u64)> {
        let (odom_base, stamp) = self.odom_base?;
        let t = self.map_odom.unwrap_or_else(Isometry3::identity) * odom_base;
        let v = t.translation.vector;
        let q = t.rotation.into_inner();
        let position = zup::point_back([v.x, v.y, v.z]);
        let rotation = zup::orientation_back([q.i, q.j, q.k, q.w]);
        Some((Pose::from_r2r(position, rotation)?, stamp))
    }
}

/// A camera's optical frame in the ROS map (`map → optical`) as frames carry its pose: in
/// the loop's world, its axes still optical.
pub fn optical_pose(map_optical: &Isometry3<f64>) -> Option<Pose> {
    let v = map_optical.translation.vector;
    let q = map_optical.rotation.into_inner();
    Pose::from_r2r(
        zup::point_back([v.x, v.y, v.z]),
        zup::optical_orientation_back([q.i, q.j, q.k, q.w]),
    )
}

#[cfg(test)]
mod tests {
    use super::{zup, Frames, Localisation, PoseError};
    use navone_recording::ros_msgs::*;

    fn yaw_q(yaw: f64) -> Quaternion {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }

    fn header(frame: &str) -> Header {
        Header {
            stamp: Time::default(),
            frame_id: frame.into(),
        }
    }

    fn odom(x: f64, y: f64, yaw: f64) -> Odometry {
        let pose = Pose {
            position: [x, y, 0.0].into(),
            orientation: yaw_q(yaw),
        };
        Odometry::at_rest(header("odom"), "base_link", pose)
    }

    fn map_odom(x: f64, y: f64, yaw: f64) -> TfMessage {
        TfMessage {
            transforms: vec![TransformStamped {
                header: header("map"),
                child_frame_id: "odom".into(),
                transform: Transform {
                    translation: [x, y, 0.0].into(),
                    rotation: yaw_q(yaw),
                },
            }],
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn the_pose_is_map_odom_times_odom_base_in_the_habitat_frame() {
        let mut l = Localisation::new(Frames::default());
        l.odometry(&odom(1.0, 0.0, 0.0), 7).unwrap();
        // No localiser: identity. ROS (1, 0) forward is Habitat (0, −1) in (x, z).
        let (p, stamp) = l.pose().unwrap();
        assert_eq!(stamp, 7);
        assert!(
            close(p.position.x, 0.0) && close(p.position.z, -1.0),
            "{p:?}"
        );
        assert!(!l.localised());
        // The odom frame 2 m along ROS y and turned 90° left: the robot 1 m ahead in odom is
        // at (0, 2) + R(90°)·(1, 0) = (0, 3) in the map, facing ROS +y.
        assert!(l
            .tf(&map_odom(0.0, 2.0, std::f64::consts::FRAC_PI_2))
            .unwrap());
        let (p, _) = l.pose().unwrap();
        let back = zup::point([p.position.x, p.position.y, p.position.z]);
        assert!(close(back[0], 0.0) && close(back[1], 3.0), "{back:?}");
        assert!(
            close(p.yaw(), std::f64::consts::FRAC_PI_2),
            "yaw {}",
            p.yaw()
        );
        // The same transform again is no relocalisation.
        assert!(!l
            .tf(&map_odom(0.0, 2.0, std::f64::consts::FRAC_PI_2))
            .unwrap());
    }

    #[test]
    fn a_goal_pose_in_the_map_frame_is_a_world_point_on_the_floor() {
        let mut g = PoseStamped {
            header: header("map"),
            pose: Pose {
                position: [2.0, -1.0, 0.3].into(),
                orientation: yaw_q(1.0),
            },
        };
        // ROS (2, −1) is Habitat x = 1, z = −2; the height is the floor's.
        assert_eq!(super::goal_point(&g, "map"), Ok([1.0, 0.0, -2.0]));
        g.header.frame_id = "odom".into();
        assert!(matches!(
            super::goal_point(&g, "map"),
            Err(PoseError::Frame { .. })
        ));
        g.header.frame_id = "map".into();
        g.pose.position.x = f64::NAN;
        assert!(matches!(
            super::goal_point(&g, "map"),
            Err(PoseError::NotFinite { .. })
        ));
    }

    #[test]
    fn wrong_frames_nan_and_broken_quaternions_are_refused_and_leave_the_pose() {
        let mut l = Localisation::new(Frames::default());
        l.odometry(&odom(1.0, 0.0, 0.0), 1).unwrap();
        let mut m = odom(5.0, 0.0, 0.0);
        m.header.frame_id = "map".into();
        assert!(matches!(l.odometry(&m, 2), Err(PoseError::Frame { .. })));
        let mut m = odom(5.0, 0.0, 0.0);
        m.child_frame_id = "camera_link".into();
        assert!(matches!(l.odometry(&m, 2), Err(PoseError::Frame { .. })));
        assert!(matches!(
            l.odometry(&odom(f64::NAN, 0.0, 0.0), 2),
            Err(PoseError::NotFinite { .. })
        ));
        let mut m = odom(5.0, 0.0, 0.0);
        m.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(matches!(
            l.odometry(&m, 2),
            Err(PoseError::NotRotation { .. })
        ));
        assert!(matches!(
            l.tf(&map_odom(f64::INFINITY, 0.0, 0.0)),
            Err(PoseError::NotFinite { .. })
        ));
        let (p, stamp) = l.pose().unwrap();
        assert_eq!(stamp, 1);
        assert!(close(p.position.z, -1.0));
        // Other frames' transforms are not the pose's: ignored, nothing moved.
        let mut other = map_odom(9.0, 9.0, 0.0);
        other.transforms[0].child_frame_id = "camera_link".into();
        assert!(!l.tf(&other).unwrap());
        assert!(!l.localised());
    }
}
