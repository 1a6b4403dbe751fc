//! Distance to the plan of a point `ahead` metres in front of the arc's end: an arc that
//! ends on the plan but heads away from it scores worse than one that follows it.

use super::{Arc, Critic, StepView};

pub struct PathAlignment {
    ahead: f64,
}

impl PathAlignment {
    pub fn new(ahead: f64) -> Self {
        Self { ahead }
    }
}

impl Critic for PathAlignment {
    fn name(&self) -> &'static str {
        "path_alignment"
    }

    fn score(&self, arc: &Arc, step: &StepView) -> f64 {
        let e = arc.end;
        let ahead = [
            e.x - e.yaw.sin() * self.ahead,
            e.z - e.yaw.cos() * self.ahead,
        ];
        step.plan.distance(ahead, step.from, step.window)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn heading_along_the_plan_beats_heading_off_it() {
        let plan = straight_plan();
        let (c, step) = (PathAlignment::new(0.3), view(&plan));
        let along = c.score(&arc(&plan, 2.0, 0.0, ALONG_X), &step);
        // Turned 90° off the plan (towards +Z): the point ahead is 0.3 m off it.
        let across = c.score(&arc(&plan, 2.0, 0.0, std::f64::consts::PI), &step);
        assert!(along.abs() < 1e-12);
        assert!((across - 0.3).abs() < 1e-9, "{across}");
    }
}
