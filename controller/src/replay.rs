//! The controller node replayed along a recording of it: a fresh [`Dwa`] takes in the
//! recorded maps, plans and poses as the node took them in ([`PlanIntake`]), steps where the
//! node sent each command (at the time of the node's step, its status's stamp), and its
//! command and status are set beside the recorded ones. After each step it is told the recorded command, so that it
//! stays on the live run's track and a difference shows where it arises, not after it. Steps
//! where the node held the robot still without stepping ([`Hold`]) are held again.
//! With the live node's settings a replay gives the recorded commands; with others, what
//! those would have commanded from the same states.

use crate::dwa::{Dwa, Sampled, StepOutput};
use crate::intake::PlanIntake;
use crate::report::{reported, Hold};
use crate::ControllerConfig;
use navone_ipc::messages::{ControllerState, PlanKind};
use navone_recording::{Logged, Seen};
use navone_runtime::unicycle::UnicycleState;

/// Commands closer than this (m/s, rad/s) are the same.
pub const SAME_COMMAND: f64 = 1e-3;

/// One command of the recording beside the replay's.
#[derive(Debug, Clone)]
pub struct Compared<'a> {
    /// The time of the node's step, s (its status's stamp, else the command's).
    pub t: f64,
    pub live: (f64, f64),
    /// The state and reason of the node's status with that command, where recorded.
    pub live_status: Option<(&'a str, &'a str)>,
    /// The replay's step; `None` where the node held the robot without a step.
    pub replay: Option<StepOutput>,
    /// Clearance beyond the footprint where the robot stood, m.
    pub clearance: Option<f64>,
    /// Where this step is the one explained: every arc its search sampled (none where it
    /// did not search: turning in place, at the goal, stopped).
    pub arcs: Option<Vec<ArcRow>>,
}

/// One arc an explained step sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct ArcRow {
    pub v: f64,
    pub w: f64,
    /// Least clearance beyond the footprint along it, m; `None` where inadmissible.
    pub min_clearance: Option<f64>,
    /// Each critic's weighted score (empty where inadmissible) and their sum.
    pub scores: Vec<f64>,
    pub cost: f64,
}

impl Compared<'_> {
    /// Whether the replay commanded and reported what the node did.
    pub fn same(&self) -> bool {
        let Some(out) = &self.replay else {
            return true;
        };
        let (state, reason) = reported(out.status);
        (out.cmd.v - self.live.0).abs() <= SAME_COMMAND
            && (out.cmd.w - self.live.1).abs() <= SAME_COMMAND
            && self
                .live_status
                .is_none_or(|live| live == (state.name(), reason))
    }
}

/// How a replay went.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Summary {
    pub commands: usize,
    /// Commands sent while the node held the robot (not stepped).
    pub held: usize,
    pub differ: usize,
    /// The stamp of the first that differs, s.
    pub first_differ: Option<f64>,
}

/// Replays `events` (a recording's) with `cfg`, handing each command's comparison to `each`;
/// the first step at or after `explain_at` (s, the recording's clock) comes with its arcs.
pub fn replay(
    cfg: ControllerConfig,
    events: &[Logged],
    explain_at: Option<f64>,
    mut each: impl FnMut(&Compared),
) -> Summary {
    let statuses = Statuses::of(events);
    let mut node = Node {
        dwa: Dwa::new(cfg),
        intake: PlanIntake::default(),
        explain_at,
        sum: Summary::default(),
    };
    // In the order they were sent, which is the order the node could have them in (the
    // recorder logs each a little later, by how busy it was); a command at the time of its
    // step, which its status gives (stamped after the pose is read, before the search).
    let mut sent: Vec<(f64, &Logged, Option<StatusAt>)> = events
        .iter()
        .map(|e| match e.what {
            Seen::Command { .. } => {
                let status = statuses.at(e.stamp_s());
                (status.map_or(e.stamp_s(), |s| s.0), e, status)
            }
            _ => (e.stamp_s(), e, None),
        })
        .collect();
    sent.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (at, e, status) in sent {
        match &e.what {
            Seen::Map(map) => node.dwa.set_map(map),
            Seen::Plan(p) => {
                let what = (p.id, p.kind == PlanKind::EXPLORE.name(), p.goal);
                node.intake.take(&mut node.dwa, what, &p.waypoints, at);
            }
            Seen::Pose(pose) => node.dwa.update_pose(UnicycleState::from_pose(pose), at),
            Seen::Command { v, w } => {
                let live_status = status.map(|s| (s.1, s.2));
                each(&node.command(at, (*v, *w), live_status));
            }
            Seen::Status { .. } => {}
        }
    }
    node.sum
}

