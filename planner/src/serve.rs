//! `navone-planner serve`: the planner as a node. The event loop keeps the newest pose and
//! map, takes instructions and replan requests, and hands jobs to a worker thread that owns
//! the planner, so that the node keeps its heartbeat while the network runs. The worker
//! caches the last prediction (probability maps, the map they were made on): a `reextract`
//! request on an unchanged map re-runs A* from the current pose to the predicted goal in
//! milliseconds; anything else (a new instruction, a changed map, a `network` request) runs
//! the network again. A restarted planner gets the current instruction from the channel's
//! history and plans from wherever the robot is.

use anyhow::{bail, Context, Result};
use candle_core::Device;
use navone_planner::baselines::Oracle;
use navone_planner::infer::NavOnePlanner;
use navone_planner::text::default_dir;
use navone_planner::{CostModel, Extractor, Plan, PlanRequest, Planner};
use navone_runtime::ipc::messages::{node_state, now_ns, plan_kind, replan_reason, PlanMsg};
use navone_runtime::ipc::node::run_event_loop;
use navone_runtime::ipc::{Bus, NodeHarness, HEARTBEAT_PERIOD};
use navone_runtime::{DatasetLayout, Episode, Pose, TopDownMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args)]
pub struct ServeArgs {
    /// `navone` (the network) or `oracle` (plans on the episode's reference path).
    #[arg(long, default_value = "navone")]
    planner: String,
    #[arg(long, default_value = "models/navone-tiny.safetensors")]
    checkpoint: PathBuf,
    /// The episode (for the oracle, which needs its reference path).
    #[arg(long)]
    data: Option<PathBuf>,
    #[arg(long, default_value = "val_unseen")]
    split: String,
    #[arg(long)]
    episode: Option<String>,
    #[arg(long, value_enum, default_value = "paper")]
    cost: CostArg,
    /// Keep paths this far from obstacles where the map allows, m (robot radius + margin).
    #[arg(long, default_value_t = 0.28)]
    inflation: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum CostArg {
    Paper,
    Geometric,
}

/// One piece of work for the worker.
struct Job {
    instruction_id: u64,
    text: Arc<str>,
    request_id: u64,
    reason: u32,
    kind: u32,
    map: Arc<TopDownMap>,
    map_seq: u64,
    pose: Pose,
}

/// The last prediction, kept for re-extraction.
struct Cache {
    instruction_id: u64,
    map_seq: u64,
    plan: Plan,
}

const LOADING: u8 = 0;
const LOADED: u8 = 1;
const FAILED: u8 = 2;

pub fn serve(args: ServeArgs) -> Result<()> {
    let mut node = NodeHarness::new("planner")?;
    let names = node.names.clone();
    let instruction_rx = node.bus.receiver(&names.instruction())?;
    let replan_rx = node.bus.receiver(&names.replan())?;
    let pose_rx = node.bus.receiver(&names.pose())?;
    let map_rx = node.bus.map_receiver(&names.map())?;

    let episode = match (&args.data, &args.episode) {
        (Some(d), Some(id)) => Some(DatasetLayout::new(d).episode(&args.split, id)?),
        _ => None,
    };
    if args.planner == "oracle" && episode.is_none() {
        bail!(
            "--planner oracle needs --data DIR and --episode ID (it plans on the reference path)"
        );
    }
    if args.planner != "oracle" && args.planner != "navone" {
        bail!("--planner {}: expected navone or oracle", args.planner);
    }
    let (job_tx, job_rx) = crossbeam_channel::unbounded::<Job>();
    let state = Arc::new(AtomicU8::new(LOADING));
    let worker_state = state.clone();
    let namespace = names.clone();
    let worker = std::thread::Builder::new()
        .name("planner-worker".into())
        .spawn(move || worker(args, episode, namespace, job_rx, worker_state))
        .context("cannot start the planner worker")?;

    let waitset = node.waitset()?;
    let beat = waitset
        .attach_interval(HEARTBEAT_PERIOD)
        .context("heartbeat")?;
    let _g_instr = waitset.attach_notification(instruction_rx.listener())?;
    let _g_replan = waitset.attach_notification(replan_rx.listener())?;
    let _g_map = waitset.attach_notification(map_rx.listener())?;
    // The pose is read when needed (on every wake-up), not woken for: at 50 Hz it would keep
    // an idle planner busy.

    let mut map: Option<(Arc<TopDownMap>, u64)> = None;
    let mut pose: Option<Pose> = None;
    let mut instruction: Option<(u64, Arc<str>)> = None;
    // A request that came before the map, pose or model were there.
    let mut pending: Option<(u64, u32, u32)> = None;

    let result = run_event_loop(&waitset, |id| -> Result<()> {
        // Samples come with a wake-up, or (history handed to a late or restarted
        // subscriber) without one: look at every channel on every wake-up.
        if let Some((m, seq)) = map_rx.latest()? {
            tracing::info!("planner: map {seq} ({}×{})", m.width(), m.height());
            map = Some((Arc::new(m), seq));
        }
        if let Some(p) = pose_rx.latest()? {
            pose = p.pose().or(pose);
        }
        if let Some(msg) = instruction_rx.latest()? {
            if instruction.as_ref().map(|i| i.0) != Some(msg.id) {
                let text: Arc<str> = msg.text()?.into();
                tracing::info!("planner: instruction {}: {text}", msg.id);
                instruction = Some((msg.id, text));
                pending = Some((0, replan_reason::INSTRUCTION, plan_kind::NETWORK));
            }
        }
        replan_rx.drain(|r| {
            if instruction.as_ref().map(|i| i.0) == Some(r.instruction_id) {
                // Merge with a request not yet handed out: the network wins.
                let kind = pending.map_or(r.kind, |p| p.2.min(r.kind));
                pending = Some((r.id, r.reason, kind));
            }
        })?;
        if id.has_event_from(&beat) {
            node.beat();
        }
        match state.load(Ordering::Acquire) {
            FAILED => bail!("the planner could not be loaded"),
            LOADED => {}
            _ => return Ok(()),
        }
        if let (Some((m, seq)), Some(p)) = (&map, &pose) {
            node.set_state(node_state::READY);
            if let (Some((request_id, reason, kind)), Some((iid, text))) =
                (pending.take(), &instruction)
            {
                job_tx
                    .send(Job {
                        instruction_id: *iid,
                        text: text.clone(),
                        request_id,
                        reason,
                        kind,
                        map: m.clone(),
                        map_seq: *seq,
                        pose: *p,
                    })
                    .context("the planner worker has stopped")?;
            }
        }
        Ok(())
    });
    drop(job_tx);
    let _ = worker.join();
    result?;
    Ok(())
}

fn worker(
    args: ServeArgs,
    episode: Option<Episode>,
    names: navone_runtime::ipc::Names,
    jobs: crossbeam_channel::Receiver<Job>,
    state: Arc<AtomicU8>,
) {
    let setup = || -> Result<_> {
        let started = Instant::now();
        let planner: Box<dyn Planner> = match args.planner.as_str() {
            "oracle" => Box::new(Oracle::default()),
            _ => Box::new(
                NavOnePlanner::load(&args.checkpoint, &default_dir(), &Device::Cpu)
                    .with_context(|| format!("loading {}", args.checkpoint.display()))?,
            ),
        };
        let bus = Bus::new(&format!("{}_planner_worker", names.namespace()))?;
        let plan_tx = bus.sender(&names.plan())?;
        tracing::info!(
            "planner: {} loaded in {:.1} s",
            args.planner,
            started.elapsed().as_secs_f64()
        );
        Ok((planner, bus, plan_tx))
    };
    // The bus stays alive as long as the sender it made.
    let (mut planner, _bus, plan_tx) = match setup() {
        Ok(v) => v,
        Err(e) => {
            tracing::error!("planner: {e:#}");
            state.store(FAILED, Ordering::Release);
            return;
        }
    };
    state.store(LOADED, Ordering::Release);
    let cost = match args.cost {
        CostArg::Paper => CostModel::Paper,
        CostArg::Geometric => CostModel::Geometric,
    };
    planner.set_inflation(args.inflation);
    let mut extractor = Extractor::new();
    extractor.inflation_m = args.inflation;
    let mut cache: Option<Cache> = None;
    // Plan ids grow across restarts too, so that a restarted planner's first plan is new.
    let mut next_id = now_ns();
    while let Ok(mut job) = jobs.recv() {
        // Only the newest request matters; a network request among them wins.
        while let Ok(newer) = jobs.try_recv() {
            let kind = job.kind.min(newer.kind);
            job = newer;
            job.kind = kind;
        }
        let t = Instant::now();
        let reusable = cache
            .as_ref()
            .filter(|c| c.map_seq == job.map_seq && c.instruction_id == job.instruction_id);
        let result = match reusable {
            Some(c) if job.kind == plan_kind::REEXTRACT => c
                .plan
                .reextract(&mut extractor, &job.pose, cost)
                .map(|p| (p, plan_kind::REEXTRACT))
                .map_err(anyhow::Error::from),
            _ => {
                let req = PlanRequest {
                    map: &job.map,
                    start: job.pose,
                    instruction: &job.text,
                    episode: episode.as_ref(),
                };
                planner
                    .plan(&req, cost)
                    .map(|p| (p, plan_kind::NETWORK))
                    .map_err(anyhow::Error::from)
            }
        };
        let (plan, kind) = match result {
            Ok(v) => v,
            Err(e) => {
                tracing::error!("planner: request {} failed: {e:#}", job.request_id);
                continue;
            }
        };
        let plan_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut msg = match PlanMsg::new(&plan.waypoints) {
            Ok(m) => m,
            Err(e) => {
                tracing::error!("planner: {e}");
                continue;
            }
        };
        msg.id = next_id;
        msg.instruction_id = job.instruction_id;
        msg.map_seq = job.map_seq;
        msg.request_id = job.request_id;
        msg.goal = plan.goal;
        msg.plan_ms = plan_ms;
        msg.kind = kind;
        msg.stamp_ns = now_ns();
        next_id += 1;
        if let Err(e) = plan_tx.send(msg) {
            tracing::error!("planner: plan not sent: {e}");
            continue;
        }
        tracing::info!(
            "planner: plan {} ({}, {}, {} waypoints, {:.1} ms; request {} for {})",
            msg.id,
            plan_kind::name(kind),
            if plan.extraction.goal_snapped {
                "goal snapped"
            } else {
                "goal as predicted"
            },
            msg.len,
            plan_ms,
            job.request_id,
            replan_reason::name(job.reason)
        );
        if kind == plan_kind::NETWORK {
            cache = Some(Cache {
                instruction_id: job.instruction_id,
                map_seq: job.map_seq,
                plan,
            });
        }
    }
}
