//! The Dynamic Window Approach (Fox, Burgard & Thrun 1997) with Nav2-DWB-style critics.
//!
//! Each control step searches `(v, ω)` over `V_r = V_s ∩ V_a ∩ V_d`: `V_s` the velocity
//! limits, `V_d` the window reachable from the current velocity within one control period,
//! `V_a` the velocities from which the robot can still brake before the first collision on
//! the simulated arc. Every sample's arc is simulated with the shared unicycle for `sim_time`
//! in steps of `dt` and scored by the weighted critics of [`crate::critics`]; the cheapest
//! wins. Around that: a
//! look-ahead point on the plan, turning in place when the plan is behind or when the robot
//! stands pinned at an obstacle (`unpin`), the goal
//! tolerance, `blocked` on no admissible velocity, no progress or oscillation, and zero
//! velocity on a missing map or plan or a stale pose or plan. `step` allocates nothing.

use crate::config::ControllerConfig;
use crate::critics::{self, turn_of, Arc, StepView, Weighted};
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
    /// No arc is admissible at the speeds the robot can reach this period (something turned
    /// up close ahead in the map): braking straight. Slower arcs come within reach as it
    /// slows, so this is not `Blocked` until the robot could stop and still finds none.
    Braking,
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

/// A robot unpinned ([`Dwa::unpin`]) turns until it faces within this of its way, rad (5°).
const UNPIN_TOLERANCE: f64 = 5f64.to_radians();

/// One arc sampled in a step's search: its command, the arc where admissible (`None`: it
/// could not brake before the first collision), each critic's weighted score (in the order
/// of [`critics::from_config`]) and their sum.
#[derive(Debug, Clone, Copy)]
pub struct Sampled<'a> {
    pub v: f64,
    pub w: f64,
    pub arc: Option<Arc>,
    pub scores: &'a [f64],
    pub cost: f64,
}

impl Sampled<'_> {
    fn inadmissible(v: f64, w: f64) -> Self {
        Self {
            v,
            w,
            arc: None,
            scores: &[],
            cost: f64::INFINITY,
        }
    }
}

pub struct Dwa {
    cfg: ControllerConfig,
    critics: Vec<Weighted>,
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
    /// At the goal, turn round on the spot (`look_around_deg`) before reporting `reached`.
    look_around: Option<LookAround>,
    /// Inside the footprint's clearance: the time the robot is to be out by.
    escape_by: Option<f64>,
}

/// The turn on the spot at an exploration target: how far it has turned so far, rad, and
/// the heading it last saw.
#[derive(Debug, Clone, Copy, Default)]
struct LookAround {
    turned: f64,
    last_yaw: Option<f64>,
}

