//! One mission: start the nodes, wait until each is ready, send the instruction, watch the
//! loop (outages and restarts, replan triggers, the result), stop everything and write the
//! report. Everything happens in the supervisor's node event loop: it wakes on the channels'
//! events and on a 20 Hz tick for timers; it never sleeps waiting for data. Its heartbeat
//! says `ready` only while the mission runs and every node is up: the controller moves the
//! robot only then. The report is refreshed every [`SNAPSHOT_PERIOD`] and written on every
//! way out that can run code (the result, a signal, an error, a panic), and the recording
//! closes a chunk every second, so a SIGKILL loses at most that.
//!
//! - `launch`: the config turned into running processes and the mission's state;
//! - `observe`: what each channel's message does to that state (and the recording);
//! - `supervise`: the processes: exits, restarts, hung nodes;
//! - `checks`: the start-up check and the mission check (timeout, replans, the result);
//! - `outputs`: stopping the nodes and writing the report, the picture and the recording;
//! - `serve`: a serving launch's missions, one after another, and the mission channel.

mod checks;
mod cpu;
mod launch;
mod observe;
mod outputs;
mod rules;
mod serve;
mod supervise;

use crate::config::LaunchConfig;
use crate::lock::NamespaceLock;
use crate::procs::Proc;
use crate::record::Recorder;
use crate::report::RunReport;
use anyhow::Result;
use navone_ipc::messages::{
    ControllerStatusMsg, InstructionMsg, MissionStatusMsg, NodeState, NodeStatusMsg, PlanMsg,
    PoseMsg, ReplanMsg, VelocityMsg,
};
use navone_ipc::{
    Ended, FrameReceiver, HeartbeatWatch, MapReceiver, NodeHarness, NodeRole, Receiver, Sender,
};
use navone_runtime::{TopDownMap, SUCCESS_DISTANCE_M};
use std::path::Path;
use std::rc::Rc;
use std::time::{Duration, Instant};

pub use outputs::Outcome;

const TICK: Duration = Duration::from_millis(50);
/// How often `report.json` is rewritten during the mission.
const SNAPSHOT_PERIOD: Duration = Duration::from_secs(2);
/// How often the recording closes its chunk (what a crash can lose at most).
const RECORDING_FLUSH: Duration = Duration::from_secs(1);
/// A replan request not answered within this is given up on.
const REPLAN_TIMEOUT: Duration = Duration::from_secs(20);

/// The channels the supervisor listens to (kept apart from the mutable mission state, because
/// the event loop's wake-ups borrow them).
struct Inputs {
    pose: Receiver<PoseMsg>,
    plan: Receiver<PlanMsg>,
    velocity: Receiver<VelocityMsg>,
    status: Receiver<ControllerStatusMsg>,
    map: MapReceiver,
    /// Instructions from other clients (a script re-tasking the robot), and its own.
    instruction: Receiver<InstructionMsg>,
    /// Camera frames, when they are recorded.
    camera: Option<FrameReceiver>,
}

#[derive(PartialEq, Clone, Copy)]
enum Phase {
    Starting,
    Running,
    /// A serving launch between missions: the robot holds until the next instruction.
    Waiting,
}

/// The plan the controller should be following.
#[derive(Clone, Copy)]
struct CurrentPlan {
    id: u64,
    at: Instant,
}

/// The replan request not answered yet, and when each request went out.
#[derive(Default)]
struct Requests {
    /// Index into the report's replans and `asked`.
    outstanding: Option<usize>,
    asked: Vec<Instant>,
    next_id: u64,
}

