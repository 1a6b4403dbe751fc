//! `navone-controller serve`: the DWA controller as a node. It wakes on its control interval
//! (never sleeps), reads the newest pose, takes in new plans and maps as they arrive, and
//! publishes a velocity command (which holds until its deadline, `command_ttl` ahead) and
//! its status every step. It sends zero velocity while the pose or plan is stale, while
//! there is no map or plan, while the planner's heartbeat is missing, and unless the
//! supervisor says the loop is whole (`ready`): a node down, a supervisor holding or gone
//! all hold the robot still. Whatever ends the node (a signal, an error, a panic unwinding,
//! a lost supervisor) ends with a zero command. At the end of an exploration plan (`explore`)
//! it turns round on the spot (`look_around_deg`) before it reports `reached`.

use anyhow::Result;
use navone_controller::dwa::{Dwa, StepOutput};
use navone_controller::report::{reported, Hold};
use navone_controller::{ControllerConfig, PlanIntake};
use navone_ipc::messages::{
    now_ns, now_s, ControllerState, ControllerStatusMsg, MapHeader, NodeState, PlanKind, PlanMsg,
    PoseMsg, VelocityMsg, MAX_WAYPOINTS,
};
use navone_ipc::{
    HeartbeatWatch, NodeHarness, NodeRole, Receiver, Sender, SliceReceiver, Supervision, HOLD_AFTER,
};
use navone_runtime::unicycle::UnicycleState;
use std::time::Duration;

/// The node's channels.
struct Ports {
    pose: Receiver<PoseMsg>,
    plan: Receiver<PlanMsg>,
    map: SliceReceiver<MapHeader>,
    cmd: Sender<VelocityMsg>,
    status: Sender<ControllerStatusMsg>,
}

pub fn serve(settings: &super::ConfigArgs) -> Result<()> {
    let cfg = settings.load()?;
    let node = NodeHarness::new(NodeRole::CONTROLLER)?;
    let (bus, names) = (node.bus(), node.names());
    let ports = Ports {
        pose: bus.receiver(&names.pose())?,
        plan: bus.receiver(&names.plan())?,
        map: bus.map_receiver(&names.map())?,
        cmd: bus.sender(&names.velocity())?,
        status: bus.sender(&names.controller_status())?,
    };
    let planner = HeartbeatWatch::new(bus, names, NodeRole::PLANNER.name)?;
    let _still = HoldStillOnExit(&ports.cmd);
    let mut ctl = ControlLoop::new(cfg, planner);
    let tick = node.every(Duration::from_secs_f64(1.0 / cfg.rate_hz))?;
    let _map = node.wake_on(&ports.map)?;
    let _plan = node.wake_on(&ports.plan)?;
    tracing::info!(
        "controller: {} Hz on namespace {}",
        cfg.rate_hz,
        names.namespace()
    );
    let ended = node.run(|wake| -> Result<()> {
        // Samples come with a wake-up, or (history handed to a late subscriber) without
        // one: look on every wake-up. A new plan is acted on at once, not at the next tick.
        let new_plan = ctl.take_inputs(&node, &ports)?;
        if wake.fired(&tick) || new_plan {
            ctl.step(&node, &ports)?;
        }
        Ok(())
    })?;
    tracing::info!("controller: stopped ({ended:?})");
    Ok(())
}

/// Sends a zero command when dropped: on every way out of the node (the end of the loop,
/// an error, a panic unwinding), the robot is told to stop at once.
struct HoldStillOnExit<'a>(&'a Sender<VelocityMsg>);

impl Drop for HoldStillOnExit<'_> {
    fn drop(&mut self) {
        let now = now_ns();
        let _ = self.0.send(VelocityMsg {
            stamp_ns: now,
            seq: u64::MAX,
            v: 0.0,
            w: 0.0,
            deadline_ns: now,
        });
    }
}

/// The controller's state between wake-ups.
struct ControlLoop {
    dwa: Dwa,
    planner: HeartbeatWatch,
    waypoints: Vec<[f64; 3]>,
    intake: PlanIntake,
    seq: u64,
    has_map: bool,
    has_pose: bool,
}