impl Dwa {
    pub fn new(cfg: ControllerConfig) -> Self {
        Self {
            critics: critics::from_config(&cfg),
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
            look_around: None,
            escape_by: None,
        }
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// Takes a new map (computes its distance field once); the plan is followed clear of
    /// what it shows.
    pub fn set_map(&mut self, map: &TopDownMap) {
        self.field = Some(ObstacleField::new(map));
        self.keep_plan_clear();
    }

    /// Bends the plan followed away from obstacles it runs too close to, on the map there
    /// is ([`PlanPath::keep_clear`]).
    fn keep_plan_clear(&mut self) {
        let (Some(field), c) = (&self.field, &self.cfg) else {
            return;
        };
        if c.plan_push > 0.0 {
            let need = c.radius + c.inflation;
            let spacing = field.cell_size();
            self.plan
                .keep_clear(spacing, |p| field.push_clear(p, need, c.plan_push));
        }
    }

    pub fn clear_map(&mut self) {
        self.field = None;
    }

    /// Takes a new plan (world waypoints) received at `now`; following starts over.
    pub fn set_plan(&mut self, waypoints: &[[f64; 3]], now: f64) {
        self.plan.set(waypoints);
        self.keep_plan_clear();
        self.plan_stamp = Some(now);
        self.progress = 0.0;
        self.progress_mark = (0.0, now);
        self.flip_count = 0;
        self.latched = None;
        self.rotating = false;
        self.look_around = None;
    }

    /// The current plan ends at an exploration target: once there, turn round on the spot
    /// (`look_around_deg`, so that the camera sees all about it), then report `reached`.
    pub fn look_around_at_goal(&mut self) {
        self.look_around = Some(LookAround::default());
    }

    /// A new plan to the goal of the one followed (a new way there on a map that grew):
    /// following starts over on it, but a turn on the spot there goes on (or stays done),
    /// and the time since the robot last made progress runs on, so that a robot that cannot
    /// move is found blocked however often its plan is renewed.
    pub fn renew_plan(&mut self, waypoints: &[[f64; 3]], now: f64) {
        let (turn, since) = (self.look_around, self.progress_mark.1);
        self.set_plan(waypoints, now);
        self.look_around = turn;
        self.progress_mark.1 = since;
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

    /// Clearance beyond the footprint where the robot stands by the map, m (negative
    /// inside it), once there is a map and a pose.
    pub fn clearance_here(&self) -> Option<f64> {
        let (field, (pose, _)) = (self.field.as_ref()?, self.pose?);
        Some(field.clearance(pose.x, pose.z) - self.cfg.radius)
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

    /// Holds the robot still and latches `status` (it holds until a new plan comes).
    fn latch(&mut self, status: Status, cross_track: f64, arcs: usize) -> StepOutput {
        self.latched = Some(status);
        self.out(Command::default(), status, cross_track, arcs)
    }

    /// One control step at time `now` (seconds, the clock of the pose and plan stamps).
    pub fn step(&mut self, now: f64) -> StepOutput {
        self.step_observed(now, &mut |_| {})
    }

    /// [`Dwa::step`], handing every arc its search samples to `seen` (to explain a step).
    pub fn step_observed(&mut self, now: f64, seen: &mut impl FnMut(&Sampled)) -> StepOutput {
        let (pose, cross_track) = match self.preflight(now) {
            Ok(v) => v,
            Err(out) => return out,
        };
        let c = self.cfg;
        let goal = self.plan.goal();
        let to_goal = (goal[0] - pose.x).hypot(goal[1] - pose.z);
        if to_goal < c.goal_tolerance {
            if let Some(cmd) = self.turn_round(&pose) {
                return self.out(cmd, Status::Rotating, cross_track, 0);
            }
            return self.latch(Status::Reached, cross_track, 0);
        }
        if self.progress > self.progress_mark.0 + c.progress_epsilon {
            self.progress_mark = (self.progress, now);
        } else if now - self.progress_mark.1 > c.blocked_time {
            return self.latch(Status::Blocked(BlockReason::NoProgress), cross_track, 0);
        }
        if let Some(cmd) = self.rotation(&pose) {
            return self.out(cmd, Status::Rotating, cross_track, 0);
        }
        let (best, arcs) = self.search(&pose, to_goal, now, seen);
        let Some(cmd) = best else {
            let period = 1.0 / c.rate_hz;
            let slowest = self.last.v - c.acc_lin * period;
            let brake = Command {
                v: slowest.max(0.0),
                w: 0.0,
            };
            let status = if slowest > c.v_min {
                Status::Braking
            } else {
                Status::Blocked(BlockReason::NoAdmissibleVelocity)
            };
            return self.out(brake, status, cross_track, arcs);
        };
        if let Some(turn) = self.unpin(&pose, cmd) {
            return self.out(turn, Status::Rotating, cross_track, arcs);
        }
        if self.oscillating(cmd, now) {
            return self.latch(Status::Blocked(BlockReason::Oscillation), cross_track, arcs);
        }
        self.out(cmd, Status::Following, cross_track, arcs)
    }

    /// What must hold before any motion: a map, a plan, a fresh pose and plan, and no latched
    /// outcome. Locates the robot on the plan (progress only grows) and returns its pose and
    /// its distance to the plan; otherwise the step's output.
    fn preflight(&mut self, now: f64) -> Result<(UnicycleState, f64), StepOutput> {
        let stop = Command::default();
        let stopped = |s| Status::Stopped(s);
        if self.field.is_none() {
            return Err(self.out(stop, stopped(StopReason::NoMap), 0.0, 0));
        }
        let Some(plan_stamp) = self.plan_stamp.filter(|_| !self.plan.is_empty()) else {
            return Err(self.out(stop, stopped(StopReason::NoPlan), 0.0, 0));
        };
        let c = self.cfg;
        let Some((pose, _)) = self.pose.filter(|p| now - p.1 <= c.stale_timeout) else {
            return Err(self.out(stop, stopped(StopReason::StalePose), 0.0, 0));
        };
        if now - plan_stamp > c.stale_timeout {
            return Err(self.out(stop, stopped(StopReason::StalePlan), 0.0, 0));
        }
        let from = (self.progress - c.plan_backtrack).max(0.0);
        let window = c.lookahead + c.robot_locate_margin;
        let (s, cross_track) = self.plan.locate([pose.x, pose.z], from, window);
        self.progress = self.progress.max(s);
        match self.latched {
            Some(status) => Err(self.out(stop, status, cross_track, 0)),
            None => Ok((pose, cross_track)),
        }
    }

    /// Turning in place while the look-ahead point is far off the heading (with
    /// hysteresis): brake and turn towards it as fast as the window allows.
    fn rotation(&mut self, pose: &UnicycleState) -> Option<Command> {
        let c = self.cfg;
        let (dx, dz) = self.to_look_ahead(pose);
        let heading_error = wrap_angle(yaw_of_direction(dx, dz) - pose.yaw);
        let limit = if self.rotating {
            c.rotate_exit_deg
        } else {
            c.rotate_enter_deg
        };
        self.rotating = heading_error.abs() > limit.to_radians();
        self.rotating.then(|| self.turn_towards(heading_error))
    }

    /// A robot at rest beside an obstacle whose cheapest arc keeps it there: from rest the
    /// speeds within reach move it millimetres, and every arc that moves it on closes in on
    /// the obstacle too fast to brake in time (so is not admissible) until the robot faces
    /// further away than the turn rates within reach take it, while turning on the spot
    /// gains the critics nothing. It turns on the spot towards the heading nearest its
    /// look-ahead point that does not close in ([`ObstacleField::unclosing`]). `None` when
    /// the robot moves, is clear of the inflation or inside its footprint's clearance (the
    /// escape's case), or already faces that way (within [`UNPIN_TOLERANCE`]).
    fn unpin(&self, pose: &UnicycleState, best: Command) -> Option<Command> {
        let c = self.cfg;
        let still = 0.5 * c.acc_lin / c.rate_hz;
        if best.v > still || self.last.v > still {
            return None;
        }
        if !(0.0..c.inflation).contains(&self.clearance_here()?) {
            return None;
        }
        let (dx, dz) = self.to_look_ahead(pose);
        let d = dx.hypot(dz);
        if d < 1e-6 {
            return None;
        }
        let way = self
            .field
            .as_ref()?
            .unclosing(pose.x, pose.z, [dx / d, dz / d])?;
        let heading_error = wrap_angle(yaw_of_direction(way[0], way[1]) - pose.yaw);
        (heading_error.abs() > UNPIN_TOLERANCE).then(|| self.turn_towards(heading_error))
    }

    /// From `pose` to the look-ahead point on the plan, `(dx, dz)`.
    fn to_look_ahead(&self, pose: &UnicycleState) -> (f64, f64) {
        let near = self.plan.point_at(self.progress + self.cfg.lookahead);
        (near[0] - pose.x, near[1] - pose.z)
    }

    /// Braking and turning on the spot towards a heading `heading_error` away, as fast as
    /// the window allows.
    fn turn_towards(&self, heading_error: f64) -> Command {
        let c = self.cfg;
        let period = 1.0 / c.rate_hz;
        let (w_lo, w_hi) = self.turn_window();
        Command {
            v: (self.last.v - c.acc_lin * period).max(0.0),
            w: (c.rotate_gain * heading_error).clamp(w_lo, w_hi),
        }
    }

    /// At the goal of a plan that asks to look around: brake and turn left until the robot
    /// has turned `look_around_deg`; `None` once it has (the turn stays done for a new plan to
    /// the same goal) or when the plan does not ask.
    fn turn_round(&mut self, pose: &UnicycleState) -> Option<Command> {
        let c = self.cfg;
        let full = c.look_around_deg.to_radians();
        let turn = self.look_around.as_mut()?;
        if turn.turned >= full {
            return None;
        }
        if let Some(last) = turn.last_yaw {
            turn.turned += wrap_angle(pose.yaw - last).abs();
        }
        turn.last_yaw = Some(pose.yaw);
        if turn.turned >= full {
            return None;
        }
        let period = 1.0 / c.rate_hz;
        let (w_lo, w_hi) = self.turn_window();
        Some(Command {
            v: (self.last.v - c.acc_lin * period).max(0.0),
            w: c.look_around_w.min(c.w_max).clamp(w_lo, w_hi),
        })
    }

    /// The turn rates reachable from the last command within one control period.
    fn turn_window(&self) -> (f64, f64) {
        let c = self.cfg;
        let period = 1.0 / c.rate_hz;
        let w0 = self.last.w;
        (
            (w0 - c.acc_ang * period).max(-c.w_max),
            (w0 + c.acc_ang * period).min(c.w_max),
        )
    }

    /// Samples `V_s ∩ V_d` (speed capped so that the robot can stop at the goal), keeps the
    /// admissible arcs and returns the cheapest by the critics, with the number of arcs.
    fn search(
        &mut self,
        pose: &UnicycleState,
        to_goal: f64,
        now: f64,
        seen: &mut impl FnMut(&Sampled),
    ) -> (Option<Command>, usize) {
        let c = self.cfg;
        let period = 1.0 / c.rate_hz;
        let v_cap = c.v_max.min((2.0 * c.acc_lin * to_goal).sqrt());
        let v_lo = (self.last.v - c.acc_lin * period).max(c.v_min);
        let v_hi = (self.last.v + c.acc_lin * period).min(v_cap).max(v_lo);
        let (w_lo, w_hi) = self.turn_window();
        let field = self.field.as_ref().expect("checked by preflight");
        // Collision means the footprint reaching an obstacle. A robot that already stands
        // closer than that (by the map's estimate) may still take arcs that do not go deeper,
        // and gets out first ([`Escape`]).
        let here = field.clearance(pose.x, pose.z) - c.radius;
        let view = StepView {
            plan: &self.plan,
            from: (self.progress - c.plan_backtrack).max(0.0),
            window: c.lookahead + c.arc_locate_margin,
            last_turn: self.last_turn,
            recent_flip: self.recent_flip(now),
            clearance_here: here,
        };
        for k in &mut self.critics {
            k.critic.prepare(&view);
        }
        let lethal = here.min(0.0) - 1e-3;
        let mut best: Option<(f64, Command)> = None;
        let mut escape = if here < 0.0 {
            let by = *self.escape_by.get_or_insert(now + c.escape_s);
            Some(Escape::new(field, pose, here, by - now, period))
        } else {
            self.escape_by = None;
            None
        };
        let mut arcs = 0;
        for i in 0..c.samples_v {
            // Capped: the last sample's rounding would pass the limit by an ulp, which the
            // robot's command check (at the body's limit) refuses.
            let v = (v_lo + (v_hi - v_lo) * i as f64 / (c.samples_v - 1) as f64).min(v_hi);
            for j in 0..c.samples_w {
                let w = (w_lo + (w_hi - w_lo) * j as f64 / (c.samples_w - 1) as f64).min(w_hi);
                arcs += 1;
                let Some(arc) = simulate(&c, field, &view, pose, lethal, (v, w)) else {
                    seen(&Sampled::inadmissible(v, w));
                    continue;
                };
                let mut scores = [0.0; critics::COUNT];
                for (s, k) in scores.iter_mut().zip(&self.critics) {
                    *s = k.weight * k.critic.score(&arc, &view);
                }
                let cost: f64 = scores.iter().sum();
                seen(&Sampled {
                    v,
                    w,
                    arc: Some(arc),
                    scores: &scores,
                    cost,
                });
                if let Some(e) = escape.as_mut() {
                    e.consider(&arc, cost, c.radius, i == 0);
                }
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, Command { v, w }));
                }
            }
        }
        let chosen = match escape {
            Some(e) => e.out(),
            None => best.map(|b| b.1),
        };
        (chosen, arcs)
    }

