//! The Dynamic Window Approach (Fox, Burgard & Thrun 1997) with Nav2-DWB-style critics.
//!
//! Each control step searches `(v, ω)` over `V_r = V_s ∩ V_a ∩ V_d`: `V_s` the velocity
//! limits, `V_d` the window reachable from the current velocity within one control period,
//! `V_a` the velocities from which the robot can still brake before the first collision on
//! the simulated arc. Every sample's arc is simulated with the shared unicycle for `sim_time`
//! in steps of `dt` and scored by weighted critics; the cheapest wins. Around that: a
//! look-ahead point on the plan, turning in place when the plan is behind, the goal
//! tolerance, `blocked` on no admissible velocity, no progress or oscillation, and zero
//! velocity on a missing map or plan or a stale pose or plan. `step` allocates nothing.

use crate::config::ControllerConfig;
use crate::field::ObstacleField;
use crate::plan::PlanPath;
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
use navone_runtime::unicycle::UnicycleState;
use navone_runtime::TopDownMap;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockReason {
    NoAdmissibleVelocity,
    NoProgress,
    Oscillation,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    NoMap,
    NoPlan,
    StalePose,
    StalePlan,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Following,
    /// Turning in place towards the plan.
    Rotating,
    Reached,
    Blocked(BlockReason),
    Stopped(StopReason),
}

/// A velocity command: forward speed (m/s) and turn rate (rad/s, positive left).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Command {
    pub v: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepOutput {
    pub cmd: Command,
    pub status: Status,
    /// Distance from the robot to the plan, m.
    pub cross_track: f64,
    /// Arc length of the plan covered, m.
    pub progress: f64,
    /// Plan length, m.
    pub plan_length: f64,
    /// Arcs simulated in this step (each `sim_time / dt` poses).
    pub arcs: usize,
}

const FLIPS: usize = 32;

pub struct Dwa {
    cfg: ControllerConfig,
    field: Option<ObstacleField>,
    plan: PlanPath,
    plan_stamp: Option<f64>,
    pose: Option<(UnicycleState, f64)>,
    last: Command,
    progress: f64,
    rotating: bool,
    /// Progress and time when progress last grew by `progress_epsilon`.
    progress_mark: (f64, f64),
    /// Times and progress of the last turn-direction reversals (ring buffer).
    flips: [(f64, f64); FLIPS],
    flip_count: usize,
    last_turn: f64,
    latched: Option<Status>,
}

