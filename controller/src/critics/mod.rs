//! The DWA's critics, after Nav2's DWB: each scores one simulated arc (lower is better), the
//! controller sums their weighted scores and drives the cheapest arc. A critic prepares once
//! per control step from what the step knows ([`StepView`]) and then scores every arc
//! ([`Arc`]), so the arc loop stays free of allocation and of repeated set-up.

mod forward;
mod goal_alignment;
mod goal_distance;
mod obstacle;
mod oscillation;
mod path_alignment;
mod path_distance;

pub use forward::Forward;
pub use goal_alignment::GoalAlignment;
pub use goal_distance::GoalDistance;
pub use obstacle::Obstacle;
pub use oscillation::Oscillation;
pub use path_alignment::PathAlignment;
pub use path_distance::PathDistance;

use crate::config::ControllerConfig;
use crate::plan::PlanPath;
use navone_runtime::unicycle::UnicycleState;

/// What every critic may look at in one control step.
pub struct StepView<'a> {
    pub plan: &'a PlanPath,
    /// Arc lengths of the plan searched for an arc's end: `from .. from + window`.
    pub from: f64,
    pub window: f64,
    /// The last command's turn direction (−1, 0, 1).
    pub last_turn: f64,
    /// The turn direction reversed recently with little progress since.
    pub recent_flip: bool,
    /// Clearance beyond the footprint where the robot stands, m.
    pub clearance_here: f64,
}

/// One simulated arc, with its end located on the plan once for every critic.
#[derive(Debug, Clone, Copy)]
pub struct Arc {
    pub v: f64,
    pub w: f64,
    /// The last pose before a collision (or the horizon).
    pub end: UnicycleState,
    /// Least clearance beyond the footprint over the stretch the robot commits to, m.
    pub min_clearance: f64,
    /// Arc length of the end's projection onto the plan, and its distance to the plan.
    pub end_s: f64,
    pub end_offset: f64,
}

pub trait Critic {
    fn name(&self) -> &'static str;
    /// Called once per control step before any arc is scored.
    fn prepare(&mut self, _step: &StepView) {}
    /// The arc's cost before weighting.
    fn score(&self, arc: &Arc, step: &StepView) -> f64;
}

/// A critic and its weight.
pub struct Weighted {
    pub weight: f64,
    pub critic: Box<dyn Critic + Send>,
}

/// How many critics a controller has.
pub const COUNT: usize = 7;

/// The critics of `cfg` with their weights, in the order their scores are summed.
pub fn from_config(cfg: &ControllerConfig) -> Vec<Weighted> {
    let w = cfg.weights;
    let list: [(f64, Box<dyn Critic + Send>); COUNT] = [
        (
            w.obstacle,
            Box::new(Obstacle::new(cfg.inflation, cfg.obstacle_full_speed)),
        ),
        (w.path_distance, Box::new(PathDistance)),
        (
            w.path_alignment,
            Box::new(PathAlignment::new(cfg.align_ahead)),
        ),
        (w.goal_distance, Box::new(GoalDistance)),
        (
            w.goal_alignment,
            Box::new(GoalAlignment::new(cfg.lookahead)),
        ),
        (w.forward, Box::new(Forward::new(cfg.v_max))),
        (
            w.oscillation,
            Box::new(Oscillation::new(cfg.turn_threshold)),
        ),
    ];
    list.into_iter()
        .map(|(weight, critic)| Weighted { weight, critic })
        .collect()
}

/// The turn direction of a turn rate: 0 below `threshold` (rad/s), else its sign.
pub fn turn_of(w: f64, threshold: f64) -> f64 {
    if w.abs() > threshold {
        w.signum()
    } else {
        0.0
    }
}

#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// A straight plan along +X from (0, 0) to (10, 0).
    pub fn straight_plan() -> PlanPath {
        let mut p = PlanPath::default();
        p.set(&[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]);
        p
    }

    pub fn view(plan: &PlanPath) -> StepView<'_> {
        StepView {
            plan,
            from: 0.0,
            window: 20.0,
            last_turn: 0.0,
            recent_flip: false,
            clearance_here: f64::INFINITY,
        }
    }

    /// An arc ending at `(x, z)` with heading `yaw`, located on `plan`.
    pub fn arc(plan: &PlanPath, x: f64, z: f64, yaw: f64) -> Arc {
        let (end_s, end_offset) = plan.locate([x, z], 0.0, 20.0);
        Arc {
            v: 0.3,
            w: 0.0,
            end: UnicycleState { x, z, yaw },
            min_clearance: 1.0,
            end_s,
            end_offset,
        }
    }

    /// Heading along +X (forward is `(-sin yaw, -cos yaw)`).
    pub const ALONG_X: f64 = -std::f64::consts::FRAC_PI_2;
}
