//! The mission as a ROS 2 user sees it on `/navone/status`: one JSON object, from what the
//! loop's channels say (the supervisor's mission, the instruction, the plan answering it,
//! the controller's state on that plan) and what the bridge itself waits for (odometry, the
//! map). How a mission ended (`reached`, `failed`) is the supervisor's word.

use navone_ipc::messages::{
    ControllerState, ControllerStatusMsg, InstructionMsg, MissionState, MissionStatusMsg, PlanMsg,
};
use navone_runtime::Pose;
use serde::Serialize;

/// One status message.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Status {
    /// `waiting`, `planning`, `driving`, `reached` or `failed`.
    pub state: &'static str,
    pub instruction: String,
    /// What it waits for, or what the controller says.
    pub reason: String,
    /// From the robot to the predicted goal, m.
    pub distance_to_goal_m: Option<f64>,
    /// Whether a localiser publishes `map → odom` (else identity is assumed).
    pub localised: bool,
    /// Messages from ROS 2 the bridge refused since it started.
    pub rejected: u64,
    /// Camera frames sent to the live mapper (absent without a camera).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_frames: Option<u64>,
}

/// What the bridge knows of the mission.
#[derive(Default)]
pub struct Mission {
    instruction: Option<(u64, String)>,
    plan: Option<PlanMsg>,
    controller: Option<ControllerStatusMsg>,
    supervisor: Option<MissionStatusMsg>,
}

/// What the bridge itself has.
pub struct Inputs<'a> {
    pub odom_topic: &'a str,
    pub instruction_topic: &'a str,
    pub odometry: bool,
    pub map: bool,
    pub localised: bool,
    pub pose: Option<Pose>,
    pub rejected: u64,
    /// The camera's colour topic and the frames sent to the mapper, with a camera.
    pub camera: Option<(&'a str, u64)>,
}

impl Mission {
    pub fn instruction(&mut self, m: &InstructionMsg) {
        if let Ok(text) = m.text() {
            self.instruction = Some((m.id, text.to_string()));
        }
    }

    pub fn plan(&mut self, m: &PlanMsg) {
        self.plan = Some(*m);
    }

    pub fn controller(&mut self, m: &ControllerStatusMsg) {
        self.controller = Some(*m);
    }

    pub fn supervisor(&mut self, m: &MissionStatusMsg) {
        self.supervisor = Some(*m);
    }

    /// The plan answering the current instruction, if there is one yet.
    fn current_plan(&self) -> Option<&PlanMsg> {
        let (id, _) = self.instruction.as_ref()?;
        self.plan.as_ref().filter(|p| p.instruction_id == *id)
    }

    pub fn status(&self, i: &Inputs) -> Status {
        let plan = self.current_plan();
        let distance = plan
            .zip(i.pose.as_ref())
            .map(|(p, pose)| (p.goal[0] - pose.position.x).hypot(p.goal[2] - pose.position.z));
        let (state, reason) = self.state(i, plan);
        Status {
            state,
            instruction: self
                .instruction
                .as_ref()
                .map(|(_, t)| t.clone())
                .unwrap_or_default(),
            reason,
            distance_to_goal_m: distance,
            localised: i.localised,
            rejected: i.rejected,
            camera_frames: i.camera.map(|(_, n)| n),
        }
    }

