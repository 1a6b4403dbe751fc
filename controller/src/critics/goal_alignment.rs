//! Heading error at the arc's end towards the plan's point `lookahead` metres beyond the
//! end's projection, as a share of π.

use super::{Arc, Critic, StepView};
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};

pub struct GoalAlignment {
    lookahead: f64,
}

impl GoalAlignment {
    pub fn new(lookahead: f64) -> Self {
        Self { lookahead }
    }
}

impl Critic for GoalAlignment {
    fn name(&self) -> &'static str {
        "goal_alignment"
    }

    fn score(&self, arc: &Arc, step: &StepView) -> f64 {
        let aim = step.plan.point_at(arc.end_s + self.lookahead);
        let (x, z) = (arc.end.x, arc.end.z);
        let to_aim = yaw_of_direction(aim[0] - x, aim[1] - z);
        wrap_angle(to_aim - arc.end.yaw).abs() / std::f64::consts::PI
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn facing_the_aim_point_costs_nothing_and_facing_away_costs_one() {
        let plan = straight_plan();
        let (c, step) = (GoalAlignment::new(0.6), view(&plan));
        assert!(c.score(&arc(&plan, 2.0, 0.0, ALONG_X), &step) < 1e-12);
        let back = c.score(&arc(&plan, 2.0, 0.0, FRAC_PI_2), &step);
        assert!((back - 1.0).abs() < 1e-12, "{back}");
    }
}