impl ControlLoop {
    fn new(cfg: ControllerConfig, planner: HeartbeatWatch) -> Self {
        Self {
            dwa: Dwa::new(cfg),
            planner,
            waypoints: Vec::with_capacity(MAX_WAYPOINTS),
            intake: PlanIntake::default(),
            seq: 0,
            has_map: false,
            has_pose: false,
        }
    }

    /// The next velocity command, holding for `command_ttl`.
    fn command(&mut self, v: f64, w: f64) -> VelocityMsg {
        self.seq += 1;
        let now = now_ns();
        VelocityMsg {
            stamp_ns: now,
            seq: self.seq,
            v,
            w,
            deadline_ns: now + (self.dwa.config().command_ttl * 1e9) as u64,
        }
    }

    /// Takes in a new map and a new plan; whether a new plan came.
    fn take_inputs(&mut self, node: &NodeHarness, ports: &Ports) -> Result<bool> {
        if let Some(decoded) = ports.map.latest()? {
            if let Some((map, seq)) = node.valid(ports.map.name(), decoded) {
                self.dwa.set_map(&map);
                self.has_map = true;
                tracing::info!("controller: map {seq} ({}×{})", map.width(), map.height());
            }
        }
        match node.latest(&ports.plan)? {
            Some(plan) => Ok(self.take_plan(&plan)),
            None => Ok(false),
        }
    }

    /// Follows `plan` from now on, unless it is the one followed; whether it is new.
    fn take_plan(&mut self, plan: &PlanMsg) -> bool {
        // Checked here (the intake checks too) so that a plan followed is not copied again.
        if plan.id == self.intake.id() {
            return false;
        }
        plan.waypoints_xyz(&mut self.waypoints);
        let what = (plan.id, plan.kind == PlanKind::EXPLORE, plan.goal);
        self.intake
            .take(&mut self.dwa, what, &self.waypoints, now_s());
        tracing::info!(
            "controller: plan {} ({} waypoints, {})",
            plan.id,
            plan.len,
            plan.kind.name()
        );
        true
    }

    /// One control step: a command and a status out.
    fn step(&mut self, node: &NodeHarness, ports: &Ports) -> Result<()> {
        let now = now_s();
        self.planner.poll()?;
        if let Some(p) = node.latest(&ports.pose)? {
            if let Some(pose) = p.pose() {
                let state = UnicycleState::from_pose(&pose);
                self.dwa.update_pose(state, p.stamp_ns as f64 * 1e-9);
                self.has_pose = true;
            }
        }
        let mut status = ControllerStatusMsg {
            stamp_ns: now_ns(),
            seq: self.seq,
            plan_id: self.intake.id(),
            ..Default::default()
        };
        let (v, w) = match self.hold_reason(node) {
            None => {
                // The plan stays valid while its planner is alive.
                self.dwa.touch_plan(now);
                let out = self.dwa.step(now);
                describe(&out, &mut status);
                (out.cmd.v, out.cmd.w)
            }
            Some(reason) => {
                self.dwa.update_velocity(0.0, 0.0);
                status.state = ControllerState::STOPPED;
                status.set_reason(reason.reason());
                (0.0, 0.0)
            }
        };
        let cmd = self.command(v, w);
        ports.cmd.send(cmd)?;
        ports.status.send(status)?;
        if self.has_map && self.has_pose {
            node.set_state(NodeState::READY);
        }
        Ok(())
    }

    /// Why the robot must hold still now, if it must: the supervisor does not say the loop
    /// is whole, or the planner's heartbeat is missing.
    fn hold_reason(&self, node: &NodeHarness) -> Option<Hold> {
        match node.supervision() {
            Supervision::Ready if self.planner.ready(HOLD_AFTER) => None,
            Supervision::Ready => Some(Hold::PlannerDown),
            Supervision::Holding => Some(Hold::SupervisorHolding),
            Supervision::Lost => Some(Hold::SupervisorLost),
            Supervision::Absent => Some(Hold::NoSupervisor),
        }
    }
}

/// A step's outcome as the status message says it.
fn describe(out: &StepOutput, status: &mut ControllerStatusMsg) {
    let (state, reason) = reported(out.status);
    status.state = state;
    status.set_reason(reason);
    status.cross_track_m = out.cross_track;
    status.progress_m = out.progress;
    status.plan_length_m = out.plan_length;
}
