//! Closeness to obstacles: 0 with at least `inflation` of clearance beyond the footprint over
//! the stretch the robot commits to, rising linearly to 1 at contact.

use super::{Arc, Critic, StepView};

pub struct Obstacle {
    inflation: f64,
}

impl Obstacle {
    pub fn new(inflation: f64) -> Self {
        Self { inflation }
    }
}

impl Critic for Obstacle {
    fn name(&self) -> &'static str {
        "obstacle"
    }

    fn score(&self, arc: &Arc, _: &StepView) -> f64 {
        (1.0 - arc.min_clearance / self.inflation).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn free_arcs_cost_nothing_and_contact_costs_one() {
        let plan = straight_plan();
        let (c, step) = (Obstacle::new(0.2), view(&plan));
        let mut a = arc(&plan, 1.0, 0.0, ALONG_X);
        a.min_clearance = 0.5;
        assert_eq!(c.score(&a, &step), 0.0);
        a.min_clearance = 0.1;
        assert!((c.score(&a, &step) - 0.5).abs() < 1e-12);
        a.min_clearance = -0.05;
        assert_eq!(c.score(&a, &step), 1.0);
    }
}