struct Mission {
    cfg: LaunchConfig,
    procs: Vec<Proc>,
    watches: Vec<HeartbeatWatch>,
    /// Kept latest: a restarted planner gets the instruction from the channel's history.
    instruction_tx: Rc<Sender<InstructionMsg>>,
    replan_tx: Sender<ReplanMsg>,
    /// Where the mission stands, for clients (latest value).
    mission_tx: Rc<Sender<MissionStatusMsg>>,
    served: serve::Served,
    recorder: Option<Recorder>,
    phase: Phase,
    launched: Instant,
    /// How many 10 s steps of the start-up have been logged.
    startup_said: u64,
    started: Instant,
    instruction: String,
    instruction_id: u64,
    /// The point the instruction gives as its goal, when it gives one (no words to read).
    instruction_goal: Option<[f64; 3]>,
    instruction_sent: Option<Instant>,
    goal: Option<[f64; 3]>,
    map: Option<(TopDownMap, u64)>,
    map_seq_planned: u64,
    pose: Option<PoseMsg>,
    status: Option<ControllerStatusMsg>,
    plan: Option<CurrentPlan>,
    rules: rules::Rules,
    requests: Requests,
    result: Option<(&'static str, String)>,
    /// A node refused its configuration (the supervisor exits with the configuration code).
    config_problem: bool,
    report: RunReport,
    pose_ages: Vec<f64>,
    cpu: cpu::CpuMeter,
    /// Per node, the open outage (index into the report's outages).
    down: Vec<Option<usize>>,
    /// An instruction from a client while exploring, for the mission after this one.
    held: Option<InstructionMsg>,
    last_cmd: Option<VelocityMsg>,
    /// When the report was last written and the recording last flushed.
    snapshot_at: Instant,
    flushed_at: Instant,
}

/// Runs the mission that `cfg` describes; refused when another supervisor holds the
/// namespace.
pub fn run(cfg_path: &Path, cfg: LaunchConfig, instruction: Option<String>) -> Result<Outcome> {
    run_after(cfg_path, cfg, instruction, None)
}

/// [`run`], with the instruction a client sent while the mission before it explored
/// ([`Outcome::held`]) adopted as soon as the mission starts.
pub fn run_after(
    cfg_path: &Path,
    cfg: LaunchConfig,
    instruction: Option<String>,
    held: Option<InstructionMsg>,
) -> Result<Outcome> {
    let prepared =
        launch::prepare(cfg_path, cfg, instruction).map_err(navone_runtime::exit::misconfigured)?;
    let _lock = NamespaceLock::acquire(&prepared.cfg.namespace)?;
    let node = launch::join(&prepared.cfg)?;
    let inputs = Inputs::new(&node, prepared.cfg.record && prepared.cfg.record_camera)?;
    let mut m = Mission::launch(&node, prepared)?;
    if let Some(h) = held {
        m.on_instruction(&h)?;
    }
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        event_loop(&node, &inputs, &mut m)
    }));
    match ran {
        Ok(Ok(Ended::Signal)) if m.cfg.serve => {
            let why = format!("stopped by a signal after {} missions", m.served.finished);
            m.end("served", why)
        }
        Ok(Ok(Ended::Signal)) => m.end("aborted", "interrupted by a signal".into()),
        Ok(Ok(Ended::Stopped | Ended::Orphaned)) => {}
        Ok(Err(e)) => m.end("aborted", format!("{e:#}")),
        Err(panic) => m.end(
            "aborted",
            format!("the supervisor panicked: {}", panic_text(&panic)),
        ),
    }
    node.set_state(NodeState::STOPPING);
    m.note_input_counts(&node);
    m.conclude()
}

fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

fn event_loop(node: &NodeHarness, inputs: &Inputs, m: &mut Mission) -> Result<Ended> {
    let tick = node.every(TICK)?;
    let pose = node.wake_on(&inputs.pose)?;
    let plan = node.wake_on(&inputs.plan)?;
    let velocity = node.wake_on(&inputs.velocity)?;
    let status = node.wake_on(&inputs.status)?;
    let map = node.wake_on(&inputs.map)?;
    let instruction = node.wake_on(&inputs.instruction)?;
    let camera = inputs
        .camera
        .as_ref()
        .map(|c| node.wake_on(c))
        .transpose()?;
    node.run(|wake| -> Result<()> {
        if wake.fired(&instruction) {
            let mut adopted = Ok(());
            node.take(&inputs.instruction, |i| adopted = m.on_instruction(i))?;
            adopted?;
        }
        if wake.fired(&pose) {
            node.take(&inputs.pose, |p| m.on_pose(p))?;
        }
        if wake.fired(&velocity) {
            node.take(&inputs.velocity, |v| m.on_velocity(v))?;
        }
        if wake.fired(&status) {
            node.take(&inputs.status, |s| m.on_status(s))?;
        }
        if wake.fired(&plan) {
            node.take(&inputs.plan, |p| m.on_plan(p))?;
        }
        if wake.fired(&map) {
            if let Some(Err(e)) = inputs.map.peek_latest(|h, p| m.on_map(h, p))? {
                node.reject(inputs.map.name(), e);
            }
        }
        if let (Some(rx), Some(w)) = (&inputs.camera, &camera) {
            if wake.fired(w) {
                rx.for_each(|h, p| {
                    if let Err(e) = m.on_frame(h, p) {
                        node.reject(rx.name(), e);
                    }
                })?;
            }
        }
        if wake.fired(&tick) {
            m.tick()?;
            m.keep_safe(node);
            m.publish_mission()?;
        }
        node.set_state(m.supervisor_state());
        if m.done() {
            node.stop();
        }
        Ok(())
    })
}

fn secs(since: Instant) -> f64 {
    since.elapsed().as_secs_f64()
}

impl Mission {
    /// Seconds since the mission started.
    fn t(&self) -> f64 {
        secs(self.started)
    }

