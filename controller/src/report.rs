//! What the controller node reports in its status: a step's outcome as a state and reason,
//! and the reasons it holds the robot still without stepping at all (the loop not whole).
//! A replay of the node reads the same words back.

use crate::dwa::{BlockReason, Status, StopReason};
use navone_ipc::messages::ControllerState;

/// Why the node holds the robot still without a control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// The planner's heartbeat is missing.
    PlannerDown,
    /// The supervisor says the loop is not whole (a node down, a restart).
    SupervisorHolding,
    /// The supervisor's heartbeat stopped.
    SupervisorLost,
    /// No supervisor has spoken yet.
    NoSupervisor,
}

impl Hold {
    pub const ALL: [Hold; 4] = [
        Hold::PlannerDown,
        Hold::SupervisorHolding,
        Hold::SupervisorLost,
        Hold::NoSupervisor,
    ];

    /// The status reason (its state is `stopped`).
    pub fn reason(self) -> &'static str {
        match self {
            Hold::PlannerDown => "planner_down",
            Hold::SupervisorHolding => "supervisor_holding",
            Hold::SupervisorLost => "supervisor_lost",
            Hold::NoSupervisor => "no_supervisor",
        }
    }

    /// The hold a status reason names, if it names one.
    pub fn of_reason(reason: &str) -> Option<Hold> {
        Hold::ALL.into_iter().find(|h| h.reason() == reason)
    }
}

/// A step's outcome as the status message says it: its state and reason.
pub fn reported(status: Status) -> (ControllerState, &'static str) {
    match status {
        Status::Following | Status::Rotating => (ControllerState::FOLLOWING, ""),
        Status::Braking => (ControllerState::FOLLOWING, "braking"),
        Status::Reached => (ControllerState::REACHED, ""),
        Status::Blocked(why) => (
            ControllerState::BLOCKED,
            match why {
                BlockReason::NoAdmissibleVelocity => "no_admissible_velocity",
                BlockReason::NoProgress => "no_progress",
                BlockReason::Oscillation => "oscillation",
            },
        ),
        Status::Stopped(why) => (
            ControllerState::STOPPED,
            match why {
                StopReason::NoMap => "no_map",
                StopReason::NoPlan => "no_plan",
                StopReason::StalePose => "stale_pose",
                StopReason::StalePlan => "stale_plan",
            },
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_reads_back_from_its_reason_and_no_step_reason_is_a_hold() {
        for h in Hold::ALL {
            assert_eq!(Hold::of_reason(h.reason()), Some(h));
        }
        let steps = [
            Status::Braking,
            Status::Blocked(BlockReason::NoProgress),
            Status::Stopped(StopReason::StalePose),
        ];
        for s in steps {
            assert_eq!(Hold::of_reason(reported(s).1), None, "{s:?}");
        }
    }
}
