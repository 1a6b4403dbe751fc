//! How the controller node takes a plan in, shared by the node and its replay so that a
//! replay follows plans exactly as the node did: a plan it follows already is no news; a new
//! way to the exploration target it is driving to renews the plan (the turn on the spot there
//! and the time without progress go on); any other plan starts following over, with a turn
//! on the spot at its end if it is an exploration plan.

use crate::dwa::Dwa;

/// The plan followed: its id, whether it explores, and its goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanIntake {
    id: u64,
    explore: bool,
    goal: [f64; 3],
}

impl Default for PlanIntake {
    fn default() -> Self {
        Self {
            id: 0,
            explore: false,
            goal: [0.0; 3],
        }
    }
}

impl PlanIntake {
    /// The id of the plan followed (0 before the first).
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Hands `dwa` plan `id` (`waypoints` to `goal`, an exploration plan if `explore`),
    /// received at `now`, unless it is the one followed; whether it is new.
    pub fn take(
        &mut self,
        dwa: &mut Dwa,
        (id, explore, goal): (u64, bool, [f64; 3]),
        waypoints: &[[f64; 3]],
        now: f64,
    ) -> bool {
        if id == self.id {
            return false;
        }
        let same_target = self.explore
            && explore
            && (goal[0] - self.goal[0]).hypot(goal[2] - self.goal[2]) < dwa.config().goal_tolerance;
        if same_target {
            dwa.renew_plan(waypoints, now);
        } else {
            dwa.set_plan(waypoints, now);
            if explore {
                dwa.look_around_at_goal();
            }
        }
        *self = Self { id, explore, goal };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControllerConfig, Status};
    use image::{GrayImage, Luma, RgbImage};
    use navone_runtime::map::{MapMeta, OCC_FREE};
    use navone_runtime::unicycle::UnicycleState;
    use navone_runtime::TopDownMap;

    /// A robot standing at the end of its plans in an empty 2 m square.
    fn at_goal() -> Dwa {
        let map = TopDownMap::new(
            MapMeta::at_origin(40, 40, 0.05),
            RgbImage::new(40, 40),
            GrayImage::new(40, 40),
            GrayImage::from_pixel(40, 40, Luma([OCC_FREE])),
        )
        .unwrap();
        let mut dwa = Dwa::new(ControllerConfig::default());
        dwa.set_map(&map);
        dwa
    }

    #[test]
    fn an_exploration_plan_turns_round_once_at_its_target_however_often_renewed() {
        let mut dwa = at_goal();
        let mut intake = PlanIntake::default();
        let way = [[0.5, 0.0, 1.0], [1.0, 0.0, 1.0]];
        let goal = way[1];
        let mut pose = UnicycleState {
            x: 1.0,
            z: 1.0,
            yaw: 0.0,
        };
        let period = 1.0 / dwa.config().rate_hz;
        let mut t = 0.0;
        let mut step = |dwa: &mut Dwa| {
            dwa.update_pose(pose, t);
            dwa.touch_plan(t);
            let out = dwa.step(t);
            pose = pose.step(out.cmd.v, out.cmd.w, period);
            t += period;
            out.status
        };
        assert!(intake.take(&mut dwa, (3, true, goal), &way, 0.0));
        assert_eq!(step(&mut dwa), Status::Rotating, "looks round first");
        assert!(
            !intake.take(&mut dwa, (3, true, goal), &way, 0.0),
            "no news"
        );
        let mut steps = 1;
        while step(&mut dwa) == Status::Rotating {
            assert!(steps < 400, "still turning after {steps} steps");
            steps += 1;
        }
        // A new way to the same target once the turn is done: no second turn.
        assert!(intake.take(&mut dwa, (4, true, [1.01, 0.0, 1.0]), &way, 0.0));
        assert_eq!(intake.id(), 4);
        assert_eq!(step(&mut dwa), Status::Reached);
        // A navigation plan, then an exploration plan to the same point: a turn afresh.
        assert!(intake.take(&mut dwa, (5, false, goal), &way, 0.0));
        assert_eq!(step(&mut dwa), Status::Reached);
        assert!(intake.take(&mut dwa, (6, true, goal), &way, 0.0));
        assert_eq!(step(&mut dwa), Status::Rotating);
    }
}
