//! `navone-planner serve`: the planner as a node. The event loop keeps the newest pose and
//! map, takes instructions and replan requests, and hands jobs to a worker that owns the
//! planner, so that the node keeps its heartbeat while the network runs. The worker caches
//! the last prediction (probability maps, the map they were made on), and prepares each new
//! map as it arrives (the planner's work on the map alone: for NavOne, the resampled grid and
//! the network's visual tokens), so that the next plan waits only for the instruction's and
//! the pose's part. A `reextract` request on an unchanged map re-runs A* from the current
//! pose to the predicted goal in milliseconds; anything else (a new instruction, a changed
//! map, a `network` request) runs the network again. A restarted planner gets the current
//! instruction from the channel's history and plans from wherever the robot is. With `--planner frontier` the node explores
//! instead (`worker`'s explorer): each plan goes to the nearest frontier it can reach.

mod worker;

use anyhow::{bail, Result};
use clap::ValueEnum;
use navone_ipc::messages::{
    InstructionMsg, MapHeader, NodeState, PlanKind, PoseMsg, ReplanMsg, ReplanReason,
};
use navone_ipc::{NodeHarness, NodeRole, Receiver, SliceReceiver, Worker, WorkerState};
use navone_planner::{CostModel, PlannerKind};
use navone_runtime::body::{Body, BodyArgs};
use navone_runtime::cli::EpisodeArgs;
use navone_runtime::exit::misconfigured;
use navone_runtime::{Episode, Pose, TopDownMap};
use std::path::PathBuf;
use std::sync::Arc;
use worker::{Job, PlanJob};

/// What the node plans: an instruction with one of `eval`'s planners, or exploration. The
/// explorer is a mode of the planner node rather than a node of its own: it takes the same
/// inputs (map, pose, replan requests), answers on the same plan channel the controller and
/// supervisor already watch, and a launch swaps one for the other by an argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodePlanner {
    Follow(PlannerKind),
    /// The nearest reachable frontier of the live map, until none is left.
    Frontier,
}

impl NodePlanner {
    fn name(self) -> String {
        match self {
            NodePlanner::Follow(kind) => kind
                .to_possible_value()
                .map_or_else(String::new, |v| v.get_name().to_string()),
            NodePlanner::Frontier => "frontier".into(),
        }
    }

    fn parse(s: &str) -> Result<Self, String> {
        match s {
            "frontier" => Ok(NodePlanner::Frontier),
            _ => PlannerKind::from_str(s, false)
                .map(NodePlanner::Follow)
                .map_err(|_| format!("{s:?}: expected navone, oracle, blind or frontier")),
        }
    }
}

#[derive(clap::Args)]
pub struct ServeArgs {
    /// The planner: navone (the network), oracle (plans on the episode's reference path),
    /// blind, or frontier (explores the live map; the instruction only starts it).
    #[arg(long, value_parser = NodePlanner::parse, default_value = "navone")]
    planner: NodePlanner,
    /// NavOne checkpoint (for --planner navone).
    #[arg(long, default_value = "models/navone-tiny.safetensors")]
    checkpoint: PathBuf,
    /// The episode the oracle plans on (and blind's dataset).
    #[command(flatten)]
    episode: EpisodeArgs,
    /// Cost model of the extractor.
    #[arg(long, value_enum, default_value_t = CostModel::Paper)]
    cost: CostModel,
    /// Paths keep the body's radius and this much more clear of obstacles where the map
    /// allows, m (a global planner's inflation).
    #[arg(long, default_value_t = 0.10)]
    margin: f64,
    /// The footprint: paths keep clear by its radius (and the margin); with --planner
    /// frontier, targets and the ways to them keep clear of every obstacle seen.
    #[command(flatten)]
    body: BodyArgs,
}

impl ServeArgs {
    /// The episode and the body the arguments name, checked against what the planner needs.
    fn resolve(&self) -> Result<(Option<Episode>, Body)> {
        let episode = self.episode.load()?.map(|(_, e)| e);
        let body = self.body.load()?;
        let kind = |k| self.planner == NodePlanner::Follow(k);
        if kind(PlannerKind::Oracle) && episode.is_none() {
            bail!("--planner oracle needs --data DIR and --episode ID (it plans on the reference path)");
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            bail!("--margin {}: expected a number of metres ≥ 0", self.margin);
        }
        if kind(PlannerKind::Blind) && self.episode.data.is_none() {
            bail!(
                "--planner blind needs --data DIR (it draws path lengths from its training split)"
            );
        }
        Ok((episode, body))
    }
}

/// The node's channels. The pose is read when needed (on every wake-up), not woken for: at
/// 50 Hz it would keep an idle planner busy.
struct Ports {
    instruction: Receiver<InstructionMsg>,
    replan: Receiver<ReplanMsg>,
    pose: Receiver<PoseMsg>,
    map: SliceReceiver<MapHeader>,
}

/// A plan asked for and not yet handed to the worker.
#[derive(Debug, Clone, Copy)]
struct Request {
    /// The replan request's id (0 for a new instruction).
    id: u64,
    reason: ReplanReason,
    kind: PlanKind,
}

