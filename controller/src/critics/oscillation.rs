//! Reversing the turn direction of the last command, but only right after a recent reversal
//! with little progress since (as Nav2's critic), so that a needed change of direction is
//! not penalised.

use super::{turn_of, Arc, Critic, StepView};

pub struct Oscillation {
    /// Turn rates below this (rad/s) count as straight.
    turn_threshold: f64,
    /// Prepared per step: the penalty applies at all.
    armed: bool,
    last_turn: f64,
}

impl Oscillation {
    pub fn new(turn_threshold: f64) -> Self {
        Self {
            turn_threshold,
            armed: false,
            last_turn: 0.0,
        }
    }
}

impl Critic for Oscillation {
    fn name(&self) -> &'static str {
        "oscillation"
    }

    fn prepare(&mut self, step: &StepView) {
        self.armed = step.recent_flip;
        self.last_turn = step.last_turn;
    }

    fn score(&self, arc: &Arc, _: &StepView) -> f64 {
        let turn = turn_of(arc.w, self.turn_threshold);
        f64::from(self.armed && turn != 0.0 && turn != self.last_turn)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn only_a_reversal_after_a_recent_flip_is_penalised() {
        let plan = straight_plan();
        let mut step = view(&plan);
        step.last_turn = 1.0;
        let mut c = Oscillation::new(0.05);
        let mut a = arc(&plan, 1.0, 0.0, ALONG_X);
        a.w = -0.5;
        c.prepare(&step);
        assert_eq!(c.score(&a, &step), 0.0, "no recent flip: free to reverse");
        step.recent_flip = true;
        c.prepare(&step);
        assert_eq!(c.score(&a, &step), 1.0);
        a.w = 0.5;
        assert_eq!(c.score(&a, &step), 0.0, "the same direction");
        a.w = -0.01;
        assert_eq!(c.score(&a, &step), 0.0, "straight, below the threshold");
    }
}
