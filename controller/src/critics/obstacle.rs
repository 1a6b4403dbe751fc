//! Closeness to obstacles: 0 with at least `inflation` of clearance beyond the footprint over
//! the stretch the robot commits to, rising linearly to 1 at contact. Closeness beyond what
//! the robot has where it stands costs in proportion to the speed it is approached at, in
//! full from `full_speed`.
//!
//! The speed matters because the critic is weighed against progress along the plan, and
//! from rest the reachable arcs are short: where the plan runs into a passage narrower than
//! the footprint and the inflation, each gains a few centimetres along the plan and loses a
//! few millimetres of clearance, and at the full cost the clearance weighed more. The robot
//! stood at the passage, `following` at zero speed, until the plan was given up
//! (`no_progress`). A robot creeping towards a wall risks little; where it stands is no
//! choice of this step's (so a robot inside a passage is not drawn to stop there); and the
//! arcs' admissibility (braking before any contact) does not depend on this cost.

use super::{Arc, Critic, StepView};

pub struct Obstacle {
    inflation: f64,
    /// Speed from which closeness costs in full, m/s (0: at any speed).
    full_speed: f64,
}

impl Obstacle {
    pub fn new(inflation: f64, full_speed: f64) -> Self {
        Self {
            inflation,
            full_speed,
        }
    }
}

impl Critic for Obstacle {
    fn name(&self) -> &'static str {
        "obstacle"
    }

    fn score(&self, arc: &Arc, step: &StepView) -> f64 {
        let closeness = |clearance: f64| (1.0 - clearance / self.inflation).clamp(0.0, 1.0);
        let (there, here) = (closeness(arc.min_clearance), closeness(step.clearance_here));
        if there <= here || self.full_speed <= 0.0 {
            return there;
        }
        here + (there - here) * (arc.v.abs() / self.full_speed).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn free_arcs_cost_nothing_and_contact_costs_one() {
        let plan = straight_plan();
        let (c, step) = (Obstacle::new(0.2, 0.0), view(&plan));
        let mut a = arc(&plan, 1.0, 0.0, ALONG_X);
        a.min_clearance = 0.5;
        assert_eq!(c.score(&a, &step), 0.0);
        a.min_clearance = 0.1;
        assert!((c.score(&a, &step) - 0.5).abs() < 1e-12);
        a.min_clearance = -0.05;
        assert_eq!(c.score(&a, &step), 1.0);
    }

    #[test]
    fn coming_closer_than_the_robot_stands_costs_in_proportion_to_the_speed() {
        let plan = straight_plan();
        let c = Obstacle::new(0.2, 0.4);
        let mut step = view(&plan);
        step.clearance_here = 0.15;
        let mut a = arc(&plan, 1.0, 0.0, ALONG_X);
        let at = |a: &Arc, v: f64, clearance: f64| {
            c.score(
                &Arc {
                    v,
                    min_clearance: clearance,
                    ..*a
                },
                &step,
            )
        };
        // Where the robot stands (0.25) costs that at any speed, at rest too.
        assert!((at(&a, 0.0, 0.15) - 0.25).abs() < 1e-12);
        assert!((at(&a, 0.3, 0.15) - 0.25).abs() < 1e-12);
        // Closer (0.75 there): a quarter of the difference at a quarter of full speed, all
        // of it from full speed on.
        assert!((at(&a, 0.1, 0.05) - 0.375).abs() < 1e-12);
        assert!((at(&a, 0.4, 0.05) - 0.75).abs() < 1e-12);
        assert!((at(&a, 0.5, 0.05) - 0.75).abs() < 1e-12);
        // Clearer than where it stands: its own closeness, at any speed.
        assert_eq!(at(&a, 0.05, 0.2), 0.0);
        assert!((at(&a, 0.05, 0.17) - 0.15).abs() < 1e-12);
        // Without a full speed, closeness costs in full at any speed.
        let plain = Obstacle::new(0.2, 0.0);
        a.v = 0.05;
        a.min_clearance = 0.05;
        assert!((plain.score(&a, &step) - 0.75).abs() < 1e-12);
    }
}
