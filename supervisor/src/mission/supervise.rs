//! The processes. A node is lost when it exits, when its heartbeat is [`HOLD_AFTER`] late,
//! or when its worker has been busy on one job for `plan_timeout_s`; from then on the
//! supervisor says `holding` and the robot holds still, until the node says `ready` again.
//! An exit is restarted per the node's policy (with back-off, the robot's last pose handed
//! over) or ends the mission; a node that refused its configuration ends it at once with its
//! own message; a node whose heartbeat stays missing for `heartbeat_timeout_s`, or whose
//! worker hangs, is killed and its policy restarts it.

use super::Mission;
use crate::procs::{last_words, Exit, Proc};
use crate::report::OutageRecord;
use anyhow::{Context, Result};
use navone_ipc::bus::{remove_dead_nodes, RESUME_POSE_ENV};
use navone_ipc::messages::now_ns;
use navone_ipc::{HeartbeatWatch, NodeRole, HOLD_AFTER};
use std::time::{Duration, Instant};

/// A node that has not been ready since it started is watched for lost heartbeats and hangs
/// only once it has run this long (it may still be loading).
const HUNG_GRACE_S: f64 = 10.0;

/// Whether a node's current process says `ready` (a beat the process sent before it died
/// does not count).
pub(super) fn back(watch: &HeartbeatWatch, proc: &Proc, timeout: Duration) -> bool {
    watch.ready(timeout) && watch.last().map(|(_, m)| m.pid) == proc.pid()
}

/// What a running node's heartbeat says of it.
#[derive(Debug, PartialEq)]
pub(super) enum Liveness {
    Fine,
    /// Its heartbeat is [`HOLD_AFTER`] late: the robot holds still.
    Late,
    /// Its heartbeat has been missing `heartbeat_timeout_s`, or its worker has been busy on
    /// one job `plan_timeout_s`: kill it.
    Hung(String),
}

/// Judges a node by the age of its last heartbeat and how long its worker has been busy.
pub(super) fn judge(
    age: Duration,
    busy_s: f64,
    heartbeat_timeout_s: f64,
    plan_timeout_s: f64,
) -> Liveness {
    if busy_s > plan_timeout_s {
        Liveness::Hung(format!("worker busy for {busy_s:.1} s"))
    } else if age.as_secs_f64() > heartbeat_timeout_s {
        Liveness::Hung(format!("no heartbeat for {:.1} s", age.as_secs_f64()))
    } else if age > HOLD_AFTER {
        Liveness::Late
    } else {
        Liveness::Fine
    }
}

impl Mission {
    /// Looks after every process once; stops early when an exit ended the mission.
    pub(super) fn supervise(&mut self) -> Result<()> {
        for i in 0..self.procs.len() {
            if self.on_exit(i) {
                return Ok(());
            }
            self.restart_if_due(i)?;
            self.check_liveness(i);
            self.note_if_back(i);
        }
        Ok(())
    }

    /// Opens an outage of node `i` (unless one is open) or adds `cause` to it.
    fn lost(&mut self, i: usize, cause: String) {
        if let Some(k) = self.down[i] {
            let o = &mut self.report.outages[k];
            if !o.cause.contains(&cause) {
                o.cause = format!("{}; {cause}", o.cause);
            }
            return;
        }
        let name = self.procs[i].cfg.name.clone();
        tracing::warn!("{name}: lost ({cause}); holding the robot");
        let at = self.t();
        // With the controller down no command comes: its last one holds until its deadline.
        let held = (name == NodeRole::CONTROLLER.name).then(|| match self.last_cmd {
            Some(c) if c.v != 0.0 || c.w != 0.0 => {
                c.deadline_ns.saturating_sub(now_ns()) as f64 * 1e-9
            }
            _ => 0.0,
        });
        self.report.outages.push(OutageRecord {
            node: name,
            at_s: at,
            cause,
            restarted: false,
            ready_again_s: None,
            held_after_s: held,
            max_speed_while_down: 0.0,
            max_turn_while_down: 0.0,
        });
        self.down[i] = Some(self.report.outages.len() - 1);
    }