impl Dwa {
    pub fn new(cfg: ControllerConfig) -> Self {
        Self {
            cfg,
            field: None,
            plan: PlanPath::default(),
            plan_stamp: None,
            pose: None,
            last: Command::default(),
            progress: 0.0,
            rotating: false,
            progress_mark: (0.0, 0.0),
            flips: [(f64::NEG_INFINITY, 0.0); FLIPS],
            flip_count: 0,
            last_turn: 0.0,
            latched: None,
        }
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// Takes a new map (computes its distance field once).
    pub fn set_map(&mut self, map: &TopDownMap) {
        self.field = Some(ObstacleField::new(map));
    }

    pub fn clear_map(&mut self) {
        self.field = None;
    }

    /// Takes a new plan (world waypoints) received at `now`; following starts over.
    pub fn set_plan(&mut self, waypoints: &[[f64; 3]], now: f64) {
        self.plan.set(waypoints);
        self.plan_stamp = Some(now);
        self.progress = 0.0;
        self.progress_mark = (0.0, now);
        self.flip_count = 0;
        self.latched = None;
        self.rotating = false;
    }

    /// The current plan was confirmed (re-sent unchanged) at `now`.
    pub fn touch_plan(&mut self, now: f64) {
        if self.plan_stamp.is_some() {
            self.plan_stamp = Some(now);
        }
    }

    pub fn update_pose(&mut self, pose: UnicycleState, stamp: f64) {
        self.pose = Some((pose, stamp));
    }

    /// Tells the controller the robot's measured velocity (by default it assumes the last
    /// command was followed).
    pub fn update_velocity(&mut self, v: f64, w: f64) {
        self.last = Command { v, w };
    }

    fn out(&mut self, cmd: Command, status: Status, cross_track: f64, arcs: usize) -> StepOutput {
        self.last = cmd;
        StepOutput {
            cmd,
            status,
            cross_track,
            progress: self.progress,
            plan_length: self.plan.length(),
            arcs,
        }
    }

    /// One control step at time `now` (seconds, the clock of the pose and plan stamps).
    pub fn step(&mut self, now: f64) -> StepOutput {
        let stop = Command::default();
        let Some(field) = self.field.as_ref() else {
            return self.out(stop, Status::Stopped(StopReason::NoMap), 0.0, 0);
        };
        let Some(plan_stamp) = self.plan_stamp.filter(|_| !self.plan.is_empty()) else {
            return self.out(stop, Status::Stopped(StopReason::NoPlan), 0.0, 0);
        };
        let Some((pose, _)) = self.pose.filter(|p| now - p.1 <= self.cfg.stale_timeout) else {
            return self.out(stop, Status::Stopped(StopReason::StalePose), 0.0, 0);
        };
        if now - plan_stamp > self.cfg.stale_timeout {
            return self.out(stop, Status::Stopped(StopReason::StalePlan), 0.0, 0);
        }
        let c = self.cfg;
        let pos = [pose.x, pose.z];
        let (s, cross_track) =
            self.plan
                .locate(pos, (self.progress - 0.2).max(0.0), c.lookahead + 1.0);
        self.progress = self.progress.max(s);
        if let Some(status) = self.latched {
            return self.out(stop, status, cross_track, 0);
        }
        let goal = self.plan.goal();
        let to_goal = (goal[0] - pos[0]).hypot(goal[1] - pos[1]);
        if to_goal < c.goal_tolerance {
            self.latched = Some(Status::Reached);
            return self.out(stop, Status::Reached, cross_track, 0);
        }
        if self.progress > self.progress_mark.0 + c.progress_epsilon {
            self.progress_mark = (self.progress, now);
        } else if now - self.progress_mark.1 > c.blocked_time {
            let status = Status::Blocked(BlockReason::NoProgress);
            self.latched = Some(status);
            return self.out(stop, status, cross_track, 0);
        }

        let period = 1.0 / c.rate_hz;
        // Steering (and turning in place) aims at the look-ahead point; arcs are scored
        // against a point beyond the farthest arc end, so that speed is never penalised for
        // overshooting it.
        let near = self.plan.point_at(self.progress + c.lookahead);
        let heading_error =
            wrap_angle(yaw_of_direction(near[0] - pos[0], near[1] - pos[1]) - pose.yaw);
        let limit = if self.rotating {
            c.rotate_exit_deg
        } else {
            c.rotate_enter_deg
        };
        self.rotating = heading_error.abs() > limit.to_radians();
        let (v0, w0) = (self.last.v, self.last.w);
        let w_lo = (w0 - c.acc_ang * period).max(-c.w_max);
        let w_hi = (w0 + c.acc_ang * period).min(c.w_max);
        if self.rotating {
            // Brake and turn towards the plan, as fast as the window allows.
            let w = (2.0 * heading_error).clamp(w_lo, w_hi);
            let v = (v0 - c.acc_lin * period).max(0.0);
            return self.out(Command { v, w }, Status::Rotating, cross_track, 0);
        }

        // V_s ∩ V_d, with speed capped so that the robot can stop at the goal.
        let v_cap = c.v_max.min((2.0 * c.acc_lin * to_goal).sqrt());
        let v_lo = (v0 - c.acc_lin * period).max(c.v_min);
        let v_hi = (v0 + c.acc_lin * period).min(v_cap).max(v_lo);
        let steps = (c.sim_time / c.dt).round().max(1.0) as usize;
        let window = c.lookahead + 1.5;
        let from = (self.progress - 0.2).max(0.0);
        let w8 = c.weights;
        // The oscillation critic engages only after a recent reversal with little progress
        // since (as Nav2's), so that a needed change of turn direction is not penalised.
        let recent_flip = self.flip_count > 0 && {
            let (t, p) = self.flips[(self.flip_count - 1) % FLIPS];
            now - t < 1.0 && self.progress - p < 0.2
        };
        // Collision means the footprint reaching an obstacle. A robot that already stands
        // closer than that (by the map's estimate) may still take arcs that do not go deeper.
        let start_clear = field.clearance(pose.x, pose.z) - c.radius;
        let lethal = start_clear.min(0.0) - 1e-3;
        let mut best: Option<(f64, Command)> = None;
        let mut arcs = 0;
        for i in 0..c.samples_v {
            let v = v_lo + (v_hi - v_lo) * i as f64 / (c.samples_v - 1) as f64;
            for j in 0..c.samples_w {
                let w = w_lo + (w_hi - w_lo) * j as f64 / (c.samples_w - 1) as f64;
                arcs += 1;
                // Simulate the arc. Its scored end is the last pose before a collision; the
                // obstacle critic looks at the stretch the robot would cover before it could
                // stop (plus 0.3 m), which is what this step commits it to.
                let watch = v * v / (2.0 * c.acc_lin) + 0.3;
                let mut pose_k = pose;
                let mut state = pose;
                let mut min_clear = f64::INFINITY;
                let mut collision_at = f64::INFINITY;
                for k in 1..=steps {
                    pose_k = pose_k.step(v, w, c.dt);
                    let travelled = v * c.dt * k as f64;
                    let clear = field.clearance(pose_k.x, pose_k.z) - c.radius;
                    if clear <= lethal {
                        collision_at = travelled;
                        break;
                    }
                    if travelled <= watch || k == 1 {
                        min_clear = min_clear.min(clear);
                    }
                    state = pose_k;
                }
                // V_a: the robot can brake to a stop before the first collision on the arc.
                if v * v / (2.0 * c.acc_lin) + 0.02 >= collision_at {
                    continue;
                }
                let end = [state.x, state.z];
                let ahead = [
                    state.x - state.yaw.sin() * 0.3,
                    state.z - state.yaw.cos() * 0.3,
                ];
                let (end_s, end_off) = self.plan.locate(end, from, window);
                // Steering aims at the look-ahead point seen from the arc's end.
                let aim = self.plan.point_at(end_s + c.lookahead);
                let to_aim = yaw_of_direction(aim[0] - end[0], aim[1] - end[1]);
                let turn = if w.abs() > 0.05 { w.signum() } else { 0.0 };
                let cost = w8.obstacle * (1.0 - min_clear / c.inflation).clamp(0.0, 1.0)
                    + w8.path_distance * end_off
                    + w8.path_alignment * self.plan.distance(ahead, from, window)
                    + w8.goal_distance * (self.plan.length() - end_s)
                    + w8.goal_alignment * wrap_angle(to_aim - state.yaw).abs()
                        / std::f64::consts::PI
                    + w8.forward * (c.v_max - v) / c.v_max
                    + w8.oscillation
                        * f64::from(recent_flip && turn != 0.0 && turn != self.last_turn);
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, Command { v, w }));
                }
            }
        }
        let Some((_, cmd)) = best else {
            let brake = Command {
                v: (v0 - c.acc_lin * period).max(0.0),
                w: 0.0,
            };
            return self.out(
                brake,
                Status::Blocked(BlockReason::NoAdmissibleVelocity),
                cross_track,
                arcs,
            );
        };
        // Oscillation: many reversals of the turn direction with little progress.
        let turn = if cmd.w.abs() > 0.05 {
            cmd.w.signum()
        } else {
            0.0
        };
        if turn != 0.0 {
            if self.last_turn != 0.0 && turn != self.last_turn {
                self.flips[self.flip_count % FLIPS] = (now, self.progress);
                self.flip_count += 1;
                let n = c.oscillation_flips.min(FLIPS);
                if self.flip_count >= n {
                    let oldest = self.flips[(self.flip_count - n) % FLIPS];
                    if now - oldest.0 < c.oscillation_window && self.progress - oldest.1 < 0.3 {
                        let status = Status::Blocked(BlockReason::Oscillation);
                        self.latched = Some(status);
                        return self.out(Command::default(), status, cross_track, arcs);
                    }
                }
            }
            self.last_turn = turn;
        }
        self.out(cmd, Status::Following, cross_track, arcs)
    }
}
