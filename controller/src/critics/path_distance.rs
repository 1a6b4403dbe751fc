//! Distance from the arc's end to the plan, m.

use super::{Arc, Critic, StepView};

pub struct PathDistance;

impl Critic for PathDistance {
    fn name(&self) -> &'static str {
        "path_distance"
    }

    fn score(&self, arc: &Arc, _: &StepView) -> f64 {
        arc.end_offset
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn an_arc_ending_off_the_plan_costs_its_offset() {
        let plan = straight_plan();
        let step = view(&plan);
        assert_eq!(
            PathDistance.score(&arc(&plan, 2.0, 0.0, ALONG_X), &step),
            0.0
        );
        let off = PathDistance.score(&arc(&plan, 2.0, 0.4, ALONG_X), &step);
        assert!((off - 0.4).abs() < 1e-12);
    }
}
