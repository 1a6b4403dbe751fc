//! World-frame geometry: robot poses in the Habitat / R2R-CE frame (+Y up, ground plane XZ,
//! quaternions `[x, y, z, w]`) and the paper's pixel↔world transform (Appendix A.3).

use nalgebra::{Point2, Quaternion, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// A robot pose in the world frame: position in metres and orientation as a unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub rotation: UnitQuaternion<f64>,
}

impl Pose {
    /// A pose on the ground plane at `(x, z)` (height `y`) facing `yaw` radians about +Y.
    pub fn from_yaw(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        Self {
            position: Vector3::new(x, y, z),
            rotation: UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
        }
    }

    /// Builds a pose from R2R-CE arrays: position `[x, y, z]`, rotation `[x, y, z, w]`.
    /// The quaternion is normalised; `None` when it has zero or non-finite norm.
    pub fn from_r2r(position: [f64; 3], rotation: [f64; 4]) -> Option<Self> {
        let [x, y, z, w] = rotation;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if !norm.is_finite() || norm < 1e-9 || position.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Self {
            position: Vector3::from(position),
            rotation: UnitQuaternion::from_quaternion(q),
        })
    }

    /// The rotation as R2R-CE stores it: `[x, y, z, w]`.
    pub fn rotation_xyzw(&self) -> [f64; 4] {
        let q = self.rotation.quaternion();
        [q.i, q.j, q.k, q.w]
    }

    /// The position as `[x, y, z]`.
    pub fn position_xyz(&self) -> [f64; 3] {
        self.position.into()
    }

    /// The forward vector `R(q)·(0, 0, -1)`.
    pub fn forward(&self) -> Vector3<f64> {
        self.rotation * Vector3::new(0.0, 0.0, -1.0)
    }

    /// Yaw about +Y in `(-π, π]`, taken from the forward vector projected onto the ground
    /// plane, so that it is defined for any rotation that is not pointing straight up/down.
    pub fn yaw(&self) -> f64 {
        let f = self.forward();
        yaw_of_direction(f.x, f.z)
    }

    /// The ground-plane position `(X, Z)`.
    pub fn ground(&self) -> Point2<f64> {
        Point2::new(self.position.x, self.position.z)
    }
}

/// The yaw that makes a robot face the ground-plane direction `(dx, dz)`; inverse of
/// `forward = (-sin yaw, 0, -cos yaw)`. Positive yaw turns left (counter-clockwise seen from
/// above).
pub fn yaw_of_direction(dx: f64, dz: f64) -> f64 {
    (-dx).atan2(-dz)
}

/// Wraps an angle into `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    if a > -PI && a <= PI {
        return a;
    }
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > PI {
        r -= two_pi;
    }
    r
}

/// A map cell: row (down, +Z) and column (right, +X), origin top-left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Pixel {
    pub row: i64,
    pub col: i64,
}

impl Pixel {
    pub fn new(row: i64, col: i64) -> Self {
        Self { row, col }
    }
}

/// The paper's pixel↔world transform: `X = X0 + c·s`, `Z = Z0 + r·s` and
/// `c = ⌊(X − X0)/s⌋`, `r = ⌊(Z − Z0)/s⌋`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridTransform {
    /// World position `(X0, Z0)` of the top-left corner of pixel (0, 0).
    pub origin: Vector2<f64>,
    /// Cell size `s` in metres per pixel.
    pub meters_per_pixel: f64,
}

impl GridTransform {
    pub fn new(origin_x: f64, origin_z: f64, meters_per_pixel: f64) -> Self {
        Self {
            origin: Vector2::new(origin_x, origin_z),
            meters_per_pixel,
        }
    }

    /// World `(X, Z)` of a pixel's top-left corner, by the paper's forward formula.
    pub fn pixel_to_world(&self, p: Pixel) -> Point2<f64> {
        let offset = Vector2::new(p.col as f64, p.row as f64) * self.meters_per_pixel;
        Point2::from(self.origin + offset)
    }

    /// World `(X, Z)` of a continuous pixel position `(row, col)`: `(r + 0.5, c + 0.5)` is
    /// the centre of cell `(r, c)`.
    pub fn continuous_to_world(&self, row: f64, col: f64) -> Point2<f64> {
        Point2::from(self.origin + Vector2::new(col, row) * self.meters_per_pixel)
    }

