//! The planner node's worker: it loads the planner, then turns jobs into plans on the plan
//! channel. Queued jobs are folded into the newest (a network request among them wins); a
//! `reextract` job on the cached prediction's map and instruction re-runs only A*.

use super::{Request, ServeArgs};
use anyhow::{Context, Result};
use navone_planner::{Extractor, Plan, PlanRequest, Planner};
use navone_runtime::ipc::messages::{now_ns, PlanKind, PlanMsg};
use navone_runtime::ipc::{spawn_worker, NodeHarness, Queue, Sender, Worker, WorkerContext};
use navone_runtime::{DatasetLayout, Episode, Pose, TopDownMap};
use std::rc::Rc;
use std::sync::Arc;
use std::time::Instant;

/// One piece of work for the worker.
pub struct Job {
    pub instruction_id: u64,
    pub text: Arc<str>,
    pub request: Request,
    pub map: Arc<TopDownMap>,
    pub map_seq: u64,
    pub pose: Pose,
}

/// The last network prediction, kept for re-extraction.
struct Cache {
    instruction_id: u64,
    map_seq: u64,
    plan: Plan,
}

/// What the worker owns once loaded.
struct Planning {
    args: ServeArgs,
    episode: Option<Episode>,
    planner: Box<dyn Planner>,
    extractor: Extractor,
    cache: Option<Cache>,
    /// Kept latest: a restarted controller gets the current plan within a heartbeat.
    plan_tx: Rc<Sender<PlanMsg>>,
    /// Plan ids grow across restarts too, so that a restarted planner's first plan is new.
    next_id: u64,
}

pub fn start(node: &NodeHarness, args: ServeArgs, episode: Option<Episode>) -> Result<Worker<Job>> {
    Ok(spawn_worker(
        node,
        "worker",
        Queue::Unbounded,
        move |ctx| {
            let mut p = Planning::load(&ctx, args, episode)?;
            ctx.ready();
            while let Some(mut job) = ctx.next() {
                while let Some(newer) = ctx.try_next() {
                    let kind = job.request.kind.stronger(newer.request.kind);
                    job = newer;
                    job.request.kind = kind;
                }
                p.answer(&job);
            }
            Ok::<_, anyhow::Error>(())
        },
    )?)
}

impl Planning {
    fn load(ctx: &WorkerContext<Job>, args: ServeArgs, episode: Option<Episode>) -> Result<Self> {
        let started = Instant::now();
        let layout = args.episode.data.as_deref().map(DatasetLayout::new);
        let mut planner = args
            .planner
            .load(&args.checkpoint, layout.as_ref(), 0)
            .context("the planner could not be loaded")?;
        planner.set_inflation(args.inflation);
        let mut extractor = Extractor::new();
        extractor.inflation_m = args.inflation;
        let plan_tx = ctx.keep_latest(ctx.bus.sender(&ctx.names.plan())?);
        tracing::info!(
            "planner: {} loaded in {:.1} s",
            planner.name(),
            started.elapsed().as_secs_f64()
        );
        Ok(Self {
            args,
            episode,
            planner,
            extractor,
            cache: None,
            plan_tx,
            next_id: now_ns(),
        })
    }

    /// Plans for `job` and publishes the plan; a failure is logged and the worker goes on.
    fn answer(&mut self, job: &Job) {
        let t = Instant::now();
        let (plan, kind) = match self.plan(job) {
            Ok(v) => v,
            Err(e) => {
                tracing::error!("planner: request {} failed: {e:#}", job.request.id);
                return;
            }
        };
        let plan_ms = t.elapsed().as_secs_f64() * 1e3;
        match self.publish(job, &plan, kind, plan_ms) {
            Ok(msg) => tracing::info!(
                "planner: plan {} ({}, {}, {} waypoints, {plan_ms:.1} ms; request {} for {})",
                msg.id,
                kind.name(),
                if plan.extraction.goal_snapped {
                    "goal snapped"
                } else {
                    "goal as predicted"
                },
                msg.len,
                job.request.id,
                job.request.reason.name()
            ),
            Err(e) => {
                tracing::error!("planner: plan not sent: {e:#}");
                return;
            }
        }
        if kind == PlanKind::NETWORK {
            self.cache = Some(Cache {
                instruction_id: job.instruction_id,
                map_seq: job.map_seq,
                plan,
            });
        }
    }

    /// Re-extracts on the cached prediction when the job allows it, else runs the planner.
    fn plan(&mut self, job: &Job) -> Result<(Plan, PlanKind)> {
        let reusable = self
            .cache
            .as_ref()
            .filter(|c| c.map_seq == job.map_seq && c.instruction_id == job.instruction_id);
        if let Some(c) = reusable.filter(|_| job.request.kind == PlanKind::REEXTRACT) {
            let plan = c
                .plan
                .reextract(&mut self.extractor, &job.pose, self.args.cost)?;
            return Ok((plan, PlanKind::REEXTRACT));
        }
        let req = PlanRequest {
            map: &job.map,
            start: job.pose,
            instruction: &job.text,
            episode: self.episode.as_ref(),
        };
        Ok((self.planner.plan(&req, self.args.cost)?, PlanKind::NETWORK))
    }

    fn publish(&mut self, job: &Job, plan: &Plan, kind: PlanKind, plan_ms: f64) -> Result<PlanMsg> {
        let mut msg = PlanMsg::new(&plan.waypoints)?;
        msg.id = self.next_id;
        msg.instruction_id = job.instruction_id;
        msg.map_seq = job.map_seq;
        msg.request_id = job.request.id;
        msg.goal = plan.goal;
        msg.plan_ms = plan_ms;
        msg.kind = kind;
        msg.stamp_ns = now_ns();
        self.plan_tx.send(msg)?;
        self.next_id += 1;
        Ok(msg)
    }
}
