//! Plan length still ahead of the arc end's projection onto the plan, m.

use super::{Arc, Critic, StepView};

pub struct GoalDistance;

impl Critic for GoalDistance {
    fn name(&self) -> &'static str {
        "goal_distance"
    }

    fn score(&self, arc: &Arc, step: &StepView) -> f64 {
        step.plan.length() - arc.end_s
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn arcs_that_get_further_along_cost_less() {
        let plan = straight_plan();
        let step = view(&plan);
        let near = GoalDistance.score(&arc(&plan, 2.0, 0.0, ALONG_X), &step);
        let far = GoalDistance.score(&arc(&plan, 3.5, 0.2, ALONG_X), &step);
        assert!((near - 8.0).abs() < 1e-12 && (far - 6.5).abs() < 1e-12);
    }
}
