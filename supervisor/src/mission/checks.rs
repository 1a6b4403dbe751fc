//! The two checks of every tick: before the mission, whether every node is ready (then the
//! instruction goes out) or the start-up has taken too long; during it, the timeout, an
//! unanswered replan, the goal, and the replan rules.

use super::rules::Situation;
use super::{secs, Mission, Phase, REPLAN_TIMEOUT};
use crate::config::Task;
use anyhow::Result;
use navone_ipc::messages::ControllerState;
use std::time::{Duration, Instant};

/// How often the start-up says which nodes it still waits for, s.
const STARTUP_SAY_S: f64 = 10.0;

impl Mission {
    pub(super) fn check_startup(&mut self) -> Result<()> {
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        let ready = self.watches.iter().all(|w| w.ready(timeout));
        if ready && self.instruction.is_empty() {
            tracing::info!(
                "all {} nodes ready after {:.1} s; waiting for an instruction",
                self.procs.len(),
                secs(self.launched)
            );
            self.phase = Phase::Waiting;
            self.cpu.start(&self.procs);
            return Ok(());
        }
        if ready {
            tracing::info!(
                "all {} nodes ready after {:.1} s; instruction: {}",
                self.procs.len(),
                secs(self.launched),
                self.instruction
            );
            self.phase = Phase::Running;
            self.started = Instant::now();
            self.cpu.start(&self.procs);
            return self.send_instruction();
        }
        let waiting: Vec<&str> = self
            .procs
            .iter()
            .zip(&self.watches)
            .filter(|(_, w)| !w.ready(timeout))
            .map(|(p, _)| p.cfg.name.as_str())
            .collect();
        // Never a silent wait: every 10 s, who is not ready yet.
        let tens = (secs(self.launched) / STARTUP_SAY_S) as u64;
        if tens > self.startup_said {
            self.startup_said = tens;
            tracing::info!(
                "waiting for {} to say ready ({:.0} of {} s; each node's log says why)",
                waiting.join(", "),
                secs(self.launched),
                self.cfg.ready_timeout_s
            );
        }
        if secs(self.launched) > self.cfg.ready_timeout_s {
            let why = format!(
                "not ready within {} s: {}",
                self.cfg.ready_timeout_s,
                waiting.join(", ")
            );
            self.end("aborted", why);
        }
        Ok(())
    }

    pub(super) fn check_mission(&mut self) -> Result<()> {
        let budget = self
            .cfg
            .explore_budget_s
            .filter(|_| self.cfg.task == Task::Explore);
        if let Some(b) = budget.filter(|&b| self.t() > b) {
            let why = format!("the exploration budget of {b} s is spent (frontiers are left)");
            self.end("explored", why);
            return Ok(());
        }
        if self.t() > self.cfg.mission_timeout_s && self.cfg.task == Task::Explore {
            let why = format!(
                "exploration not over after {} s",
                self.cfg.mission_timeout_s
            );
            self.end("failed", why);
            return Ok(());
        }
        if self.t() > self.cfg.mission_timeout_s {
            let d = self.goal_distance();
            self.report.goal_distance_m = d;
            let at = d.map_or(String::new(), |d| format!(", {d:.2} m from the goal"));
            let why = format!("timed out after {} s{at}", self.cfg.mission_timeout_s);
            self.end("failed", why);
            return Ok(());
        }
        let outstanding = self.requests.outstanding;
        if outstanding.is_some_and(|i| self.requests.asked[i].elapsed() > REPLAN_TIMEOUT) {
            tracing::warn!("replan request unanswered; giving up on it");
            self.requests.outstanding = None;
        }
        if self.requests.outstanding.is_some() {
            return Ok(());
        }
        let Some(situation) = self.situation() else {
            return Ok(());
        };
        if situation.status.state == ControllerState::REACHED && self.cfg.task == Task::Navigate {
            self.finish_by_goal("the controller reached the plan's goal".into(), true);
            return Ok(());
        }
        match self.rules.due(&situation, Instant::now()) {
            Some(rule) => self.ask_replan(rule),
            None => Ok(()),
        }
    }

    /// The controller's status about the current plan; `None` before there is one, or while
    /// the controller still reports on an older plan.
    fn situation(&self) -> Option<Situation> {
        let (status, plan) = (self.status?, self.plan?);
        if status.plan_id != plan.id {
            return None;
        }
        let map_changed = self
            .map
            .as_ref()
            .is_some_and(|(_, seq)| *seq != self.map_seq_planned);
        Some(Situation {
            status,
            plan_at: plan.at,
            map_changed,
        })
    }
}
