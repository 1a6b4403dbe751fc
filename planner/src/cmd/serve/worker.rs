//! The planner node's worker: it loads the planner, then turns jobs into plans on the plan
//! channel. Queued plan jobs are folded into the newest (a network request among them wins);
//! a `reextract` job on the cached prediction's map and instruction re-runs only A*; an
//! instruction that gives its goal as a point is planned by A* to it, without the network. A new
//! map is prepared (the planner's work on the map alone) as it arrives, after any plan
//! queued before it, so that the next plan on it does not wait for that work. The
//! frontier explorer answers by the request's reason instead: an arrival asks for the next
//! target, a blocked robot gives the target up, anything else (a new map) keeps the target
//! while it still is one, on a new way; when exploration is over its plan is `explored`.

use super::{NodePlanner, Request, ServeArgs};
use anyhow::{Context, Result};
use navone_ipc::messages::{now_ns, PlanKind, PlanMsg, ReplanReason};
use navone_ipc::{spawn_worker, NodeHarness, Queue, Sender, Worker, WorkerContext};
use navone_planner::explore::{ExploreConfig, Explorer, Step};
use navone_planner::{Extractor, Plan, PlanRequest, Planner};
use navone_runtime::body::Body;
use navone_runtime::{DatasetLayout, Episode, Pose, TopDownMap};
use std::rc::Rc;
use std::sync::Arc;
use std::time::Instant;

/// One piece of work for the worker.
pub enum Job {
    /// A map arrived: prepare it.
    Map {
        map: Arc<TopDownMap>,
        map_seq: u64,
    },
    Plan(PlanJob),
}

/// A plan to make.
pub struct PlanJob {
    pub instruction_id: u64,
    pub text: Arc<str>,
    /// A goal given as a point (no words to read): A* to it, no network.
    pub goal: Option<[f64; 3]>,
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

/// What makes the plans.
enum Mode {
    /// An instruction planner (the network, the oracle, blind) and its last prediction.
    Follow {
        planner: Box<dyn Planner>,
        extractor: Extractor,
        cache: Option<Cache>,
    },
    /// The frontier explorer.
    Explore(Explorer),
}

/// What the worker owns once loaded.
struct Planning {
    args: ServeArgs,
    episode: Option<Episode>,
    mode: Mode,
    /// Kept latest: a restarted controller gets the current plan within a heartbeat.
    plan_tx: Rc<Sender<PlanMsg>>,
    /// Plan ids grow across restarts too, so that a restarted planner's first plan is new.
    next_id: u64,
}

pub fn start(
    node: &NodeHarness,
    args: ServeArgs,
    episode: Option<Episode>,
    body: Body,
) -> Result<Worker<Job>> {
    Ok(spawn_worker(
        node,
        "worker",
        Queue::Unbounded,
        move |ctx| {
            let mut p = Planning::load(&ctx, args, episode, body)?;
            ctx.ready();
            while let Some(job) = ctx.next() {
                let (mut plan, mut map) = (None, None);
                for job in std::iter::once(job).chain(std::iter::from_fn(|| ctx.try_next())) {
                    match job {
                        Job::Plan(newer) => plan = Some(fold(plan, newer)),
                        Job::Map { map: m, map_seq } => map = Some((m, map_seq)),
                    }
                }
                if let Some(job) = plan {
                    p.answer(&job);
                }
                if let Some((m, seq)) = map {
                    p.prepare(&m, seq);
                }
            }
            Ok::<_, anyhow::Error>(())
        },
    )?)
}

/// `newer` with the stronger kind of the two: a network request among queued ones wins.
fn fold(older: Option<PlanJob>, mut newer: PlanJob) -> PlanJob {
    if let Some(older) = older {
        newer.request.kind = older.request.kind.stronger(newer.request.kind);
    }
    newer
}

impl Planning {
    fn load(
        ctx: &WorkerContext<Job>,
        args: ServeArgs,
        episode: Option<Episode>,
        body: Body,
    ) -> Result<Self> {
        let started = Instant::now();
        let inflation = body.radius_m + args.margin;
        let mode = match args.planner {
            NodePlanner::Frontier => Mode::Explore(Explorer::new(ExploreConfig {
                robot_radius_m: body.radius_m,
                ..ExploreConfig::default()
            })),
            NodePlanner::Follow(kind) => {
                let layout = args.episode.data.as_deref().map(DatasetLayout::new);
                let mut planner = kind
                    .load(&args.checkpoint, layout.as_ref(), 0)
                    .context("the planner could not be loaded")?;
                planner.set_inflation(inflation);
                planner
                    .warm_up()
                    .context("the planner's warm-up plan failed")?;
                let mut extractor = Extractor::new();
                extractor.inflation_m = inflation;
                Mode::Follow {
                    planner,
                    extractor,
                    cache: None,
                }
            }
        };
        let plan_tx = ctx.keep_latest(ctx.bus.sender(&ctx.names.plan())?);
        tracing::info!(
            "planner: {} ready in {:.1} s",
            args.planner.name(),
            started.elapsed().as_secs_f64()
        );
        Ok(Self {
            args,
            episode,
            mode,
            plan_tx,
            next_id: now_ns(),
        })
    }

