//! Speed below the maximum, as a share of it: the robot prefers to keep moving.

use super::{Arc, Critic, StepView};

pub struct Forward {
    v_max: f64,
}

impl Forward {
    pub fn new(v_max: f64) -> Self {
        Self { v_max }
    }
}

impl Critic for Forward {
    fn name(&self) -> &'static str {
        "forward"
    }

    fn score(&self, arc: &Arc, _: &StepView) -> f64 {
        (self.v_max - arc.v) / self.v_max
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn full_speed_costs_nothing_and_standing_costs_one() {
        let plan = straight_plan();
        let (c, step) = (Forward::new(0.5), view(&plan));
        let mut a = arc(&plan, 1.0, 0.0, ALONG_X);
        a.v = 0.5;
        assert_eq!(c.score(&a, &step), 0.0);
        a.v = 0.0;
        assert_eq!(c.score(&a, &step), 1.0);
    }
}