    /// Handles node `i`'s exit, if it exited; `true` when that ended the mission.
    fn on_exit(&mut self, i: usize) -> bool {
        let Some(exit) = self.procs[i].poll() else {
            return false;
        };
        let status = match &exit {
            Exit::WillRestart(s) | Exit::Final(s) | Exit::Misconfigured(s) => *s,
        };
        self.watches[i].reset();
        self.lost(i, format!("exited ({status})"));
        let p = &self.procs[i];
        match exit {
            Exit::WillRestart(_) => return false,
            Exit::Misconfigured(_) => {
                let why = format!(
                    "node {} refused its configuration: {}",
                    p.cfg.name,
                    last_words(&p.log, 1)
                );
                self.config_problem = true;
                self.end("aborted", why);
            }
            Exit::Final(_) if p.cfg.ends_mission && status.success() => {
                let why = format!("{} finished", p.cfg.name);
                self.finish_by_goal(why, false);
            }
            Exit::Final(_) => {
                let why = format!(
                    "node {} exited ({status}) and is not restarted ({} restarts of {} allowed, policy {:?}); see {}",
                    p.cfg.name,
                    p.restarts,
                    p.cfg.max_restarts,
                    p.cfg.restart,
                    p.log.display()
                );
                self.end("aborted", why);
            }
        }
        true
    }

    fn restart_if_due(&mut self, i: usize) -> Result<()> {
        let p = &mut self.procs[i];
        if p.restart_at.is_none_or(|at| Instant::now() < at) {
            return Ok(());
        }
        let cleaned = remove_dead_nodes();
        p.restarts += 1;
        tracing::info!(
            "{}: restart {} of {} ({cleaned} dead nodes cleaned)",
            p.cfg.name,
            p.restarts,
            p.cfg.max_restarts
        );
        let resume: Vec<(&str, String)> = self
            .pose
            .map(|m| {
                let [x, y, z] = m.position;
                let [qx, qy, qz, qw] = m.orientation;
                (RESUME_POSE_ENV, format!("{x},{y},{z},{qx},{qy},{qz},{qw}"))
            })
            .into_iter()
            .collect();
        p.spawn(&self.cfg.namespace, &resume)
            .with_context(|| format!("restarting {}", p.cfg.name))?;
        self.report.restarts += 1;
        if let Some(k) = self.down[i] {
            self.report.outages[k].restarted = true;
        }
        Ok(())
    }

    /// A running node whose heartbeat is late is lost (the robot holds); one whose heartbeat
    /// stays missing, or whose worker has been busy on one job too long, is hung: it is
    /// killed and its policy restarts it.
    fn check_liveness(&mut self, i: usize) {
        let p = &self.procs[i];
        let loading = !p.was_ready
            && p.spawned_at.elapsed().as_secs_f64() <= self.cfg.ready_timeout_s.min(HUNG_GRACE_S);
        if !p.running() || loading {
            return;
        }
        let Some((age, beat)) = self.watches[i].last() else {
            return;
        };
        let busy_s = match beat.busy_since_ns {
            0 => 0.0,
            t => now_ns().saturating_sub(t) as f64 * 1e-9,
        };
        match judge(
            age,
            busy_s,
            self.cfg.heartbeat_timeout_s,
            self.cfg.plan_timeout_s,
        ) {
            Liveness::Fine => {}
            Liveness::Late => self.lost(i, "heartbeat lost".into()),
            Liveness::Hung(why) => {
                tracing::warn!("{}: hung ({why}); killing it", self.procs[i].cfg.name);
                self.lost(i, why);
                self.procs[i].kill();
            }
        }
    }

    fn note_if_back(&mut self, i: usize) {
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s).min(HOLD_AFTER);
        if !back(&self.watches[i], &self.procs[i], timeout) {
            return;
        }
        self.procs[i].was_ready = true;
        if let Some(k) = self.down[i].take() {
            let t = self.t();
            let o = &mut self.report.outages[k];
            o.ready_again_s = Some(t);
            tracing::info!("{}: back after {:.2} s", o.node, t - o.at_s);
        }
    }

    /// Whether every node is up: no outage open and every process running.
    pub(super) fn loop_whole(&self) -> bool {
        self.down.iter().all(Option::is_none) && self.procs.iter().all(Proc::running)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_heartbeat_holds_the_robot_and_a_missing_one_or_a_long_job_is_a_hang() {
        let ms = Duration::from_millis;
        assert_eq!(judge(ms(100), 0.0, 2.0, 15.0), Liveness::Fine);
        assert_eq!(judge(ms(350), 0.0, 2.0, 15.0), Liveness::Late);
        assert!(
            matches!(judge(ms(2100), 0.0, 2.0, 15.0), Liveness::Hung(w) if w.contains("no heartbeat"))
        );
        // A planner beating from its event loop while its worker never comes back.
        assert!(
            matches!(judge(ms(100), 15.5, 2.0, 15.0), Liveness::Hung(w) if w.contains("busy for 15.5"))
        );
        assert_eq!(judge(ms(100), 14.0, 2.0, 15.0), Liveness::Fine);
    }
}