    /// Whether the last turn-direction reversal was recent, with little progress since.
    fn recent_flip(&self, now: f64) -> bool {
        self.flip_count > 0 && {
            let (t, p) = self.flips[(self.flip_count - 1) % FLIPS];
            now - t < self.cfg.flip_recent_s && self.progress - p < self.cfg.flip_recent_progress
        }
    }

    /// Records a reversal of the turn direction by `cmd`; whether the robot now oscillates
    /// (many reversals within the window with little progress).
    fn oscillating(&mut self, cmd: Command, now: f64) -> bool {
        let c = self.cfg;
        let turn = turn_of(cmd.w, c.turn_threshold);
        if turn == 0.0 {
            return false;
        }
        if self.last_turn != 0.0 && turn != self.last_turn {
            self.flips[self.flip_count % FLIPS] = (now, self.progress);
            self.flip_count += 1;
            let n = c.oscillation_flips.min(FLIPS);
            if self.flip_count >= n {
                let oldest = self.flips[(self.flip_count - n) % FLIPS];
                if now - oldest.0 < c.oscillation_window
                    && self.progress - oldest.1 < c.oscillation_progress
                {
                    // Latched with the turn direction it had before this reversal.
                    return true;
                }
            }
        }
        self.last_turn = turn;
        false
    }
}