/// The replayed node between messages.
struct Node {
    dwa: Dwa,
    intake: PlanIntake,
    /// The step still to explain, s.
    explain_at: Option<f64>,
    sum: Summary,
}

impl Node {
    /// The step at `t` where the node sent `live` with `live_status`, beside it; after it
    /// the controller takes the live command as the robot's velocity.
    fn command<'a>(
        &mut self,
        t: f64,
        live: (f64, f64),
        live_status: Option<(&'a str, &'a str)>,
    ) -> Compared<'a> {
        let held = live_status.is_some_and(|(state, why)| {
            state == ControllerState::STOPPED.name() && Hold::of_reason(why).is_some()
        });
        let mut arcs = None;
        let replay = (!held).then(|| {
            self.dwa.touch_plan(t);
            match self.explain_at {
                Some(at) if t >= at => {
                    self.explain_at = None;
                    let rows = arcs.insert(Vec::new());
                    self.dwa.step_observed(t, &mut |s| rows.push(row(s)))
                }
                _ => self.dwa.step(t),
            }
        });
        self.dwa.update_velocity(live.0, live.1);
        let c = Compared {
            t,
            live,
            live_status,
            replay,
            clearance: self.dwa.clearance_here(),
            arcs,
        };
        self.sum.commands += 1;
        self.sum.held += usize::from(held);
        if !c.same() {
            self.sum.differ += 1;
            self.sum.first_differ.get_or_insert(t);
        }
        c
    }
}

fn row(s: &Sampled) -> ArcRow {
    ArcRow {
        v: s.v,
        w: s.w,
        min_clearance: s.arc.map(|a| a.min_clearance),
        scores: s.scores.to_vec(),
        cost: s.cost,
    }
}

/// A status's stamp (s), state and reason.
type StatusAt<'a> = (f64, &'a str, &'a str);

/// The node's statuses by stamp: each is sent with a command, stamped just before it.
struct Statuses<'a>(Vec<StatusAt<'a>>);

impl<'a> Statuses<'a> {
    /// Within this of a command's stamp, s, a status is that command's.
    const PAIRED: f64 = 0.005;

    fn of(events: &'a [Logged]) -> Self {
        let mut all: Vec<_> = events
            .iter()
            .filter_map(|e| match &e.what {
                Seen::Status { state, reason } => {
                    Some((e.stamp_s(), state.as_str(), reason.as_str()))
                }
                _ => None,
            })
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self(all)
    }