    /// Prepares a new map for the plans to come; a failure is logged (the next plan on the
    /// map computes what it needs itself).
    fn prepare(&mut self, map: &TopDownMap, seq: u64) {
        if let Mode::Follow { planner, .. } = &mut self.mode {
            let t = Instant::now();
            match planner.prepare(map, seq) {
                Ok(()) => tracing::debug!(
                    "planner: map {seq} prepared in {:.1} ms",
                    t.elapsed().as_secs_f64() * 1e3
                ),
                Err(e) => tracing::warn!("planner: map {seq} could not be prepared: {e:#}"),
            }
        }
    }

    /// Plans for `job` and publishes the plan; a failure is logged and the worker goes on.
    fn answer(&mut self, job: &PlanJob) {
        let t = Instant::now();
        let (plan, kind) = match self.plan(job) {
            Ok(v) => v,
            Err(e) => {
                tracing::error!("planner: request {} failed: {e:#}", job.request.id);
                return;
            }
        };
        let plan_ms = t.elapsed().as_secs_f64() * 1e3;
        let stages = match (&self.mode, kind) {
            (Mode::Follow { planner, .. }, PlanKind::NETWORK) => planner.stage_times(),
            _ => None,
        };
        let stages = stages.map_or(String::new(), |s| format!(": {s}"));
        match self.publish(job, &plan, kind, plan_ms) {
            Ok(msg) => tracing::info!(
                "planner: plan {} ({}, {}, {} waypoints, {plan_ms:.1} ms{stages}; request {} for {})",
                msg.id,
                kind.name(),
                match &plan {
                    Some(p) if p.extraction.goal_snapped => "goal snapped",
                    Some(_) => "goal as predicted",
                    None => "where the robot is",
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
        let fresh = matches!(kind, PlanKind::NETWORK | PlanKind::GOAL);
        if let (Mode::Follow { cache, .. }, true, Some(plan)) = (&mut self.mode, fresh, plan) {
            *cache = Some(Cache {
                instruction_id: job.instruction_id,
                map_seq: job.map_seq,
                plan,
            });
        }
    }

    /// The plan for `job` and its kind, `None` for the explorer's end (no plan, the robot
    /// stays where it is).
    fn plan(&mut self, job: &PlanJob) -> Result<(Option<Plan>, PlanKind)> {
        let cost = self.args.cost;
        match &mut self.mode {
            Mode::Explore(explorer) => explore(explorer, job),
            Mode::Follow {
                planner,
                extractor,
                cache,
            } => {
                // Re-extracts on the cached prediction when the job allows it, else runs the
                // planner.
                let reusable = cache
                    .as_ref()
                    .filter(|c| c.map_seq == job.map_seq && c.instruction_id == job.instruction_id);
                if let Some(c) = reusable.filter(|_| job.request.kind == PlanKind::REEXTRACT) {
                    let plan = c.plan.reextract(extractor, &job.pose, cost)?;
                    return Ok((Some(plan), PlanKind::REEXTRACT));
                }
                if let Some(goal) = job.goal {
                    let plan = Plan::to_point(extractor, &job.map, &job.pose, goal)?;
                    return Ok((Some(plan), PlanKind::GOAL));
                }
                let req = PlanRequest {
                    map: &job.map,
                    map_seq: Some(job.map_seq),
                    start: job.pose,
                    instruction: &job.text,
                    episode: self.episode.as_ref(),
                };
                Ok((Some(planner.plan(&req, cost)?), PlanKind::NETWORK))
            }
        }
    }

    fn publish(
        &mut self,
        job: &PlanJob,
        plan: &Option<Plan>,
        kind: PlanKind,
        plan_ms: f64,
    ) -> Result<PlanMsg> {
        let here = job.pose.position_xyz();
        let (waypoints, goal) = match plan {
            Some(p) => (&p.waypoints[..], p.goal),
            None => (&[here][..], here),
        };
        let mut msg = PlanMsg::new(waypoints)?;
        msg.id = self.next_id;
        msg.instruction_id = job.instruction_id;
        msg.map_seq = job.map_seq;
        msg.request_id = job.request.id;
        msg.goal = goal;
        msg.plan_ms = plan_ms;
        msg.kind = kind;
        msg.stamp_ns = now_ns();
        self.plan_tx.send(msg)?;
        self.next_id += 1;
        Ok(msg)
    }
}

/// The explorer's answer to `job`, by why it was asked: the next target on an arrival, another
/// one when the robot could not get to this one, the nearest again on a changed map.
fn explore(explorer: &mut Explorer, job: &PlanJob) -> Result<(Option<Plan>, PlanKind)> {
    let (map, pose) = (&*job.map, &job.pose);
    let step = match job.request.reason {
        ReplanReason::ARRIVED => explorer.next(map, pose)?,
        ReplanReason::BLOCKED | ReplanReason::NO_PROGRESS => {
            tracing::info!(
                "planner: the robot cannot get to its target ({}): its frontier is blacklisted",
                job.request.reason.name()
            );
            explorer.unreachable();
            explorer.next(map, pose)?
        }
        _ => explorer.replan(map, pose)?,
    };
    Ok(match step {
        Step::Goto(plan) => (Some(*plan), PlanKind::EXPLORE),
        Step::Done(why) => {
            tracing::info!(
                "planner: exploration over ({why:?}) after {} targets",
                explorer.targets()
            );
            (None, PlanKind::EXPLORED)
        }
    })
}
