//! `navone-controller serve`: the DWA controller as a node. It wakes on its control interval
//! (never sleeps), reads the newest pose, takes in new plans and maps as they arrive, and
//! publishes a velocity command and its status every step. It sends zero velocity while the
//! pose or plan is stale, while there is no map or plan, and while the planner's heartbeat is
//! missing (the planner is down: hold still until it is back).

use anyhow::{Context, Result};
use navone_controller::dwa::{BlockReason, Dwa, Status, StopReason};
use navone_controller::ControllerConfig;
use navone_runtime::ipc::messages::{
    controller_state, node_state, now_ns, now_s, ControllerStatusMsg, PlanMsg, VelocityMsg,
    MAX_WAYPOINTS,
};
use navone_runtime::ipc::node::run_event_loop;
use navone_runtime::ipc::{HeartbeatWatch, NodeHarness, HEARTBEAT_PERIOD};
use navone_runtime::unicycle::UnicycleState;
use std::path::Path;
use std::time::Duration;

/// How long the planner may miss heartbeats before the robot is held still.
const PLANNER_TIMEOUT: Duration = Duration::from_millis(500);

fn reason_of(status: Status) -> &'static str {
    match status {
        Status::Following | Status::Rotating | Status::Reached => "",
        Status::Blocked(BlockReason::NoAdmissibleVelocity) => "no_admissible_velocity",
        Status::Blocked(BlockReason::NoProgress) => "no_progress",
        Status::Blocked(BlockReason::Oscillation) => "oscillation",
        Status::Stopped(StopReason::NoMap) => "no_map",
        Status::Stopped(StopReason::NoPlan) => "no_plan",
        Status::Stopped(StopReason::StalePose) => "stale_pose",
        Status::Stopped(StopReason::StalePlan) => "stale_plan",
    }
}

fn state_of(status: Status) -> u32 {
    match status {
        Status::Following | Status::Rotating => controller_state::FOLLOWING,
        Status::Reached => controller_state::REACHED,
        Status::Blocked(_) => controller_state::BLOCKED,
        Status::Stopped(_) => controller_state::STOPPED,
    }
}

pub fn serve(config: &Path) -> Result<()> {
    let cfg = ControllerConfig::load(config)?;
    let mut node = NodeHarness::new("controller")?;
    let names = node.names.clone();
    let pose_rx = node.bus.receiver(&names.pose())?;
    let plan_rx = node.bus.receiver(&names.plan())?;
    let map_rx = node.bus.map_receiver(&names.map())?;
    let cmd_tx = node.bus.sender(&names.velocity())?;
    let status_tx = node.bus.sender(&names.controller_status())?;
    let mut planner = HeartbeatWatch::new(&node.bus, &names, "planner")?;

    let waitset = node.waitset()?;
    let tick = waitset
        .attach_interval(Duration::from_secs_f64(1.0 / cfg.rate_hz))
        .context("control interval")?;
    let beat = waitset
        .attach_interval(HEARTBEAT_PERIOD)
        .context("heartbeat")?;
    let _map_guard = waitset
        .attach_notification(map_rx.listener())
        .context("map")?;
    let _plan_guard = waitset
        .attach_notification(plan_rx.listener())
        .context("plan")?;

    let mut dwa = Dwa::new(cfg);
    let mut waypoints: Vec<[f64; 3]> = Vec::with_capacity(MAX_WAYPOINTS);
    let (mut plan_id, mut seq, mut has_map, mut has_pose) = (0u64, 0u64, false, false);
    tracing::info!(
        "controller: {} Hz on namespace {}",
        cfg.rate_hz,
        names.namespace()
    );

    let result = run_event_loop(&waitset, |id| -> Result<()> {
        // Samples come with a wake-up, or (history handed to a late subscriber) without
        // one: look on every wake-up.
        if let Some((map, map_seq)) = map_rx.latest()? {
            dwa.set_map(&map);
            has_map = true;
            tracing::info!(
                "controller: map {map_seq} ({}×{})",
                map.width(),
                map.height()
            );
        }
        if let Some(plan) = plan_rx.latest()? {
            take_plan(&mut dwa, &plan, &mut waypoints, &mut plan_id);
        }
        if id.has_event_from(&beat) {
            node.beat();
        }
        if id.has_event_from(&tick) {
            let now = now_s();
            planner.poll()?;
            if let Some(p) = pose_rx.latest()? {
                if let Some(pose) = p.pose() {
                    dwa.update_pose(UnicycleState::from_pose(&pose), p.stamp_ns as f64 * 1e-9);
                    has_pose = true;
                }
            }
            let planner_up = planner.ready(PLANNER_TIMEOUT);
            let mut status = ControllerStatusMsg {
                stamp_ns: now_ns(),
                seq,
                plan_id,
                ..Default::default()
            };
            let cmd = if planner_up {
                // The plan stays valid while its planner is alive.
                dwa.touch_plan(now);
                let out = dwa.step(now);
                status.state = state_of(out.status);
                status.set_reason(reason_of(out.status));
                status.cross_track_m = out.cross_track;
                status.progress_m = out.progress;
                status.plan_length_m = out.plan_length;
                out.cmd
            } else {
                dwa.update_velocity(0.0, 0.0);
                status.state = controller_state::STOPPED;
                status.set_reason("planner_down");
                Default::default()
            };
            seq += 1;
            cmd_tx.send(VelocityMsg {
                stamp_ns: now_ns(),
                seq,
                v: cmd.v,
                w: cmd.w,
            })?;
            status_tx.send(status)?;
            if has_map && has_pose {
                node.set_state(node_state::READY);
            }
        }
        Ok(())
    });
    // Leave the robot still whatever ended the loop.
    let _ = cmd_tx.send(VelocityMsg {
        stamp_ns: now_ns(),
        seq: seq + 1,
        v: 0.0,
        w: 0.0,
    });
    result?;
    tracing::info!("controller: stopped");
    Ok(())
}

fn take_plan(dwa: &mut Dwa, plan: &PlanMsg, waypoints: &mut Vec<[f64; 3]>, plan_id: &mut u64) {
    if plan.id == *plan_id {
        return;
    }
    plan.waypoints_xyz(waypoints);
    dwa.set_plan(waypoints, now_s());
    *plan_id = plan.id;
    tracing::info!(
        "controller: plan {} ({} waypoints, {})",
        plan.id,
        plan.len,
        navone_runtime::ipc::messages::plan_kind::name(plan.kind)
    );
}
