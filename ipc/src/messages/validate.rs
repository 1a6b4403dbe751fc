//! Checking a message from another process before a node uses it: finite numbers, known
//! codes, counts within their arrays, UTF-8 text, and stamps that are not from the future
//! (beyond [`navone_runtime::clock::FUTURE_TOLERANCE_NS`]). A node never reads a field of a message
//! that failed here; the harness rejects it ([`crate::NodeHarness::reject`]).

use super::{
    ControllerStatusMsg, InstructionMsg, MessageError, MissionStatusMsg, NodeStatusMsg, PlanMsg,
    PoseMsg, ReplanMsg, VelocityMsg, MAX_INSTRUCTION_BYTES, MAX_WAYPOINTS,
};
use navone_runtime::clock::from_the_future;

pub trait Validate {
    /// Checks the message against the receiver's `CLOCK_MONOTONIC`, `now_ns`.
    fn validate(&self, now_ns: u64) -> Result<(), MessageError>;
}

fn stamp(what: &'static str, stamp_ns: u64, now_ns: u64) -> Result<(), MessageError> {
    if from_the_future(stamp_ns, now_ns) {
        return Err(MessageError::FromTheFuture {
            what,
            ahead_ms: stamp_ns.saturating_sub(now_ns) as f64 * 1e-6,
        });
    }
    Ok(())
}

fn finite(what: &'static str, values: &[f64]) -> Result<(), MessageError> {
    match values.iter().all(|v| v.is_finite()) {
        true => Ok(()),
        false => Err(MessageError::NotFinite { what }),
    }
}

fn known(what: &'static str, known: bool, value: u32) -> Result<(), MessageError> {
    match known {
        true => Ok(()),
        false => Err(MessageError::UnknownCode { what, value }),
    }
}

impl Validate for PoseMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("pose", self.stamp_ns, now_ns)?;
        finite("pose position", &self.position)?;
        finite("pose orientation", &self.orientation)?;
        let norm = self.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(MessageError::Invalid {
                what: "pose orientation",
                problem: format!("quaternion of norm {norm}; expected a unit quaternion"),
            });
        }
        known("pose frame", self.frame.is_known(), self.frame.0)
    }
}

impl Validate for VelocityMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("velocity command", self.stamp_ns, now_ns)?;
        finite("velocity command", &[self.v, self.w])
    }
}

impl Validate for PlanMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("plan", self.stamp_ns, now_ns)?;
        if self.len as usize > MAX_WAYPOINTS {
            return Err(MessageError::TooManyWaypoints {
                len: self.len as usize,
            });
        }
        if self.len == 0 {
            return Err(MessageError::Invalid {
                what: "plan",
                problem: "no waypoints".into(),
            });
        }
        finite("plan goal", &self.goal)?;
        finite("plan waypoints", self.waypoints().as_flattened())?;
        if !(self.plan_ms.is_finite() && self.plan_ms >= 0.0) {
            return Err(MessageError::NotFinite { what: "plan_ms" });
        }
        known("plan kind", self.kind.is_known(), self.kind.0)
    }
}

impl Validate for ControllerStatusMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("controller status", self.stamp_ns, now_ns)?;
        if self.cross_track_m.is_nan() {
            return Err(MessageError::NotFinite {
                what: "controller status cross-track error",
            });
        }
        finite("controller status", &[self.progress_m, self.plan_length_m])?;
        known("controller state", self.state.is_known(), self.state.0)?;
        let n = self.reason.iter().position(|&b| b == 0).unwrap_or(24);
        std::str::from_utf8(&self.reason[..n]).map_err(|_| MessageError::Invalid {
            what: "controller status reason",
            problem: "not UTF-8".into(),
        })?;
        Ok(())
    }
}

impl Validate for InstructionMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("instruction", self.stamp_ns, now_ns)?;
        if self.has_goal > 1 {
            return Err(MessageError::Invalid {
                what: "instruction has_goal",
                problem: format!("{}; expected 0 or 1", self.has_goal),
            });
        }
        if let Some(goal) = self.goal() {
            finite("instruction goal", &goal)?;
        }
        if self.len as usize > MAX_INSTRUCTION_BYTES {
            return Err(MessageError::InstructionTooLong {
                len: self.len as usize,
            });
        }
        self.text().map(|_| ())
    }
}

impl Validate for MissionStatusMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("mission status", self.stamp_ns, now_ns)?;
        if self.goal_distance_m.is_infinite() || self.goal_distance_m < 0.0 {
            return Err(MessageError::Invalid {
                what: "mission status goal distance",
                problem: format!("{}; expected ≥ 0 or NaN (none)", self.goal_distance_m),
            });
        }
        known("mission state", self.state.is_known(), self.state.0)?;
        self.reason().map(|_| ())
    }
}

impl Validate for ReplanMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("replan request", self.stamp_ns, now_ns)?;
        known("replan reason", self.reason.is_known(), self.reason.0)?;
        known("replan kind", self.kind.is_known(), self.kind.0)
    }
}

impl Validate for NodeStatusMsg {
    fn validate(&self, now_ns: u64) -> Result<(), MessageError> {
        stamp("heartbeat", self.stamp_ns, now_ns)?;
        known("node state", self.state.is_known(), self.state.0)?;
        let n = self
            .name
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(self.name.len());
        match std::str::from_utf8(&self.name[..n]) {
            Ok(name) if !name.is_empty() => Ok(()),
            _ => Err(MessageError::Invalid {
                what: "heartbeat",
                problem: "node name empty or not UTF-8".into(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{now_ns, PlanKind};
    use navone_runtime::Pose;

    #[test]
    fn good_messages_pass_and_each_defect_is_named() {
        let now = now_ns();
        let pose = PoseMsg::new(&Pose::from_yaw(1.0, 0.0, 2.0, 0.5), 1, now);
        assert_eq!(pose.validate(now), Ok(()));
        let mut bad = pose;
        bad.position[0] = f64::NAN;
        assert_eq!(
            bad.validate(now),
            Err(MessageError::NotFinite {
                what: "pose position"
            })
        );
        let mut bad = pose;
        bad.stamp_ns = u64::MAX;
        assert!(bad
            .validate(now)
            .unwrap_err()
            .to_string()
            .contains("future"));
        let mut bad = pose;
        bad.orientation = [0.0, 0.0, 0.0, 2.0];
        assert!(bad.validate(now).is_err());

        let cmd = VelocityMsg {
            stamp_ns: now,
            v: f64::INFINITY,
            ..Default::default()
        };
        assert!(cmd.validate(now).is_err());

        let mut plan = PlanMsg::new(&[[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]]).unwrap();
        assert_eq!(plan.validate(now_ns()), Ok(()));
        plan.len = 10_000;
        assert!(matches!(
            plan.validate(now_ns()),
            Err(MessageError::TooManyWaypoints { len: 10_000 })
        ));
        plan.len = 2;
        plan.kind = PlanKind(9);
        assert!(plan
            .validate(now_ns())
            .unwrap_err()
            .to_string()
            .contains("plan kind 9"));

        let mut text = InstructionMsg::new(1, "go").unwrap();
        text.text[0] = 0xff;
        assert_eq!(
            text.validate(now_ns()),
            Err(MessageError::InstructionNotUtf8)
        );
        text.len = u32::MAX;
        assert!(text.validate(now_ns()).is_err());
    }
}