/// What the event loop keeps between wake-ups.
#[derive(Default)]
struct Inputs {
    map: Option<(Arc<TopDownMap>, u64)>,
    /// The map is newer than the last one handed to the worker to prepare.
    map_unprepared: bool,
    pose: Option<Pose>,
    /// The instruction: its id, its words and, for a goal given as a point, that point.
    instruction: Option<(u64, Arc<str>, Option<[f64; 3]>)>,
    /// A request that came before the map, pose or model were there.
    pending: Option<Request>,
    /// The frontier planner: the first instruction starts exploring and no later one
    /// restarts it (a client's instruction meanwhile is for the mission after).
    explores: bool,
}

pub fn serve(args: ServeArgs) -> Result<()> {
    let (episode, body) = args.resolve().map_err(misconfigured)?;
    let node = NodeHarness::new(NodeRole::PLANNER)?;
    let (bus, names) = (node.bus(), node.names());
    let ports = Ports {
        instruction: bus.receiver(&names.instruction())?,
        replan: bus.receiver(&names.replan())?,
        pose: bus.receiver(&names.pose())?,
        map: bus.map_receiver(&names.map())?,
    };
    let explores = matches!(args.planner, NodePlanner::Frontier);
    let worker = worker::start(&node, args, episode, body)?;
    let _instruction = node.wake_on(&ports.instruction)?;
    let _replan = node.wake_on(&ports.replan)?;
    let _map = node.wake_on(&ports.map)?;
    let mut inputs = Inputs {
        explores,
        ..Inputs::default()
    };
    node.run(|_| -> Result<()> {
        // Samples come with a wake-up, or (history handed to a late or restarted
        // subscriber) without one: look at every channel on every wake-up.
        inputs.take(&node, &ports)?;
        match worker.state() {
            WorkerState::Starting => Ok(()),
            WorkerState::Ready => inputs.dispatch(&node, &worker),
            WorkerState::Failed => {
                Err(misconfigured(worker.failure().unwrap_or_else(|| {
                    "the planner could not be loaded".into()
                })))
            }
            WorkerState::Ended => bail!("the planner worker has stopped"),
        }
    })?;
    Ok(())
}

impl Inputs {
    fn take(&mut self, node: &NodeHarness, ports: &Ports) -> Result<()> {
        if let Some(decoded) = ports.map.latest()? {
            if let Some((m, seq)) = node.valid(ports.map.name(), decoded) {
                tracing::info!("planner: map {seq} ({}×{})", m.width(), m.height());
                self.map = Some((Arc::new(m), seq));
                self.map_unprepared = true;
            }
        }
        if let Some(p) = node.latest(&ports.pose)? {
            self.pose = p.pose().or(self.pose);
        }
        if let Some(msg) = node.latest(&ports.instruction)? {
            self.take_instruction(&msg);
        }
        node.take(&ports.replan, |r| {
            if self.instruction.as_ref().map(|i| i.0) == Some(r.instruction_id) {
                // Merge with a request not yet handed out: the network wins.
                let kind = self.pending.map_or(r.kind, |p| p.kind.stronger(r.kind));
                self.pending = Some(Request {
                    id: r.id,
                    reason: r.reason,
                    kind,
                });
            }
        })?;
        Ok(())
    }

    /// A validated instruction: a new one asks for a network plan.
    fn take_instruction(&mut self, msg: &InstructionMsg) {
        if self.instruction.as_ref().map(|i| i.0) == Some(msg.id) {
            return;
        }
        let Ok(text) = msg.text() else {
            return;
        };
        if self.explores && self.instruction.is_some() {
            tracing::info!(
                "planner: instruction {} left for after exploring: {text}",
                msg.id
            );
            return;
        }
        tracing::info!("planner: instruction {}: {text}", msg.id);
        self.instruction = Some((msg.id, text.into(), msg.goal()));
        self.pending = Some(Request {
            id: 0,
            reason: ReplanReason::INSTRUCTION,
            kind: PlanKind::NETWORK,
        });
    }

    /// A new map goes to the worker to be prepared; once the map and the pose are there the
    /// node is ready, and a pending request goes to the worker.
    fn dispatch(&mut self, node: &NodeHarness, worker: &Worker<Job>) -> Result<()> {
        if let Some((map, map_seq)) = self.map.as_ref().filter(|_| self.map_unprepared) {
            self.map_unprepared = false;
            let (map, map_seq) = (map.clone(), *map_seq);
            if !worker.send(Job::Map { map, map_seq }) {
                bail!("the planner worker has stopped");
            }
        }
        let (Some((map, map_seq)), Some(pose)) = (&self.map, self.pose) else {
            return Ok(());
        };
        node.set_state(NodeState::READY);
        let (Some(request), Some((instruction_id, text, goal))) = (self.pending, &self.instruction)
        else {
            return Ok(());
        };
        self.pending = None;
        let job = Job::Plan(PlanJob {
            instruction_id: *instruction_id,
            text: text.clone(),
            goal: *goal,
            request,
            map: map.clone(),
            map_seq: *map_seq,
            pose,
        });
        if !worker.send(job) {
            bail!("the planner worker has stopped");
        }
        Ok(())
    }
}
