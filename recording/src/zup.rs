//! The one place where Habitat's Y-up world meets ROS's Z-up one (REP 103).
//!
//! Habitat (and every NavOne message) uses X right, Y up, −Z forward, for the world and for
//! the robot's body alike; ROS uses X forward, Y left, Z up. The change of basis is the proper
//! rotation `(x, y, z) ↦ (−z, −x, y)`, the same for the world (`map`) and the body
//! (`base_link`), so a pose's position and orientation both turn by it: a quaternion keeps
//! its scalar part and its vector part turns like a point. A camera's pose is already given
//! in its optical axes (X right, Y down, Z forward), which ROS uses too: only its world turns.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion};

/// A Habitat point `[x, y, z]` in ROS coordinates.
pub fn point(p: [f64; 3]) -> [f64; 3] {
    [-p[2], -p[0], p[1]]
}

/// A ROS point back in Habitat coordinates.
pub fn point_back(r: [f64; 3]) -> [f64; 3] {
    [-r[1], r[2], -r[0]]
}

/// A Habitat orientation `[x, y, z, w]` (body to world) as a ROS one.
pub fn orientation(q: [f64; 4]) -> [f64; 4] {
    let [x, y, z] = point([q[0], q[1], q[2]]);
    [x, y, z, q[3]]
}

/// A ROS orientation back in Habitat coordinates.
pub fn orientation_back(r: [f64; 4]) -> [f64; 4] {
    let [x, y, z] = point_back([r[0], r[1], r[2]]);
    [x, y, z, r[3]]
}

/// A camera's orientation as frames carry it (its optical axes, X right, Y down, Z forward,
/// to the Habitat world) as the orientation of the same optical frame in the ROS world: only
/// the world turns, the camera's axes stay optical.
pub fn optical_orientation(q: [f64; 4]) -> [f64; 4] {
    xyzw(to_ros() * unit(q))
}

/// A camera's orientation in the ROS world (its optical frame to `map`) back as frames
/// carry it, to the Habitat world.
pub fn optical_orientation_back(r: [f64; 4]) -> [f64; 4] {
    xyzw(to_ros().inverse() * unit(r))
}

/// The change of basis as a rotation (Habitat vectors to ROS ones).
fn to_ros() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
    )))
}

fn unit([x, y, z, w]: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn xyzw(q: UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.into_inner();
    [q.i, q.j, q.k, q.w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use navone_runtime::Pose;

    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let q = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        (q * Vector3::from(v)).into()
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn forward_is_ros_x_up_is_ros_z_and_the_round_trip_is_exact() {
        // Habitat: forward −Z, right +X, up +Y.
        assert_eq!(point([0.0, 0.0, -1.0]), [1.0, 0.0, 0.0]);
        assert_eq!(point([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0]);
        assert_eq!(point([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        let p = [1.5, -0.25, 3.0];
        assert_eq!(point_back(point(p)), p);
        let q = Pose::from_yaw(0.0, 0.0, 0.0, 0.7).rotation_xyzw();
        let back = orientation_back(orientation(q));
        assert!(q.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn a_robot_turned_left_faces_left_in_ros_too() {
        for yaw in [0.0, 0.4, 1.57, -2.5] {
            let pose = Pose::from_yaw(0.0, 0.0, 0.0, yaw);
            let q = orientation(pose.rotation_xyzw());
            // The body's forward axis (ROS +X) in the ROS world.
            let f = rotate(q, [1.0, 0.0, 0.0]);
            let hab_forward: [f64; 3] = pose.forward().into();
            assert!(close(f, point(hab_forward)), "yaw {yaw}: {f:?}");
            // Yaw is positive to the left in both conventions.
            assert!((f[1].atan2(f[0]) - yaw).abs() < 1e-9, "yaw {yaw}: {f:?}");
            assert!(close(rotate(q, [0.0, 0.0, 1.0]), [0.0, 0.0, 1.0]));
        }
    }

    #[test]
    fn the_optical_frame_looks_where_the_camera_looks_with_y_down() {
        // A camera on a robot turned 0.9 rad left, looking ahead: optical Z is the robot's
        // forward, optical Y is down (Habitat −Y).
        let body = Pose::from_yaw(0.0, 1.0, 0.0, 0.9);
        let to_optical = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let o = (body.rotation * to_optical).into_inner();
        let q = optical_orientation([o.i, o.j, o.k, o.w]);
        let hab_forward: [f64; 3] = body.forward().into();
        assert!(close(rotate(q, [0.0, 0.0, 1.0]), point(hab_forward)));
        assert!(close(rotate(q, [0.0, 1.0, 0.0]), [0.0, 0.0, -1.0]));
        let back = optical_orientation_back(q);
        let same = back
            .iter()
            .zip([o.i, o.j, o.k, o.w])
            .all(|(a, b)| (a - b).abs() < 1e-12);
        let opposite = back
            .iter()
            .zip([o.i, o.j, o.k, o.w])
            .all(|(a, b)| (a + b).abs() < 1e-12);
        assert!(same || opposite, "{back:?} is not {o:?}");
    }
}
