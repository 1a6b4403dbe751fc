//! What each channel's message does to the mission: it is recorded as it came, and the
//! mission's picture of the loop (pose, driven path, plans, controller status, map,
//! restarts' hold times) is brought up to date. Sending the instruction and replan requests
//! lives here too, beside the plans that answer them.

use super::{secs, CurrentPlan, Inputs, Mission, Phase};
use crate::config::Task;
use crate::report::{PlanRecord, ReplanRecord};
use anyhow::Result;
use navone_ipc::messages::{
    now_ns, read_map_payload, ControllerStatusMsg, FrameHeader, InstructionMsg, MapHeader,
    MessageError, PlanKind, PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use navone_ipc::{IpcError, NodeHarness};
use navone_runtime::map::footprint_collides;
use std::time::Instant;

/// The driven path keeps a point every this many metres.
const PATH_STEP_M: f64 = 0.02;

impl Inputs {
    /// The camera is received only to be recorded, so only when `camera` is set.
    pub(super) fn new(node: &NodeHarness, camera: bool) -> Result<Self, IpcError> {
        let (bus, names) = (node.bus(), node.names());
        let camera = match camera {
            true => Some(bus.frame_receiver(&names.camera())?),
            false => None,
        };
        Ok(Self {
            pose: bus.receiver(&names.pose())?,
            plan: bus.receiver(&names.plan())?,
            velocity: bus.receiver(&names.velocity())?,
            status: bus.receiver(&names.controller_status())?,
            map: bus.map_receiver(&names.map())?,
            instruction: bus.receiver(&names.instruction())?,
            camera,
        })
    }
}

impl Mission {
    pub(super) fn on_pose(&mut self, m: &PoseMsg) {
        self.pose_ages
            .push(now_ns().saturating_sub(m.stamp_ns) as f64 * 1e-6);
        if let Some(r) = self.recorder.as_mut() {
            r.pose(m);
        }
        let p = [m.position[0], m.position[2]];
        let far = self
            .report
            .driven_path
            .last()
            .is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) >= PATH_STEP_M);
        if far && self.phase == Phase::Running {
            if let Some(q) = self.report.driven_path.last() {
                self.report.driven_length_m += (q[0] - p[0]).hypot(q[1] - p[1]);
            }
            self.report.driven_path.push(p);
            if let Some((map, _)) = &self.map {
                if footprint_collides(map, p[0], p[1], self.cfg.robot.radius_m) {
                    self.report.collision_samples += 1;
                }
            }
        }
        self.pose = Some(*m);
    }

    /// While a node is down, how soon the robot was held still and how fast it was told to
    /// go afterwards.
    pub(super) fn on_velocity(&mut self, m: &VelocityMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.velocity(m);
        }
        self.last_cmd = Some(*m);
        let now = self.t();
        let still = m.v == 0.0 && m.w == 0.0;
        for k in self.down.iter().flatten() {
            let o = &mut self.report.outages[*k];
            match o.held_after_s {
                None if still => o.held_after_s = Some(now - o.at_s),
                Some(_) => {
                    o.max_speed_while_down = o.max_speed_while_down.max(m.v.abs());
                    o.max_turn_while_down = o.max_turn_while_down.max(m.w.abs());
                }
                None => {}
            }
        }
    }

    pub(super) fn on_status(&mut self, m: &ControllerStatusMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.controller_status(m);
        }
        self.status = Some(*m);
        // The first status that follows a replan's plan: the plan has reached the controller.
        for (r, asked) in self.report.replans.iter_mut().zip(&self.requests.asked) {
            if r.controller_ms.is_none() && r.plan_id == Some(m.plan_id) {
                r.controller_ms = Some(secs(*asked) * 1e3);
            }
        }
    }

    pub(super) fn on_plan(&mut self, m: &PlanMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.plan(m);
        }
        if m.instruction_id != self.instruction_id {
            return;
        }
        if let (None, Some(sent)) = (self.report.latencies.first_plan_ms, self.instruction_sent) {
            self.report.latencies.first_plan_ms = Some(secs(sent) * 1e3);
        }
        if let Some(idx) = self.requests.outstanding {
            let r = &mut self.report.replans[idx];
            if m.request_id == r.id {
                r.plan_id = Some(m.id);
                r.latency_ms = Some(secs(self.requests.asked[idx]) * 1e3);
                self.requests.outstanding = None;
            }
        }
        self.report.plans.push(PlanRecord {
            id: m.id,
            kind: m.kind.name(),
            at_s: self.t(),
            plan_ms: m.plan_ms,
            request_id: m.request_id,
            map_seq: m.map_seq,
            goal: m.goal,
            waypoints: m.waypoints().to_vec(),
        });
        self.map_seq_planned = m.map_seq;
        let now = Instant::now();
        self.plan = Some(CurrentPlan { id: m.id, at: now });
        self.rules.new_plan(now);
        if m.kind == PlanKind::EXPLORED && self.cfg.task == Task::Explore {
            let targets = self.report.plans_of(PlanKind::EXPLORE);
            self.end(
                "explored",
                format!("the planner found nothing left to explore ({targets} plans to frontiers)"),
            );
        }
    }

    /// A map sample, read where it lies: recorded as it came, decoded once.
    pub(super) fn on_map(
        &mut self,
        header: &MapHeader,
        payload: &[u8],
    ) -> Result<(), MessageError> {
        let map = read_map_payload(header, payload)?;
        if let Some(r) = self.recorder.as_mut() {
            r.map(header, payload)?;
        }
        tracing::info!("map {} ({}×{})", header.seq, map.width(), map.height());
        self.map = Some((map, header.seq));
        Ok(())
    }

    /// A camera frame, recorded as it came (the recording is its only reader here).
    pub(super) fn on_frame(
        &mut self,
        header: &FrameHeader,
        payload: &[u8],
    ) -> Result<(), MessageError> {
        match self.recorder.as_mut() {
            Some(r) => r.frame(header, payload),
            None => Ok(()),
        }
    }

    /// An instruction another client sent (a script re-tasking the robot) becomes the
    /// mission's: its plans are the ones watched and its goal the one to reach (in a serving
    /// launch it starts the next mission, ending the one that runs). Once running,
    /// the supervisor sends it again as its own, so that a restarted planner finds this one in
    /// the channel's history (the running planner skips an id it has).
    pub(super) fn on_instruction(&mut self, m: &InstructionMsg) -> Result<()> {
        if m.id == self.instruction_id {
            return Ok(());
        }
        let Ok(text) = m.text() else {
            return Ok(());
        };
        if self.cfg.task == Task::Explore {
            // Exploring follows no instruction: this one is for the mission after.
            tracing::info!(
                "instruction {} from another client, held until exploring ends: {text}",
                m.id
            );
            self.held = Some(*m);
            return Ok(());
        }
        tracing::info!("instruction {} from another client: {text}", m.id);
        if self.cfg.serve && self.phase == Phase::Running {
            self.serve_result("replaced", "a new instruction replaced it");
        }
        self.instruction = text.to_string();
        self.instruction_id = m.id;
        self.instruction_goal = m.goal();
        self.report.instruction = self.instruction.clone();
        if self.cfg.serve && self.phase != Phase::Starting {
            return self.serve_instruction();
        }
        if let Some(goal) = self.instruction_goal {
            self.goal = Some(goal);
        }
        if self.phase == Phase::Running {
            self.send_instruction()?;
        }
        Ok(())
    }

    pub(super) fn send_instruction(&mut self) -> Result<()> {
        let msg = match self.instruction_goal {
            Some(goal) => InstructionMsg::to_goal(self.instruction_id, &self.instruction, goal)?,
            None => InstructionMsg::new(self.instruction_id, &self.instruction)?,
        };
        if let Some(r) = self.recorder.as_mut() {
            r.instruction(&msg);
        }
        self.instruction_tx.send(msg)?;
        self.instruction_sent = Some(Instant::now());
        Ok(())
    }

    /// Sends the replan request rule `rule` asks for and records it.
    pub(super) fn ask_replan(&mut self, rule: usize) -> Result<()> {
        let r = *self.rules.rule(rule);
        let (reason, kind) = super::rules::request_of(&r);
        let id = self.requests.next_id;
        self.requests.next_id += 1;
        let msg = ReplanMsg {
            stamp_ns: now_ns(),
            id,
            instruction_id: self.instruction_id,
            reason,
            kind,
        };
        self.replan_tx.send(msg)?;
        if let Some(rec) = self.recorder.as_mut() {
            rec.replan(&msg);
        }
        let cross = self.status.map_or(0.0, |s| s.cross_track_m);
        let why = self
            .status
            .map_or(String::new(), |s| s.reason().to_string());
        tracing::info!(
            "replan {id}: {} → {} (cross-track {cross:.2} m, controller: {why})",
            r.trigger.name(),
            kind.name()
        );
        self.report.replans.push(ReplanRecord {
            id,
            trigger: r.trigger.name(),
            kind: kind.name(),
            at_s: self.t(),
            cross_track_m: cross,
            robot_xz: self.pose.map(|p| [p.position[0], p.position[2]]),
            controller_reason: why,
            plan_id: None,
            latency_ms: None,
            controller_ms: None,
        });
        self.requests.outstanding = Some(self.report.replans.len() - 1);
        let now = Instant::now();
        self.requests.asked.push(now);
        self.rules.fired(rule, now);
        Ok(())
    }
}