    /// World `(X, Z)` of a pixel's centre; the point a path through that cell is driven to.
    pub fn pixel_center_to_world(&self, p: Pixel) -> Point2<f64> {
        self.continuous_to_world(p.row as f64 + 0.5, p.col as f64 + 0.5)
    }

    /// The cell that contains world point `(X, Z)`, by the paper's inverse formula.
    pub fn world_to_pixel(&self, x: f64, z: f64) -> Pixel {
        let rel = (Vector2::new(x, z) - self.origin) / self.meters_per_pixel;
        Pixel::new(rel.y.floor() as i64, rel.x.floor() as i64)
    }

    /// Continuous pixel coordinates `(row, col)` of a world point (no flooring).
    #[inline]
    pub fn world_to_continuous(&self, x: f64, z: f64) -> (f64, f64) {
        let rel = (Vector2::new(x, z) - self.origin) / self.meters_per_pixel;
        (rel.y, rel.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn paper_formulas_on_hand_computed_values() {
        // X0 = -3.2, Z0 = 1.5, s = 0.05: pixel (r=10, c=40) → X = -3.2 + 2.0, Z = 1.5 + 0.5.
        let t = GridTransform::new(-3.2, 1.5, 0.05);
        let w = t.pixel_to_world(Pixel::new(10, 40));
        assert!((w.x - (-1.2)).abs() < 1e-12 && (w.y - 2.0).abs() < 1e-12);
        // X = -1.17 → c = floor(2.03 / 0.05) = floor(40.6) = 40; Z = 2.049 → r = floor(10.98) = 10.
        assert_eq!(t.world_to_pixel(-1.17, 2.049), Pixel::new(10, 40));
        // Left of the origin: X = -3.21 → c = floor(-0.2) = -1 (floor, not truncation).
        assert_eq!(t.world_to_pixel(-3.21, 1.5).col, -1);
        let c = t.pixel_center_to_world(Pixel::new(0, 0));
        assert!((c.x - (-3.175)).abs() < 1e-12 && (c.y - 1.525).abs() < 1e-12);
    }

    #[test]
    fn forward_vector_follows_the_convention() {
        for yaw in [0.0, 0.3, FRAC_PI_2, -2.0, PI - 0.01] {
            let p = Pose::from_yaw(0.0, 0.0, 0.0, yaw);
            let f = p.forward();
            assert!((f.x + yaw.sin()).abs() < 1e-12, "yaw {yaw}");
            assert!(f.y.abs() < 1e-12);
            assert!((f.z + yaw.cos()).abs() < 1e-12);
            assert!((wrap_angle(p.yaw() - yaw)).abs() < 1e-9);
        }
        // yaw 90° faces −X: the robot's left when it faced −Z.
        let f = Pose::from_yaw(0.0, 0.0, 0.0, FRAC_PI_2).forward();
        assert!((f.x + 1.0).abs() < 1e-12);
    }

    #[test]
    fn r2r_quaternion_order_is_xyzw() {
        // A 90° rotation about +Y is (x, y, z, w) = (0, sin 45°, 0, cos 45°).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let p = Pose::from_r2r([1.0, 0.0, 2.0], [0.0, h, 0.0, h]).unwrap();
        assert!((p.yaw() - FRAC_PI_2).abs() < 1e-9);
        let back = p.rotation_xyzw();
        assert!((back[1] - h).abs() < 1e-12 && (back[3] - h).abs() < 1e-12);
        assert!(Pose::from_r2r([0.0; 3], [0.0; 4]).is_none());
        assert!(Pose::from_r2r([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).is_none());
    }

    proptest! {
        #[test]
        fn pixel_world_round_trip(row in -500i64..2000, col in -500i64..2000,
                                  x0 in -50.0f64..50.0, z0 in -50.0f64..50.0,
                                  s in 0.01f64..0.5) {
            let t = GridTransform::new(x0, z0, s);
            let p = Pixel::new(row, col);
            let w = t.pixel_center_to_world(p);
            prop_assert_eq!(t.world_to_pixel(w.x, w.y), p);
        }

        #[test]
        fn yaw_round_trip(yaw in -3.1f64..3.1) {
            let p = Pose::from_yaw(0.0, 0.0, 0.0, yaw);
            let f = p.forward();
            prop_assert!((wrap_angle(yaw_of_direction(f.x, f.z) - yaw)).abs() < 1e-9);
        }
    }
}
