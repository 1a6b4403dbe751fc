//! A serving launch (`serve: true`): instruction after instruction in one launch. A result
//! ends the mission, not the launch: the mission's report is written to
//! `out/missions/NNN.json`, the robot holds, and the loop waits for the next instruction; a
//! new instruction while driving replaces the mission. The mission channel says where the
//! supervisor stands (waiting, running, and how the last mission ended), for clients such as
//! the ROS 2 bridge's `/navone/status`.

use super::{Mission, Phase, Requests};
use crate::report::MissionSummary;
use anyhow::Result;
use navone_ipc::messages::{MissionState, MissionStatusMsg};
use navone_runtime::atomic_file::write_json;
use std::time::{Duration, Instant};

/// The mission status goes out at least this often.
const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// What a serving launch keeps between missions.
#[derive(Default)]
pub(super) struct Served {
    /// Missions ended so far.
    pub finished: u64,
    /// How the last one ended.
    pub last: Option<(MissionState, u64, String)>,
    /// The status last published and when.
    published: Option<(MissionStatusMsg, Instant)>,
    seq: u64,
}

impl Mission {
    /// In a serving launch, a mission's result (`reached`, `failed`, or `replaced`) ends the
    /// mission and the loop waits for the next instruction; returns whether it did.
    pub(super) fn serve_result(&mut self, result: &'static str, reason: &str) -> bool {
        let served = matches!(result, "reached" | "failed" | "replaced");
        if !(self.cfg.serve && served && self.phase == Phase::Running) {
            return false;
        }
        let n = self.served.finished + 1;
        tracing::info!("mission {n} {result}: {reason}; waiting for the next instruction");
        let mut report = self.current_report();
        report.result = result;
        report.reason = reason.to_string();
        let path = self.cfg.out.join("missions").join(format!("{n:03}.json"));
        if let Err(e) = std::fs::create_dir_all(self.cfg.out.join("missions"))
            .map_err(anyhow::Error::from)
            .and_then(|()| write_json(&path, &report).map_err(anyhow::Error::from))
        {
            tracing::warn!("cannot write {}: {e:#}", path.display());
        }
        self.report.missions.push(MissionSummary {
            instruction: self.instruction.clone(),
            result,
            reason: reason.to_string(),
            duration_s: report.duration_s,
            driven_length_m: report.driven_length_m,
            plans: report.plans.len(),
            replans: report.replans.len(),
            report: path.display().to_string(),
        });
        let state = match result {
            "reached" => MissionState::REACHED,
            _ => MissionState::FAILED,
        };
        self.served.finished = n;
        self.served.last = Some((state, self.instruction_id, reason.to_string()));
        self.phase = Phase::Waiting;
        self.plan = None;
        self.requests.outstanding = None;
        true
    }

    /// A client's instruction (already the mission's) starts the next mission of a serving
    /// launch.
    pub(super) fn serve_instruction(&mut self) -> Result<()> {
        let now = Instant::now();
        self.phase = Phase::Running;
        self.started = now;
        self.plan = None;
        self.status = None;
        // The episode's goal belongs to the episode's instruction alone; a goal given as a
        // point is the mission's.
        self.goal = self.instruction_goal;
        self.rules = super::rules::Rules::new(self.cfg.replan.clone(), now);
        self.requests = Requests {
            next_id: self.requests.next_id,
            ..Requests::default()
        };
        self.pose_ages.clear();
        self.report.next_mission(&self.instruction);
        self.send_instruction()
    }

    /// The supervisor's mission as the mission channel carries it.
    fn mission_status(&self) -> MissionStatusMsg {
        let (state, id, reason) = match (&self.result, self.phase) {
            (Some((r, why)), _) => {
                let state = match *r {
                    "reached" | "explored" => MissionState::REACHED,
                    "failed" => MissionState::FAILED,
                    _ => MissionState::ABORTED,
                };
                (state, self.instruction_id, why.clone())
            }
            (None, Phase::Running) => (MissionState::RUNNING, self.instruction_id, String::new()),
            (None, Phase::Starting) => (MissionState::WAITING, 0, "starting the nodes".into()),
            (None, Phase::Waiting) => match &self.served.last {
                Some((state, id, why)) => (*state, *id, why.clone()),
                None => (
                    MissionState::WAITING,
                    0,
                    "waiting for an instruction".into(),
                ),
            },
        };
        let mut msg = MissionStatusMsg::new(state, id, &reason);
        msg.finished = self.served.finished;
        msg.goal_distance_m = self.goal_distance().unwrap_or(f64::NAN);
        msg
    }

    /// Publishes the mission status when it changed, and at least once a second.
    pub(super) fn publish_mission(&mut self) -> Result<()> {
        let mut msg = self.mission_status();
        let same = |a: &MissionStatusMsg, b: &MissionStatusMsg| {
            (a.state, a.instruction_id, a.finished, a.reason)
                == (b.state, b.instruction_id, b.finished, b.reason)
        };
        let due = self
            .served
            .published
            .as_ref()
            .is_none_or(|(last, at)| !same(last, &msg) || at.elapsed() >= STATUS_PERIOD);
        if due {
            self.served.seq += 1;
            msg.seq = self.served.seq;
            self.mission_tx.send(msg)?;
            self.served.published = Some((msg, Instant::now()));
        }
        Ok(())
    }
}
