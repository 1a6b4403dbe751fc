//! The kinematic unicycle that both the controller (to simulate its candidate arcs) and the
//! simulated robot integrate, so that what the controller predicts is what the robot does.
//! World frame of DESIGN.md: yaw about +Y, forward `(-sin yaw, 0, -cos yaw)`; positive ω
//! turns left (yaw grows).

use crate::geometry::{wrap_angle, Pose};

/// A planar robot state on the XZ ground plane.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicycleState {
    pub x: f64,
    pub z: f64,
    pub yaw: f64,
}

impl UnicycleState {
    pub fn from_pose(p: &Pose) -> Self {
        Self {
            x: p.position.x,
            z: p.position.z,
            yaw: p.yaw(),
        }
    }

    pub fn to_pose(&self, y: f64) -> Pose {
        Pose::from_yaw(self.x, y, self.z, self.yaw)
    }

    /// Moves for `dt` seconds at linear speed `v` (m/s) and turn rate `w` (rad/s), exactly on
    /// the arc (a straight line when `w` ≈ 0).
    pub fn step(&self, v: f64, w: f64, dt: f64) -> Self {
        self.rollout(v, w, dt).next_state()
    }

    /// The states every `dt` seconds along the arc `(v, w)` from this one, as repeated
    /// [`UnicycleState::step`]s give them (to rounding), with two sines and cosines an arc
    /// where each `step` takes two: each state's heading is the last one's turned by the
    /// step's `w dt`. The controller simulates some 7000 states a control step, and the
    /// sines and cosines were half its time.
    pub fn rollout(&self, v: f64, w: f64, dt: f64) -> Rollout {
        let (sin, cos) = self.yaw.sin_cos();
        let (sin_step, cos_step) = (w * dt).sin_cos();
        Rollout {
            x: self.x,
            z: self.z,
            yaw: self.yaw,
            sin,
            cos,
            sin_step,
            cos_step,
            v,
            w,
            dt,
        }
    }
}

/// [`UnicycleState::rollout`]'s endless sequence of states.
#[derive(Debug, Clone, Copy)]
pub struct Rollout {
    x: f64,
    z: f64,
    /// The heading, not wrapped, and its sine and cosine.
    yaw: f64,
    sin: f64,
    cos: f64,
    /// Those of the turn a step, `w dt`.
    sin_step: f64,
    cos_step: f64,
    v: f64,
    w: f64,
    dt: f64,
}

impl Rollout {
    #[inline]
    fn next_state(&mut self) -> UnicycleState {
        let (v, w, dt) = (self.v, self.w, self.dt);
        let yaw1 = self.yaw + w * dt;
        let sin1 = self.sin * self.cos_step + self.cos * self.sin_step;
        let cos1 = self.cos * self.cos_step - self.sin * self.sin_step;
        let (dx, dz) = if w.abs() < 1e-9 {
            (-self.sin * v * dt, -self.cos * v * dt)
        } else {
            // ∫ (-sin θ, -cos θ) v dt with θ = yaw + w t.
            let r = v / w;
            (r * (cos1 - self.cos), -r * (sin1 - self.sin))
        };
        (self.x, self.z) = (self.x + dx, self.z + dz);
        (self.yaw, self.sin, self.cos) = (yaw1, sin1, cos1);
        UnicycleState {
            x: self.x,
            z: self.z,
            yaw: wrap_angle(yaw1),
        }
    }
}

impl Iterator for Rollout {
    type Item = UnicycleState;

    #[inline]
    fn next(&mut self) -> Option<UnicycleState> {
        Some(self.next_state())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn straight_and_arcs_follow_the_frame() {
        // Facing −Z, 1 m/s for 2 s: Z decreases by 2.
        let s = UnicycleState::default().step(1.0, 0.0, 2.0);
        assert!((s.z + 2.0).abs() < 1e-12 && s.x.abs() < 1e-12);
        // A quarter circle to the left of radius 1: from facing −Z to facing −X, ending at
        // (−1, −1).
        let s = UnicycleState::default().step(FRAC_PI_2, FRAC_PI_2, 1.0);
        assert!((s.yaw - FRAC_PI_2).abs() < 1e-12);
        assert!(
            (s.x + 1.0).abs() < 1e-9 && (s.z + 1.0).abs() < 1e-9,
            "{s:?}"
        );
        // Many small steps agree with one exact step.
        let mut m = UnicycleState {
            x: 1.0,
            z: 2.0,
            yaw: 0.3,
        };
        for _ in 0..1000 {
            m = m.step(0.4, -0.7, 0.001);
        }
        let e = UnicycleState {
            x: 1.0,
            z: 2.0,
            yaw: 0.3,
        }
        .step(0.4, -0.7, 1.0);
        assert!((m.x - e.x).abs() < 1e-9 && (m.z - e.z).abs() < 1e-9);
        // So do the states of one rollout, its headings turned step by step, not recomputed.
        let start = UnicycleState {
            x: 1.0,
            z: 2.0,
            yaw: 0.3,
        };
        let r = start.rollout(0.4, -0.7, 0.001).nth(999).unwrap();
        assert!((r.x - e.x).abs() < 1e-9 && (r.z - e.z).abs() < 1e-9);
        assert!((r.yaw - e.yaw).abs() < 1e-12);
        // Turning in place.
        let t = UnicycleState::default().step(0.0, 1.0, PI);
        assert!(t.x.abs() < 1e-12 && (t.yaw.abs() - PI).abs() < 1e-9);
        let p = t.to_pose(0.0);
        assert!((UnicycleState::from_pose(&p).yaw.abs() - PI).abs() < 1e-9);
    }
}
