//! One mission: start the nodes, wait until each is ready, send the instruction, watch the
//! loop (restarts, replan triggers, the result), stop everything and write the report.
//! Everything happens in one `WaitSet` loop: it wakes on the channels' events and on a
//! 20 Hz tick for timers; it never sleeps waiting for data.

use anyhow::{Context, Result};
use navone_runtime::atomic_file::{write_atomic, write_atomic_with};
use navone_runtime::episode::Episode;
use navone_runtime::ipc::bus::remove_dead_nodes;
use navone_runtime::ipc::iceoryx2::prelude::*;
use navone_runtime::ipc::iceoryx2::waitset::WaitSetRunResult;
use navone_runtime::ipc::messages::{
    controller_state, now_ns, plan_kind, read_map_payload, replan_reason, ControllerStatusMsg,
    InstructionMsg, MapHeader, PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use navone_runtime::ipc::{Bus, HeartbeatWatch, MapReceiver, Names, Receiver, Sender};
use navone_runtime::map::footprint_collides;
use navone_runtime::supervisor::config::{LaunchConfig, ReplanKind, Trigger, Vars};
use navone_runtime::supervisor::procs::{Exit, Proc};
use navone_runtime::supervisor::record::Recorder;
use navone_runtime::supervisor::report::{
    draw, Latencies, PlanRecord, ReplanRecord, RestartRecord, RunReport,
};
use navone_runtime::{DatasetLayout, TopDownMap, SUCCESS_DISTANCE_M};
use std::path::Path;
use std::time::{Duration, Instant};

const TICK: Duration = Duration::from_millis(50);
/// A replan request not answered within this is given up on.
const REPLAN_TIMEOUT: Duration = Duration::from_secs(20);

/// The channels the supervisor listens to (kept apart from the mutable mission state, because
/// the `WaitSet` guards borrow them).
struct Inputs {
    pose: Receiver<PoseMsg>,
    plan: Receiver<PlanMsg>,
    velocity: Receiver<VelocityMsg>,
    status: Receiver<ControllerStatusMsg>,
    map: MapReceiver,
}

#[derive(PartialEq)]
enum Phase {
    Starting,
    Running,
}

struct Mission {
    cfg: LaunchConfig,
    procs: Vec<Proc>,
    watches: Vec<HeartbeatWatch>,
    instruction_tx: Sender<InstructionMsg>,
    replan_tx: Sender<ReplanMsg>,
    recorder: Option<Recorder>,
    phase: Phase,
    launched: Instant,
    started: Instant,
    instruction: String,
    instruction_id: u64,
    goal: Option<[f64; 3]>,
    map: Option<(TopDownMap, u64)>,
    map_seq_planned: u64,
    pose: Option<PoseMsg>,
    status: Option<ControllerStatusMsg>,
    latest_plan: Option<(u64, Instant)>,
    rules: Vec<RuleState>,
    /// The unanswered replan request (index into the report's replans and `replan_asked`).
    outstanding: Option<usize>,
    /// When each replan was asked for (by index into the report's replans).
    replan_asked: Vec<Instant>,
    next_replan_id: u64,
    instruction_sent: Option<Instant>,
    result: Option<(&'static str, String)>,
    report: RunReport,
    pose_ages: Vec<f64>,
    /// CPU seconds of each node when the mission started, and when idling started.
    cpu_at_start: Vec<Option<f64>>,
    idle: Option<(Instant, Vec<Option<f64>>)>,
}

/// What a replan rule has seen since the current plan came.
#[derive(Clone, Copy)]
struct RuleState {
    /// When it last asked for a replan.
    fired: Option<Instant>,
    /// Since when the robot has been off the plan (`CrossTrack`).
    off_since: Option<Instant>,
    /// Progress and when it last grew by the rule's step (`NoProgress`).
    mark: (f64, Instant),
}

impl RuleState {
    fn new() -> Self {
        Self {
            fired: None,
            off_since: None,
            mark: (0.0, Instant::now()),
        }
    }
}

/// Whether a node's current process says `ready` (a beat the process sent before it died
/// does not count).
fn back(watch: &HeartbeatWatch, proc: &Proc, timeout: Duration) -> bool {
    watch.ready(timeout) && watch.last().map(|(_, m)| m.pid) == proc.pid()
}

fn secs(since: Instant) -> f64 {
    since.elapsed().as_secs_f64()
}

impl Mission {
    fn t(&self) -> f64 {
        secs(self.started)
    }

    fn end(&mut self, result: &'static str, reason: String) {
        if self.result.is_none() {
            tracing::info!("mission {result}: {reason}");
            self.result = Some((result, reason));
            let t = self.t();
            for (p, c0) in self.procs.iter().zip(&self.cpu_at_start) {
                let used = match (c0, p.cpu_seconds()) {
                    (Some(a), Some(b)) if t > 0.0 => Some(100.0 * (b - a) / t),
                    _ => None,
                };
                self.report
                    .cpu_percent
                    .entry(p.cfg.name.clone())
                    .or_default()
                    .mission = used;
            }
            if self.cfg.idle_check_s > 0.0 && self.phase == Phase::Running {
                tracing::info!("measuring idle CPU use for {} s", self.cfg.idle_check_s);
                self.idle = Some((
                    Instant::now(),
                    self.procs.iter().map(|p| p.cpu_seconds()).collect(),
                ));
            }
        }
    }

    /// Whether the event loop may stop: a result is there and the idle window, if any, is over.
    fn done(&mut self) -> bool {
        if self.result.is_none() {
            return false;
        }
        let Some((since, cpu0)) = &self.idle else {
            return true;
        };
        let t = secs(*since);
        if t < self.cfg.idle_check_s {
            return false;
        }
        for (p, c0) in self.procs.iter().zip(cpu0) {
            if let (Some(a), Some(b)) = (c0, p.cpu_seconds()) {
                self.report
                    .cpu_percent
                    .entry(p.cfg.name.clone())
                    .or_default()
                    .idle = Some(100.0 * (b - a) / t);
            }
        }
        self.idle = None;
        true
    }

    fn on_pose(&mut self, m: &PoseMsg) {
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
            .is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) >= 0.02);
        if far && self.phase == Phase::Running {
            if let Some(q) = self.report.driven_path.last() {
                self.report.driven_length_m += (q[0] - p[0]).hypot(q[1] - p[1]);
            }
            self.report.driven_path.push(p);
            if let Some((map, _)) = &self.map {
                if footprint_collides(map, p[0], p[1], self.cfg.robot_radius) {
                    self.report.collision_samples += 1;
                }
            }
        }
        self.pose = Some(*m);
    }

    fn on_velocity(&mut self, m: &VelocityMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.velocity(m);
        }
        let started = self.started;
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        for down in self
            .report
            .restarts
            .iter_mut()
            .filter(|d| d.ready_again_s.is_none())
        {
            let now = secs(started);
            // The controller resumes on the node's `ready` heartbeat, which is therefore
            // already here when the first resumed command is: look before counting it.
            if let Some(i) = self.procs.iter().position(|p| p.cfg.name == down.node) {
                let _ = self.watches[i].poll();
                if back(&self.watches[i], &self.procs[i], timeout) {
                    down.ready_again_s = Some(now);
                    continue;
                }
            }
            let still = m.v == 0.0 && m.w == 0.0;
            match down.held_after_s {
                None if still => down.held_after_s = Some(now - down.at_s),
                Some(_) => down.max_speed_while_down = down.max_speed_while_down.max(m.v.abs()),
                None => {}
            }
        }
    }

    fn on_status(&mut self, m: &ControllerStatusMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.controller_status(m);
        }
        self.status = Some(*m);
        // The first status that follows a replan's plan: the plan has reached the controller.
        for (r, asked) in self.report.replans.iter_mut().zip(&self.replan_asked) {
            if r.controller_ms.is_none() && r.plan_id == Some(m.plan_id) {
                r.controller_ms = Some(secs(*asked) * 1e3);
            }
        }
    }

    fn on_plan(&mut self, m: &PlanMsg) {
        if let Some(r) = self.recorder.as_mut() {
            r.plan(m);
        }
        if m.instruction_id != self.instruction_id {
            return;
        }
        let at = self.t();
        if let (None, Some(sent)) = (self.report.latencies.first_plan_ms, self.instruction_sent) {
            self.report.latencies.first_plan_ms = Some(secs(sent) * 1e3);
        }
        if let Some(idx) = self.outstanding {
            let r = &mut self.report.replans[idx];
            if m.request_id == r.id {
                r.plan_id = Some(m.id);
                r.latency_ms = Some(secs(self.replan_asked[idx]) * 1e3);
                self.outstanding = None;
            }
        }
        self.report.plans.push(PlanRecord {
            id: m.id,
            kind: plan_kind::name(m.kind),
            at_s: at,
            plan_ms: m.plan_ms,
            request_id: m.request_id,
            map_seq: m.map_seq,
            goal: m.goal,
            waypoints: m.waypoints().to_vec(),
        });
        self.map_seq_planned = m.map_seq;
        self.latest_plan = Some((m.id, Instant::now()));
        for r in &mut self.rules {
            *r = RuleState {
                fired: r.fired,
                ..RuleState::new()
            };
        }
    }

    /// A map sample, read where it lies: recorded as it came, decoded once.
    fn on_map(&mut self, header: &MapHeader, payload: &[u8]) -> Result<()> {
        if let Some(r) = self.recorder.as_mut() {
            r.map(header, payload);
        }
        let map = read_map_payload(header, payload)?;
        tracing::info!("map {} ({}×{})", header.seq, map.width(), map.height());
        self.map = Some((map, header.seq));
        Ok(())
    }

    fn send_instruction(&mut self) -> Result<()> {
        let msg = InstructionMsg::new(self.instruction_id, &self.instruction)?;
        if let Some(r) = self.recorder.as_mut() {
            r.instruction(&msg);
        }
        self.instruction_tx.send(msg)?;
        self.instruction_sent = Some(Instant::now());
        Ok(())
    }

    fn ask_replan(&mut self, rule: usize) -> Result<()> {
        let r = self.cfg.replan[rule];
        let (reason, kind) = (
            match r.trigger {
                Trigger::CrossTrack { .. } => replan_reason::CROSS_TRACK,
                Trigger::NoProgress { .. } => replan_reason::NO_PROGRESS,
                Trigger::Blocked => replan_reason::BLOCKED,
                Trigger::MapUpdate => replan_reason::MAP_UPDATE,
                Trigger::Period { .. } => replan_reason::PERIODIC,
            },
            match r.kind {
                ReplanKind::Reextract => plan_kind::REEXTRACT,
                ReplanKind::Network => plan_kind::NETWORK,
            },
        );
        let id = self.next_replan_id;
        self.next_replan_id += 1;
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
            plan_kind::name(kind)
        );
        self.report.replans.push(ReplanRecord {
            id,
            trigger: r.trigger.name(),
            kind: plan_kind::name(kind),
            at_s: self.t(),
            cross_track_m: cross,
            controller_reason: why,
            plan_id: None,
            latency_ms: None,
            controller_ms: None,
        });
        self.outstanding = Some(self.report.replans.len() - 1);
        self.replan_asked.push(Instant::now());
        self.rules[rule].fired = Some(Instant::now());
        Ok(())
    }

    /// Which replan rule, if any, fires now.
    fn due_rule(&mut self) -> Option<usize> {
        let (status, (plan_id, plan_at)) = (self.status?, self.latest_plan?);
        if status.plan_id != plan_id {
            return None;
        }
        let now = Instant::now();
        let map_changed = self
            .map
            .as_ref()
            .is_some_and(|(_, seq)| *seq != self.map_seq_planned);
        let following = status.state == controller_state::FOLLOWING;
        for (i, rule) in self.cfg.replan.iter().enumerate() {
            let st = &mut self.rules[i];
            if st
                .fired
                .is_some_and(|t| t.elapsed().as_secs_f64() < rule.cooldown_s)
            {
                // Off-track dwell restarts whenever the robot is back on track or not
                // following, cooldown or not.
                if !(following && status.cross_track_m > 0.0) {
                    st.off_since = None;
                }
                continue;
            }
            let fire = match rule.trigger {
                Trigger::CrossTrack { max_m, dwell_s } => {
                    if following && status.cross_track_m > max_m {
                        secs(*st.off_since.get_or_insert(now)) >= dwell_s
                    } else {
                        st.off_since = None;
                        false
                    }
                }
                Trigger::NoProgress { window_s, min_m } => {
                    // Not following, or progress grew by `min_m`: move the mark.
                    if !following || status.progress_m >= st.mark.0 + min_m {
                        st.mark = (status.progress_m, now);
                        false
                    } else {
                        secs(st.mark.1) >= window_s
                    }
                }
                Trigger::Blocked => status.state == controller_state::BLOCKED,
                Trigger::MapUpdate => map_changed,
                Trigger::Period { s } => secs(plan_at) >= s,
            };
            if fire {
                return Some(i);
            }
        }
        None
    }

    fn tick(&mut self) -> Result<()> {
        if self.result.is_some() {
            // Idling after the result (the CPU check): nothing more to decide.
            return Ok(());
        }
        for w in &mut self.watches {
            w.poll()?;
        }
        self.instruction_tx.update_connections();
        let t = self.t();
        let ready_timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        for i in 0..self.procs.len() {
            match self.procs[i].poll() {
                Some(Exit::WillRestart(status)) => {
                    let name = self.procs[i].cfg.name.clone();
                    tracing::warn!("{name}: exited ({status}); restarting");
                    self.watches[i].reset();
                    self.report.restarts.push(RestartRecord {
                        node: name,
                        at_s: t,
                        exit: status.to_string(),
                        ready_again_s: None,
                        held_after_s: None,
                        max_speed_while_down: 0.0,
                    });
                }
                Some(Exit::Final(status)) => {
                    let p = &self.procs[i];
                    if p.cfg.ends_mission && status.success() {
                        self.finish_by_goal(format!("{} finished", p.cfg.name), false);
                    } else {
                        self.end(
                            "aborted",
                            format!(
                                "node {} exited ({status}) and is not restarted ({} restarts of {} allowed, policy {:?}); see {}",
                                p.cfg.name,
                                p.restarts,
                                p.cfg.max_restarts,
                                p.cfg.restart,
                                p.log.display()
                            ),
                        );
                    }
                    return Ok(());
                }
                None => {}
            }
            let p = &mut self.procs[i];
            if p.restart_at.is_some_and(|at| Instant::now() >= at) {
                let cleaned = remove_dead_nodes();
                p.restarts += 1;
                tracing::info!(
                    "{}: restart {} of {} ({cleaned} dead nodes cleaned)",
                    p.cfg.name,
                    p.restarts,
                    p.cfg.max_restarts
                );
                p.spawn(&self.cfg.namespace)
                    .with_context(|| format!("restarting {}", p.cfg.name))?;
            }
            // A running node whose heartbeat stopped is hung: kill it, the policy restarts it.
            let hung = p.running()
                && secs(p.spawned_at) > self.cfg.ready_timeout_s.min(10.0)
                && self.watches[i]
                    .last()
                    .is_some_and(|(age, _)| age > ready_timeout);
            if hung {
                tracing::warn!("{}: heartbeat lost; killing it", p.cfg.name);
                p.kill();
            }
            if back(&self.watches[i], &self.procs[i], ready_timeout) {
                let name = self.procs[i].cfg.name.clone();
                for r in self
                    .report
                    .restarts
                    .iter_mut()
                    .filter(|r| r.node == name && r.ready_again_s.is_none())
                {
                    r.ready_again_s = Some(t);
                }
            }
        }
        match self.phase {
            Phase::Starting => {
                if self.watches.iter().all(|w| w.ready(ready_timeout)) {
                    tracing::info!(
                        "all {} nodes ready after {:.1} s; instruction: {}",
                        self.procs.len(),
                        secs(self.launched),
                        self.instruction
                    );
                    self.phase = Phase::Running;
                    self.started = Instant::now();
                    self.cpu_at_start = self.procs.iter().map(|p| p.cpu_seconds()).collect();
                    self.send_instruction()?;
                } else if secs(self.launched) > self.cfg.ready_timeout_s {
                    let waiting: Vec<&str> = self
                        .procs
                        .iter()
                        .zip(&self.watches)
                        .filter(|(_, w)| !w.ready(ready_timeout))
                        .map(|(p, _)| p.cfg.name.as_str())
                        .collect();
                    self.end(
                        "aborted",
                        format!(
                            "not ready within {} s: {}",
                            self.cfg.ready_timeout_s,
                            waiting.join(", ")
                        ),
                    );
                }
            }
            Phase::Running => {
                if t > self.cfg.mission_timeout_s {
                    let d = self.goal_distance();
                    self.report.goal_distance_m = d;
                    let at = d.map_or(String::new(), |d| format!(", {d:.2} m from the goal"));
                    self.end(
                        "failed",
                        format!("timed out after {} s{at}", self.cfg.mission_timeout_s),
                    );
                    return Ok(());
                }
                if self
                    .outstanding
                    .is_some_and(|i| self.replan_asked[i].elapsed() > REPLAN_TIMEOUT)
                {
                    tracing::warn!("replan request unanswered; giving up on it");
                    self.outstanding = None;
                }
                let reached = matches!((self.status, self.latest_plan),
                    (Some(s), Some((id, _))) if s.state == controller_state::REACHED && s.plan_id == id);
                if reached && self.outstanding.is_none() {
                    self.finish_by_goal("the controller reached the plan's goal".into(), true);
                    return Ok(());
                }
                if self.outstanding.is_none() {
                    if let Some(rule) = self.due_rule() {
                        self.ask_replan(rule)?;
                    }
                }
            }
        }
        Ok(())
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

pub struct Outcome {
    pub report: RunReport,
    pub report_path: std::path::PathBuf,
}

/// Runs the mission that `cfg` describes.
pub fn run(cfg_path: &Path, mut cfg: LaunchConfig, instruction: Option<String>) -> Result<Outcome> {
    let episode: Option<(Episode, std::path::PathBuf)> = match &cfg.episode {
        Some(e) => {
            let layout = DatasetLayout::new(&e.data);
            let ep = layout.episode(&e.split, &e.id)?;
            let scene = layout.scene_dir(&ep.scene_id);
            Some((ep, scene))
        }
        None => None,
    };
    let mut vars = Vars::default();
    let exe = std::env::current_exe().context("cannot find the supervisor's executable")?;
    let bin = exe.parent().unwrap_or(Path::new("."));
    vars.0.insert("bin", bin.display().to_string());
    vars.0.insert("out", cfg.out.display().to_string());
    if let (Some(e), Some((_, scene))) = (&cfg.episode, &episode) {
        vars.0.insert("data", e.data.display().to_string());
        vars.0.insert("split", e.split.clone());
        vars.0.insert("episode", e.id.clone());
        vars.0.insert("scene", scene.display().to_string());
    }
    for n in &mut cfg.nodes {
        n.resolve(&vars).map_err(|problem| {
            anyhow::anyhow!("{}: node {}: {problem}", cfg_path.display(), n.name)
        })?;
    }
    let instruction = instruction
        .or_else(|| cfg.instruction.clone())
        .or_else(|| {
            episode
                .as_ref()
                .map(|(e, _)| e.instruction.instruction_text.clone())
        })
        .with_context(|| {
            format!(
                "{}: no instruction: give --instruction, or `instruction` or `episode` in the config",
                cfg_path.display()
            )
        })?;
    InstructionMsg::new(1, &instruction)?;
    let logs = cfg.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;

    let cleaned = remove_dead_nodes();
    if cleaned > 0 {
        tracing::info!("removed the resources of {cleaned} dead iceoryx2 nodes");
    }
    let names = Names::new(&cfg.namespace)?;
    let bus = Bus::new(&format!("{}_supervisor", cfg.namespace))?;
    let inputs = Inputs {
        pose: bus.receiver(&names.pose())?,
        plan: bus.receiver(&names.plan())?,
        velocity: bus.receiver(&names.velocity())?,
        status: bus.receiver(&names.controller_status())?,
        map: bus.map_receiver(&names.map())?,
    };
    let watches = cfg
        .nodes
        .iter()
        .map(|n| HeartbeatWatch::new(&bus, &names, &n.name))
        .collect::<Result<Vec<_>, _>>()?;
    let recorder = if cfg.record {
        Some(Recorder::create(&cfg.out.join("run.mcap"))?)
    } else {
        None
    };
    let mut procs: Vec<Proc> = cfg
        .nodes
        .iter()
        .map(|n| Proc::new(n.clone(), &logs))
        .collect();
    for p in &mut procs {
        p.spawn(&cfg.namespace)
            .with_context(|| format!("cannot start node {} ({})", p.cfg.name, p.cfg.command))?;
    }
    let rules = cfg.replan.len();
    let mut m = Mission {
        report: RunReport {
            result: "aborted",
            reason: String::new(),
            goal_distance_m: None,
            namespace: cfg.namespace.clone(),
            instruction: instruction.clone(),
            episode: cfg
                .episode
                .as_ref()
                .map(|e| format!("{}/{}", e.split, e.id)),
            duration_s: 0.0,
            driven_length_m: 0.0,
            collision_samples: 0,
            plans: vec![],
            replans: vec![],
            restarts: vec![],
            latencies: Latencies::default(),
            cpu_percent: Default::default(),
            driven_path: vec![],
        },
        procs,
        watches,
        instruction_tx: bus.sender(&names.instruction())?,
        replan_tx: bus.sender(&names.replan())?,
        recorder,
        phase: Phase::Starting,
        launched: Instant::now(),
        started: Instant::now(),
        instruction,
        instruction_id: now_ns(),
        goal: episode.as_ref().map(|(e, _)| e.goal_position()),
        map: None,
        map_seq_planned: 0,
        pose: None,
        status: None,
        latest_plan: None,
        rules: vec![RuleState::new(); rules],
        outstanding: None,
        replan_asked: vec![],
        next_replan_id: 1,
        instruction_sent: None,
        result: None,
        pose_ages: vec![],
        cpu_at_start: vec![],
        idle: None,
        cfg,
    };

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let tick = waitset
        .attach_interval(TICK)
        .map_err(|e| anyhow::anyhow!("tick: {e:?}"))?;
    let attach = |l| {
        waitset
            .attach_notification(l)
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
    };
    let g_pose = attach(inputs.pose.listener())?;
    let g_plan = attach(inputs.plan.listener())?;
    let g_vel = attach(inputs.velocity.listener())?;
    let g_status = attach(inputs.status.listener())?;
    let g_map = attach(inputs.map.listener())?;
    let mut failure = None;
    let run = waitset.wait_and_process(|id| {
        let mut step = || -> Result<()> {
            if id.has_event_from(&g_pose) {
                inputs.pose.drain(|p| m.on_pose(p))?;
            }
            if id.has_event_from(&g_vel) {
                inputs.velocity.drain(|v| m.on_velocity(v))?;
            }
            if id.has_event_from(&g_status) {
                inputs.status.drain(|s| m.on_status(s))?;
            }
            if id.has_event_from(&g_plan) {
                inputs.plan.drain(|p| m.on_plan(p))?;
            }
            if id.has_event_from(&g_map) {
                inputs.map.peek_latest(|h, p| m.on_map(h, p))?.transpose()?;
            }
            if id.has_event_from(&tick) {
                m.tick()?;
            }
            Ok(())
        };
        if let Err(e) = step() {
            failure = Some(e);
        }
        if failure.is_some() || m.done() {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    match run {
        Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
            m.end("aborted", "interrupted by a signal".into())
        }
        Err(e) => m.end("aborted", format!("event loop failed: {e:?}")),
        _ => {}
    }
    if let Some(e) = &failure {
        m.end("aborted", format!("{e:#}"));
    }
    // Stop the nodes in reverse start order (the controller, listed last, sends a zero
    // command as it stops).
    for p in m.procs.iter_mut().rev() {
        p.stop(Duration::from_secs(3));
    }
    let (result, reason) = m.result.clone().unwrap_or(("aborted", "no result".into()));
    m.report.result = result;
    m.report.reason = reason;
    m.report.duration_s = if m.phase == Phase::Running {
        m.t()
    } else {
        0.0
    };
    m.report.summarise(std::mem::take(&mut m.pose_ages));
    if let Some(r) = m.recorder.take() {
        if let Err(e) = r.finish() {
            tracing::warn!("{e}");
        }
    }
    let report_path = m.cfg.out.join("report.json");
    write_atomic(&report_path, &serde_json::to_vec_pretty(&m.report)?)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    if let Some((map, _)) = &m.map {
        let img = draw(map, &m.report, m.goal.map(|g| [g[0], g[2]]));
        let png = m.cfg.out.join("run.png");
        write_atomic_with(&png, |w| {
            img.write_to(w, image::ImageFormat::Png)
                .map_err(std::io::Error::other)
        })
        .with_context(|| format!("cannot write {}", png.display()))?;
    }
    Ok(Outcome {
        report: m.report,
        report_path,
    })
}
