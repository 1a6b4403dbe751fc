//! The simulated robot: a kinematic unicycle (the controller's own model) that follows
//! velocity commands with configurable actuation drift and noise, checks its circular
//! footprint against the true map, and can be pushed off its path at set times (the kind of
//! sudden error a localisation jump or a bump gives) to exercise replanning.

use navone_runtime::map::footprint_collides;
use navone_runtime::unicycle::UnicycleState;
use navone_runtime::{Pose, TopDownMap};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// How the robot departs from its commands.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Drift {
    /// Turn-rate bias, rad/s (a robot that pulls to one side).
    pub yaw_rate: f64,
    /// Relative error of the forward speed (0.05: 5 % faster than commanded).
    pub speed_scale: f64,
    /// Standard deviation of white noise on v (m/s) and ω (rad/s).
    pub noise_v: f64,
    pub noise_w: f64,
}

/// A sudden sideways displacement at a set time since the first command: up to `distance`
/// metres to the left or right of the heading, whichever side has more free room, and never
/// into an obstacle (like a bump, or a localisation jump after drift).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Push {
    pub at_s: f64,
    pub distance: f64,
}

/// Step of the free-room search of a push, m.
const PUSH_STEP: f64 = 0.01;
/// Room a push leaves between the footprint and the nearest obstacle, m.
const PUSH_MARGIN: f64 = 0.05;

pub struct Robot {
    pub state: UnicycleState,
    pub floor_y: f64,
    pub radius: f64,
    drift: Drift,
    pushes: Vec<Push>,
    /// Time driven, s (from the first non-zero command).
    pub time: f64,
    pub driven_m: f64,
    pub collision_steps: usize,
    rng: ChaCha8Rng,
    started: bool,
}

impl Robot {
    pub fn new(start: &Pose, radius: f64, drift: Drift, pushes: Vec<Push>, seed: u64) -> Self {
        Self {
            state: UnicycleState::from_pose(start),
            floor_y: start.position.y,
            radius,
            drift,
            pushes,
            time: 0.0,
            driven_m: 0.0,
            collision_steps: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            started: false,
        }
    }

    pub fn pose(&self) -> Pose {
        self.state.to_pose(self.floor_y)
    }

    /// Moves for `dt` under command `(v, w)`; returns whether the footprint now collides.
    pub fn step(&mut self, v: f64, w: f64, dt: f64, map: &TopDownMap) -> bool {
        if !self.started && (v != 0.0 || w != 0.0) {
            self.started = true;
        }
        if !self.started {
            return false;
        }
        let d = self.drift;
        let mut noise = |s: f64| {
            if s > 0.0 {
                Normal::new(0.0, s)
                    .map(|n| n.sample(&mut self.rng))
                    .unwrap_or(0.0)
            } else {
                0.0
            }
        };
        let moving = v != 0.0 || w != 0.0;
        let (va, wa) = if moving {
            (
                v * (1.0 + d.speed_scale) + noise(d.noise_v),
                w + d.yaw_rate + noise(d.noise_w),
            )
        } else {
            (0.0, 0.0)
        };
        let next = self.state.step(va, wa, dt);
        self.driven_m += (next.x - self.state.x).hypot(next.z - self.state.z);
        self.state = next;
        let t0 = self.time;
        self.time += dt;
        for i in 0..self.pushes.len() {
            let p = self.pushes[i];
            if p.at_s > t0 && p.at_s <= self.time {
                let (dx, dz) = self.sideways(p.distance, map);
                self.state.x += dx;
                self.state.z += dz;
                tracing::info!("sim: pushed by ({dx:.2}, {dz:.2}) m at {:.1} s", p.at_s);
            }
        }
        let hit = footprint_collides(map, self.state.x, self.state.z, self.radius);
        if hit {
            self.collision_steps += 1;
        }
        hit
    }
}

impl Robot {
    /// The larger free sideways displacement, up to `distance`.
    fn sideways(&self, distance: f64, map: &TopDownMap) -> (f64, f64) {
        // Left of the heading (-sin ψ, -cos ψ) is (-cos ψ, sin ψ).
        let (lx, lz) = (-self.state.yaw.cos(), self.state.yaw.sin());
        let room = |sign: f64| {
            let mut d = 0.0;
            while d + PUSH_STEP <= distance {
                let (x, z) = (
                    self.state.x + sign * lx * (d + PUSH_STEP),
                    self.state.z + sign * lz * (d + PUSH_STEP),
                );
                if footprint_collides(map, x, z, self.radius) {
                    break;
                }
                d += PUSH_STEP;
            }
            d
        };
        // Keep a margin from what it would touch, as a bump leaves a robot beside a wall.
        let (left, right) = (
            (room(1.0) - PUSH_MARGIN).max(0.0),
            (room(-1.0) - PUSH_MARGIN).max(0.0),
        );
        let (sign, d) = if left >= right {
            (1.0, left)
        } else {
            (-1.0, right)
        };
        (sign * lx * d, sign * lz * d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_runtime::map::MapMeta;

    fn open_map() -> TopDownMap {
        let meta = MapMeta::at_origin(100, 100, 0.05);
        let rgb = image::RgbImage::new(100, 100);
        let sem = image::GrayImage::from_pixel(100, 100, image::Luma([2]));
        let occ = image::GrayImage::from_pixel(100, 100, image::Luma([255]));
        TopDownMap::new(meta, rgb, sem, occ).unwrap()
    }

    #[test]
    fn follows_commands_drifts_with_bias_and_is_pushed_on_time() {
        let map = open_map();
        let start = Pose::from_yaw(2.5, 0.0, 4.0, 0.0);
        let mut exact = Robot::new(&start, 0.18, Drift::default(), vec![], 0);
        for _ in 0..20 {
            exact.step(0.5, 0.0, 0.05, &map);
        }
        // 1 s at 0.5 m/s facing -Z.
        assert!((exact.state.z - 3.5).abs() < 1e-9 && (exact.state.x - 2.5).abs() < 1e-9);
        let drift = Drift {
            yaw_rate: 0.2,
            ..Default::default()
        };
        let push = Push {
            at_s: 0.5,
            distance: 0.4,
        };
        let mut pulled = Robot::new(&start, 0.18, drift, vec![push], 0);
        for _ in 0..20 {
            pulled.step(0.5, 0.0, 0.05, &map);
        }
        assert!(
            (pulled.state.yaw - 0.2).abs() < 1e-9,
            "yaw {}",
            pulled.state.yaw
        );
        // Facing -Z near x = 2.5 of a 5 m wide room: both sides have room, left (-X) wins ties.
        assert!(
            pulled.state.x < 2.5 - 0.3,
            "push not applied: x {}",
            pulled.state.x
        );
        assert_eq!(pulled.collision_steps, 0);
    }

    #[test]
    fn a_robot_driving_into_the_map_edge_collides() {
        let map = open_map();
        let mut r = Robot::new(
            &Pose::from_yaw(2.5, 0.0, 0.5, 0.0),
            0.18,
            Drift::default(),
            vec![],
            0,
        );
        let hits = (0..40).filter(|_| r.step(0.5, 0.0, 0.05, &map)).count();
        assert!(hits > 0);
    }
}