/// The way out for a robot inside its footprint's clearance (by the map's estimate: a live
/// map that grew an obstacle beside it), which comes before following the plan, by a
/// deadline (`escape_s` from when the robot found itself inside). Of the admissible arcs
/// (none goes deeper), the critics' best among those that have the robot out by then; while
/// none does (from rest, say), the one that has it clearest by then; past the deadline (or
/// where none has it any clearer by then), the critics' best among those that end clearer,
/// then among those that drive on no deeper (a stretch narrower than the footprint, to where
/// it widens); where none does, the turn on the spot (of the slowest speed's arcs) towards
/// where the clearance rises. Weighing the plan against clearance alone, the critics had
/// kept such a robot still, facing a way that ran on past the obstacle: every arc along it
/// first went a few millimetres deeper. Taking the critics' best of every arc that ended any
/// clearer, or that would be out within a time counted afresh each step, a robot beside a
/// wall its way ran along slid on inside its clearance for metres, since the best such arc
/// leaves the getting out to its end (one touched the true house so, past a monocular map's
/// error).
struct Escape<'a> {
    field: &'a ObstacleField,
    pose: UnicycleState,
    /// Clearance beyond the footprint where the robot stands (negative), m.
    here: f64,
    /// The time left until the robot is to be out (one period once that time is past), s,
    /// and whether it is still ahead.
    within: f64,
    soon: bool,
    /// The cheapest arc that has the robot out by then.
    out: Option<(f64, Command)>,
    /// Before then: the arc that has it clearest by then, and its clearance.
    clearest: Option<(f64, Command)>,
    /// The cheapest arc that ends clearer than the robot stands.
    clearer: Option<(f64, Command)>,
    /// The cheapest arc that drives on no deeper than the robot stands.
    along: Option<(f64, Command)>,
    /// The slowest speed's admissible arcs that turn furthest each way.
    turns: Option<(Command, Command)>,
}