    fn tick(&mut self) -> Result<()> {
        if self.result.is_some() {
            // Idling after the result (the CPU check): nothing more to decide.
            return Ok(());
        }
        for w in &mut self.watches {
            if let (Some(beat), Some(r)) = (w.poll()?, self.recorder.as_mut()) {
                r.heartbeat(&beat);
            }
        }
        self.supervise()?;
        if self.result.is_some() {
            return Ok(());
        }
        match self.phase {
            Phase::Starting => self.check_startup(),
            Phase::Running => self.check_mission(),
            Phase::Waiting => Ok(()),
        }
    }

    /// What the supervisor's heartbeat says: `ready` (the robot may move) only while the
    /// mission runs and every node is up; in a serving launch, only once the mission has its
    /// plan, so that the controller never drives on an earlier mission's.
    fn supervisor_state(&self) -> NodeState {
        let planned = !self.cfg.serve || self.plan.is_some();
        if self.phase == Phase::Running && self.result.is_none() && self.loop_whole() && planned {
            NodeState::READY
        } else {
            NodeState::HOLDING
        }
    }

    /// On every tick: the recording closes its chunk every second, and the report is
    /// rewritten every few seconds, so that a SIGKILL loses little.
    fn keep_safe(&mut self, node: &NodeHarness) {
        if self.flushed_at.elapsed() >= RECORDING_FLUSH {
            self.flushed_at = Instant::now();
            if let Some(r) = self.recorder.as_mut() {
                r.flush();
            }
        }
        if self.snapshot_at.elapsed() >= SNAPSHOT_PERIOD {
            self.snapshot_at = Instant::now();
            self.note_input_counts(node);
            self.snapshot();
        }
    }

    /// The messages each node (and the supervisor) rejected, and the inputs each dropped,
    /// from their latest heartbeats.
    fn note_input_counts(&mut self, node: &NodeHarness) {
        let mut out = std::collections::BTreeMap::new();
        for (p, w) in self.procs.iter().zip(&self.watches) {
            if let Some((_, beat)) = w.last() {
                out.insert(p.cfg.name.clone(), rejected_of(&beat));
                if beat.dropped > 0 {
                    let kept = self.report.dropped_inputs.entry(p.cfg.name.clone());
                    let kept = kept.or_default();
                    *kept = (*kept).max(beat.dropped);
                }
            }
        }
        if node.rejected() > 0 {
            let own = crate::report::Rejected {
                total: node.rejected(),
                ..Default::default()
            };
            out.insert(NodeRole::SUPERVISOR.name.to_string(), own);
        }
        // A node's counts restart with its process: keep the largest seen.
        for (name, r) in out {
            let kept = self.report.rejected_messages.entry(name).or_default();
            if r.total >= kept.total {
                *kept = r;
            }
        }
    }

    fn end(&mut self, result: &'static str, reason: String) {
        if self.result.is_some() || self.serve_result(result, &reason) {
            return;
        }
        tracing::info!("mission {result}: {reason}");
        self.result = Some((result, reason));
        let idle = self.cfg.idle_check_s > 0.0 && self.phase == Phase::Running;
        if idle {
            tracing::info!("measuring idle CPU use for {} s", self.cfg.idle_check_s);
        }
        let t = self.t();
        self.cpu
            .mission_over(&self.procs, t, idle, &mut self.report.cpu_percent);
    }

    /// Whether the event loop may stop: a result is there and the idle window, if any, is over.
    fn done(&mut self) -> bool {
        self.result.is_some()
            && self.cpu.idle_over(
                &self.procs,
                self.cfg.idle_check_s,
                &mut self.report.cpu_percent,
            )
    }

    /// The robot's distance to the episode's goal, where both are known.
    fn goal_distance(&self) -> Option<f64> {
        let (g, p) = (self.goal?, self.pose?);
        Some((g[0] - p.position[0]).hypot(g[2] - p.position[2]))
    }

    /// Ends the mission by the robot's distance to the episode's goal; where no goal is
    /// known, it is reached if the controller reached the plan's goal.
    fn finish_by_goal(&mut self, why: String, plan_goal_reached: bool) {
        match self.goal_distance() {
            Some(d) => {
                self.report.goal_distance_m = Some(d);
                if d <= SUCCESS_DISTANCE_M {
                    self.end(
                        "reached",
                        format!("{why}; {d:.2} m from the episode's goal"),
                    );
                } else {
                    self.end(
                        "failed",
                        format!("{why}, but {d:.2} m from the episode's goal (success ≤ {SUCCESS_DISTANCE_M} m)"),
                    );
                }
            }
            None if self.goal.is_none() && plan_goal_reached => self.end("reached", why),
            None => self.end("failed", why),
        }
    }
}

/// A heartbeat's rejection counts as the report holds them.
fn rejected_of(beat: &NodeStatusMsg) -> crate::report::Rejected {
    crate::report::Rejected {
        total: beat.rejected,
        by_channel: beat
            .rejected_by
            .iter()
            .filter(|r| r.count > 0)
            .map(|r| (r.channel().to_string(), r.count))
            .collect(),
    }
}