    fn state(&self, i: &Inputs, plan: Option<&PlanMsg>) -> (&'static str, String) {
        if !i.odometry {
            return (
                "waiting",
                format!("waiting for odometry on {}", i.odom_topic),
            );
        }
        if !i.map {
            let why = match i.camera {
                None => "waiting for the map".into(),
                Some((topic, 0)) => format!("waiting for the map: no camera frame yet on {topic}"),
                Some((_, n)) => {
                    format!("waiting for the map ({n} camera frames sent to the mapper)")
                }
            };
            return ("waiting", why);
        }
        if self.instruction.is_none() {
            return (
                "waiting",
                format!("waiting for an instruction on {}", i.instruction_topic),
            );
        }
        let current = self.instruction.as_ref().map(|(id, _)| *id);
        let ended = self
            .supervisor
            .filter(|s| Some(s.instruction_id) == current);
        match ended.map(|s| (s.state, s.reason().unwrap_or("").to_string())) {
            Some((MissionState::REACHED, why)) => return ("reached", why),
            Some((MissionState::FAILED | MissionState::ABORTED, why)) => return ("failed", why),
            _ => {}
        }
        let Some(plan) = plan else {
            return ("planning", "planning the path for the instruction".into());
        };
        match self.controller.filter(|c| c.plan_id == plan.id) {
            // Reached is the supervisor's word, which follows within a message: a client
            // that sends the next instruction on `reached` must not replace this mission.
            Some(c) if c.state == ControllerState::REACHED => (
                "driving",
                "at the predicted goal; the supervisor judges the mission".into(),
            ),
            Some(c) if c.state == ControllerState::FOLLOWING => ("driving", String::new()),
            Some(c) => ("driving", format!("{}: {}", c.state.name(), c.reason())),
            None => (
                "driving",
                "the controller has not taken the plan yet".into(),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(odometry: bool, map: bool) -> Inputs<'static> {
        Inputs {
            odom_topic: "/odom",
            instruction_topic: "/navone/instruction",
            odometry,
            map,
            localised: false,
            pose: Some(Pose::from_yaw(0.0, 0.0, 0.0, 0.0)),
            rejected: 0,
            camera: None,
        }
    }

    #[test]
    fn the_state_follows_the_mission_from_waiting_to_reached() {
        let mut m = Mission::default();
        assert_eq!(
            m.status(&inputs(false, false)).reason,
            "waiting for odometry on /odom"
        );
        assert_eq!(m.status(&inputs(true, false)).reason, "waiting for the map");
        let camera = |n| Inputs {
            camera: Some(("/camera/color/image_raw", n)),
            ..inputs(true, false)
        };
        assert_eq!(
            m.status(&camera(0)).reason,
            "waiting for the map: no camera frame yet on /camera/color/image_raw"
        );
        let s = m.status(&camera(12));
        assert_eq!(
            s.reason,
            "waiting for the map (12 camera frames sent to the mapper)"
        );
        assert_eq!(s.camera_frames, Some(12));
        let s = m.status(&inputs(true, true));
        assert_eq!(
            (s.state, s.reason.as_str()),
            (
                "waiting",
                "waiting for an instruction on /navone/instruction"
            )
        );
        m.instruction(&InstructionMsg::new(7, "go to the sofa").unwrap());
        assert_eq!(m.status(&inputs(true, true)).state, "planning");
        let mut plan = PlanMsg::new(&[[0.0, 0.0, 0.0], [3.0, 0.0, 4.0]]).unwrap();
        (plan.id, plan.instruction_id) = (2, 6);
        m.plan(&plan);
        assert_eq!(
            m.status(&inputs(true, true)).state,
            "planning",
            "a plan for another instruction"
        );
        plan.instruction_id = 7;
        m.plan(&plan);
        let s = m.status(&inputs(true, true));
        assert_eq!(s.state, "driving");
        assert_eq!(s.distance_to_goal_m, Some(5.0));
        assert_eq!(s.instruction, "go to the sofa");
        let mut c = ControllerStatusMsg {
            plan_id: 2,
            state: ControllerState::BLOCKED,
            ..Default::default()
        };
        c.set_reason("no_admissible_arc");
        m.controller(&c);
        assert_eq!(
            m.status(&inputs(true, true)).reason,
            "blocked: no_admissible_arc"
        );
        c.state = ControllerState::REACHED;
        m.controller(&c);
        assert_eq!(
            m.status(&inputs(true, true)).state,
            "driving",
            "the controller at the plan's goal has not ended the mission"
        );
        // The supervisor's word on how the mission ended, for this instruction only.
        m.supervisor(&MissionStatusMsg::new(MissionState::FAILED, 6, "timed out"));
        assert_eq!(m.status(&inputs(true, true)).state, "driving");
        m.supervisor(&MissionStatusMsg::new(
            MissionState::REACHED,
            7,
            "0.3 m away",
        ));
        let s = m.status(&inputs(true, true));
        assert_eq!((s.state, s.reason.as_str()), ("reached", "0.3 m away"));
        m.supervisor(&MissionStatusMsg::new(
            MissionState::FAILED,
            7,
            "timed out after 600 s",
        ));
        let s = m.status(&inputs(true, true));
        assert_eq!(
            (s.state, s.reason.as_str()),
            ("failed", "timed out after 600 s")
        );
        m.instruction(&InstructionMsg::new(8, "now the kitchen").unwrap());
        assert_eq!(m.status(&inputs(true, true)).state, "planning");
        let json = serde_json::to_value(m.status(&inputs(true, true))).unwrap();
        for key in ["state", "instruction", "reason", "distance_to_goal_m"] {
            assert!(json.get(key).is_some(), "{key} missing: {json}");
        }
    }
}