impl<'a> Escape<'a> {
    fn new(
        field: &'a ObstacleField,
        pose: &UnicycleState,
        here: f64,
        left: f64,
        period: f64,
    ) -> Self {
        Self {
            field,
            pose: *pose,
            here,
            within: left.max(period),
            soon: left > 0.0,
            out: None,
            clearest: None,
            clearer: None,
            along: None,
            turns: None,
        }
    }

    /// An admissible arc and its critics' cost; `slowest` if of the lowest speed sampled.
    fn consider(&mut self, arc: &Arc, cost: f64, radius: f64, slowest: bool) {
        let cmd = Command { v: arc.v, w: arc.w };
        let clear = |p: UnicycleState| self.field.clearance(p.x, p.z) - radius;
        let end = clear(arc.end);
        // Where the arc has the robot by then (its end, if it ends sooner on a collision).
        let then = clear(self.pose.step(arc.v, arc.w, self.within)).min(end);
        if then >= 0.0 && self.out.is_none_or(|(c, _)| cost < c) {
            self.out = Some((cost, cmd));
        }
        if self.soon && then - self.here > 1e-3 && self.clearest.is_none_or(|(c, _)| then > c) {
            self.clearest = Some((then, cmd));
        }
        let gain = end - self.here;
        if gain > 1e-3 && self.clearer.is_none_or(|(c, _)| cost < c) {
            self.clearer = Some((cost, cmd));
        }
        let level = then.min(arc.min_clearance) >= self.here - 1e-4;
        if arc.v > 0.0 && gain >= 0.0 && level && self.along.is_none_or(|(c, _)| cost < c) {
            self.along = Some((cost, cmd));
        }
        if slowest {
            let (lo, hi) = self.turns.get_or_insert((cmd, cmd));
            if cmd.w < lo.w {
                *lo = cmd;
            }
            if cmd.w > hi.w {
                *hi = cmd;
            }
        }
    }