    /// The status (stamp, state, reason) sent with the command stamped `t`.
    fn at(&self, t: f64) -> Option<StatusAt<'a>> {
        let i = self.0.partition_point(|s| s.0 < t);
        let near = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| self.0.get(j))
            .filter(|s| (s.0 - t).abs() <= Self::PAIRED)
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()));
        near.copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::reported;
    use image::{GrayImage, Luma, RgbImage};
    use navone_recording::RecordedPlan;
    use navone_runtime::map::{MapMeta, OCC_FREE, OCC_OBSTACLE};
    use navone_runtime::{Pose, TopDownMap};

    /// A 4 m × 3 m room of 5 cm cells, walled round, with a pillar in its middle.
    fn room() -> TopDownMap {
        let (w, h) = (80, 60);
        let occ = GrayImage::from_fn(w, h, |c, r| {
            let wall = r < 2 || c < 2 || r >= h - 2 || c >= w - 2;
            let pillar = (36..44).contains(&c) && (26..34).contains(&r);
            Luma([if wall || pillar {
                OCC_OBSTACLE
            } else {
                OCC_FREE
            }])
        });
        let meta = MapMeta::at_origin(w, h, 0.05);
        TopDownMap::new(meta, RgbImage::new(w, h), GrayImage::new(w, h), occ).unwrap()
    }

    fn logged(t: f64, what: Seen) -> Logged {
        let ns = (t * 1e9).round() as u64;
        Logged {
            log_ns: ns,
            stamp_ns: ns,
            what,
        }
    }

    /// A live node emulated: the robot driven round the pillar by `cfg`'s controller, the
    /// loop held (zero, no step) for `held` steps from step 20, and what a recording of it
    /// logs: the map, the plan, every pose, every command with its status.
    fn recorded_run(cfg: ControllerConfig, held: usize) -> Vec<Logged> {
        let map = room();
        let way = [[0.5, 0.0, 0.5], [1.5, 0.0, 2.4], [3.5, 0.0, 2.4]];
        let mut events = vec![logged(0.0, Seen::Map(map.clone()))];
        let plan = RecordedPlan {
            id: 1,
            kind: "network".into(),
            goal: way[2],
            waypoints: way.to_vec(),
        };
        events.push(logged(0.0, Seen::Plan(plan)));
        let mut dwa = Dwa::new(cfg);
        dwa.set_map(&map);
        dwa.set_plan(&way, 0.0);
        let period = 1.0 / cfg.rate_hz;
        let mut s = UnicycleState {
            x: 0.5,
            z: 0.5,
            yaw: 0.0,
        };
        for k in 0..400 {
            let t = (k + 1) as f64 * period;
            let pose = Pose::from_yaw(s.x, 0.0, s.z, s.yaw);
            events.push(logged(t - 0.01, Seen::Pose(pose)));
            dwa.update_pose(s, t - 0.01);
            let hold = (20..20 + held).contains(&k);
            let (cmd, state, reason) = if hold {
                dwa.update_velocity(0.0, 0.0);
                (
                    crate::Command::default(),
                    "stopped",
                    Hold::SupervisorHolding.reason(),
                )
            } else {
                dwa.touch_plan(t);
                let out = dwa.step(t);
                let (state, reason) = reported(out.status);
                (out.cmd, state.name(), reason)
            };
            let status = Seen::Status {
                state: state.into(),
                reason: reason.into(),
            };
            events.push(logged(t - 1e-5, status));
            events.push(logged(t, Seen::Command { v: cmd.v, w: cmd.w }));
            if state == "reached" {
                break;
            }
            s = s.step(cmd.v, cmd.w, period);
        }
        events
    }

    #[test]
    fn the_node_replayed_with_its_own_settings_commands_what_it_did() {
        let cfg = ControllerConfig::default();
        let events = recorded_run(cfg, 10);
        let mut last = None;
        let sum = replay(cfg, &events, None, |c| last = c.replay.map(|o| o.status));
        let commands = events
            .iter()
            .filter(|e| matches!(e.what, Seen::Command { .. }))
            .count();
        assert!(
            commands > 50,
            "{commands} commands: the robot did not drive"
        );
        assert_eq!(
            last,
            Some(crate::Status::Reached),
            "the run went round the pillar"
        );
        assert_eq!(
            (sum.commands, sum.held, sum.differ),
            (commands, 10, 0),
            "{sum:?}"
        );
    }

    #[test]
    fn other_settings_show_where_they_would_have_commanded_otherwise() {
        let cfg = ControllerConfig::default();
        let events = recorded_run(cfg, 0);
        let slower = ControllerConfig {
            v_max: cfg.v_max / 2.0,
            ..cfg
        };
        let mut slower_at_top_speed = 0;
        let sum = replay(slower, &events, None, |c| {
            let top = c.live.0 > cfg.v_max - 1e-6;
            slower_at_top_speed += usize::from(top && c.replay.is_some_and(|o| o.cmd.v < c.live.0));
        });
        assert!(sum.differ > 0 && sum.first_differ.is_some(), "{sum:?}");
        assert!(
            slower_at_top_speed > 0,
            "where the robot drove at full speed the replay asked for less"
        );
    }
}
