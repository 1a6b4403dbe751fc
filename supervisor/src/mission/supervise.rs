//! The processes: an exit is restarted per the node's policy (with back-off) or ends the
//! mission; a running node whose heartbeat stopped is killed (its policy restarts it); a
//! restarted node that says `ready` again closes its restart record.

use super::Mission;
use crate::procs::{Exit, Proc};
use crate::report::RestartRecord;
use anyhow::{Context, Result};
use navone_runtime::ipc::bus::remove_dead_nodes;
use navone_runtime::ipc::HeartbeatWatch;
use std::time::{Duration, Instant};

/// A node is killed as hung only once it has run this long (a fresh one is still loading).
const HUNG_GRACE_S: f64 = 10.0;

/// Whether a node's current process says `ready` (a beat the process sent before it died
/// does not count).
pub(super) fn back(watch: &HeartbeatWatch, proc: &Proc, timeout: Duration) -> bool {
    watch.ready(timeout) && watch.last().map(|(_, m)| m.pid) == proc.pid()
}

impl Mission {
    /// Looks after every process once; stops early when a final exit ended the mission.
    pub(super) fn supervise(&mut self) -> Result<()> {
        for i in 0..self.procs.len() {
            if self.on_exit(i) {
                return Ok(());
            }
            self.restart_if_due(i)?;
            self.kill_if_hung(i);
            self.note_if_back(i);
        }
        Ok(())
    }

    /// Handles node `i`'s exit, if it exited; `true` when that ended the mission.
    fn on_exit(&mut self, i: usize) -> bool {
        match self.procs[i].poll() {
            Some(Exit::WillRestart(status)) => {
                let name = self.procs[i].cfg.name.clone();
                tracing::warn!("{name}: exited ({status}); restarting");
                self.watches[i].reset();
                self.report.restarts.push(RestartRecord {
                    node: name,
                    at_s: self.t(),
                    exit: status.to_string(),
                    ready_again_s: None,
                    held_after_s: None,
                    max_speed_while_down: 0.0,
                });
                false
            }
            Some(Exit::Final(status)) => {
                let p = &self.procs[i];
                if p.cfg.ends_mission && status.success() {
                    self.finish_by_goal(format!("{} finished", p.cfg.name), false);
                } else {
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
                true
            }
            None => false,
        }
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
        p.spawn(&self.cfg.namespace)
            .with_context(|| format!("restarting {}", p.cfg.name))
    }

    /// A running node whose heartbeat stopped is hung: kill it, the policy restarts it.
    fn kill_if_hung(&mut self, i: usize) {
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        let p = &mut self.procs[i];
        let hung = p.running()
            && p.spawned_at.elapsed().as_secs_f64() > self.cfg.ready_timeout_s.min(HUNG_GRACE_S)
            && self.watches[i].last().is_some_and(|(age, _)| age > timeout);
        if hung {
            tracing::warn!("{}: heartbeat lost; killing it", p.cfg.name);
            p.kill();
        }
    }

    fn note_if_back(&mut self, i: usize) {
        let timeout = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        if !back(&self.watches[i], &self.procs[i], timeout) {
            return;
        }
        let t = self.t();
        let name = &self.procs[i].cfg.name;
        for r in self
            .report
            .restarts
            .iter_mut()
            .filter(|r| &r.node == name && r.ready_again_s.is_none())
        {
            r.ready_again_s = Some(t);
        }
    }
}