    /// The command out; `None` when nothing is admissible.
    fn out(&self) -> Option<Command> {
        if let Some((_, cmd)) = self.out.or(self.clearest).or(self.clearer).or(self.along) {
            return Some(cmd);
        }
        let (lo, hi) = self.turns?;
        let (gx, gz) = self.field.slope(self.pose.x, self.pose.z);
        let towards = wrap_angle(yaw_of_direction(gx, gz) - self.pose.yaw);
        Some(if towards > 0.0 { hi } else { lo })
    }
}

/// Simulates the arc `(v, w)` from `pose` for `sim_time`; a clearance at or below `lethal`
/// is a collision. Its end is the last pose before a collision; the obstacle critic looks at
/// the stretch the robot would cover before it could stop (plus `watch_margin`), which is
/// what this step commits it to. `None` when the arc is not admissible (`V_a`: the robot
/// cannot brake before its first collision).
fn simulate(
    c: &ControllerConfig,
    field: &ObstacleField,
    view: &StepView,
    pose: &UnicycleState,
    lethal: f64,
    (v, w): (f64, f64),
) -> Option<Arc> {
    let steps = (c.sim_time / c.dt).round().max(1.0) as usize;
    let braking = v * v / (2.0 * c.acc_lin);
    let watch = braking + c.watch_margin;
    let mut end = *pose;
    let mut min_clearance = f64::INFINITY;
    let mut collision_at = f64::INFINITY;
    for (k, pose_k) in (1..=steps).zip(pose.rollout(v, w, c.dt)) {
        let travelled = v * c.dt * k as f64;
        let clear = field.clearance(pose_k.x, pose_k.z) - c.radius;
        if clear <= lethal {
            collision_at = travelled;
            break;
        }
        if travelled <= watch || k == 1 {
            min_clearance = min_clearance.min(clear);
        }
        end = pose_k;
    }
    if braking + c.brake_margin >= collision_at {
        return None;
    }
    let (end_s, end_offset) = view.plan.locate([end.x, end.z], view.from, view.window);
    Some(Arc {
        v,
        w,
        end,
        min_clearance,
        end_s,
        end_offset,
    })
}
