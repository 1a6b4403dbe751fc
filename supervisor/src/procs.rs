//! The node processes: spawning with the loop's namespace and a log file, noticing exits,
//! restarts with back-off per the node's policy, and a clean stop (SIGTERM, then SIGKILL).
//! Every node is started with `PR_SET_PDEATHSIG`: if the supervisor dies, even by SIGKILL,
//! the kernel sends each node SIGTERM (the controller's way out sends zero velocity). A node
//! that exits with the configuration code ([`navone_runtime::exit::CONFIG`]) is never
//! restarted: the same configuration would fail the same way.

use crate::config::{NodeConfig, Restart};
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub struct Proc {
    pub cfg: NodeConfig,
    pub log: PathBuf,
    child: Option<Child>,
    /// Restarts so far.
    pub restarts: u32,
    /// When a restart is due (after its back-off).
    pub restart_at: Option<Instant>,
    pub spawned_at: Instant,
    /// The current process has said `ready` at least once.
    pub was_ready: bool,
    /// Spawned at least once in this mission.
    started: bool,
}

/// What happened to a process since the last look.
pub enum Exit {
    /// It exited; restart is scheduled.
    WillRestart(ExitStatus),
    /// It exited and will not be restarted (policy or too many restarts).
    Final(ExitStatus),
    /// It refused its configuration ([`navone_runtime::exit::CONFIG`]): never restarted.
    Misconfigured(ExitStatus),
}

impl Proc {
    pub fn new(cfg: NodeConfig, log_dir: &Path) -> Self {
        let log = log_dir.join(format!("{}.log", cfg.name));
        Self {
            cfg,
            log,
            child: None,
            restarts: 0,
            restart_at: None,
            spawned_at: Instant::now(),
            was_ready: false,
            started: false,
        }
    }

    /// Starts the node on `namespace` with `extra_env` beside its own environment. Its log
    /// starts empty on the mission's first start (a run into the same folder replaces the
    /// last one's, as its report and recording do) and a restart appends to it, after the
    /// exit it follows.
    pub fn spawn(&mut self, namespace: &str, extra_env: &[(&str, String)]) -> std::io::Result<()> {
        let first = !self.started;
        let log: File = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(first)
            .append(!first)
            .open(&self.log)?;
        self.started = true;
        let mut cmd = Command::new(&self.cfg.command);
        cmd.args(&self.cfg.args)
            .envs(&self.cfg.env)
            .envs(extra_env.iter().map(|(k, v)| (k, v)))
            .env(navone_ipc::bus::NAMESPACE_ENV, namespace)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        die_with_parent(&mut cmd);
        if let Some(priority) = self.cfg.realtime_priority {
            use std::os::unix::process::CommandExt;
            // SAFETY: set_fifo is one system call, async-signal-safe.
            unsafe { cmd.pre_exec(move || navone_runtime::realtime::set_fifo(priority)) };
        }
        let child = cmd.spawn()?;
        tracing::info!("{}: started (pid {})", self.cfg.name, child.id());
        self.child = Some(child);
        self.spawned_at = Instant::now();
        self.restart_at = None;
        self.was_ready = false;
        Ok(())
    }

    /// CPU time (user + system) the running process has used, s, from `/proc/PID/stat`.
    pub fn cpu_seconds(&self) -> Option<f64> {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.pid()?)).ok()?;
        // Fields after the parenthesised command name; utime and stime are the 14th and
        // 15th fields of the line.
        let rest = &stat[stat.rfind(')')? + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
        Some(ticks / hz)
    }

    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }

    pub fn running(&self) -> bool {
        self.child.is_some()
    }

    /// Checks whether the process exited; if it did, schedules a restart per the policy.
    pub fn poll(&mut self) -> Option<Exit> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        let (exit, backoff) = decide(&self.cfg, self.restarts, status);
        self.restart_at = backoff.map(|b| Instant::now() + b);
        Some(exit)
    }

    /// Sends SIGKILL (a hung node).
    pub fn kill(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
        }
    }

    /// SIGTERM, then SIGKILL after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        // SAFETY: plain kill(2) on a child we own and have not reaped.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        let until = Instant::now() + grace;
        loop {
            match child.try_wait() {
                Ok(Some(_)) => return,
                Ok(None) if Instant::now() < until => {
                    // Shutdown only: a short poll while the child finishes.
                    std::thread::sleep(Duration::from_millis(20));
                }
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return;
                }
            }
        }
    }
}

/// The restart policy: what an exit with `status` after `restarts` restarts means, and the
/// back-off before the restart (doubling with every restart).
pub fn decide(cfg: &NodeConfig, restarts: u32, status: ExitStatus) -> (Exit, Option<Duration>) {
    if status.code() == Some(navone_runtime::exit::CONFIG as i32) {
        return (Exit::Misconfigured(status), None);
    }
    let wanted = match cfg.restart {
        Restart::Never => false,
        Restart::OnFailure => !status.success(),
        Restart::Always => true,
    };
    if !wanted || restarts >= cfg.max_restarts {
        return (Exit::Final(status), None);
    }
    let backoff = cfg.backoff_s * 2f64.powi(restarts as i32);
    (
        Exit::WillRestart(status),
        Some(Duration::from_secs_f64(backoff)),
    )
}

/// Asks the kernel to send the child SIGTERM when the supervisor dies (the thread that
/// spawns it is the supervisor's main thread, which lives as long as the process); a child
/// whose parent already died between fork and exec exits at once.
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid is async-signal-safe.
    let parent = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the child between fork and exec and calls only prctl,
    // getppid and _exit, which are async-signal-safe.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(0);
            }
            Ok(())
        });
    }
}

/// The last non-empty lines of a node's log: what it said as it exited.
pub fn last_words(log: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let tail: Vec<&str> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .rev()
        .take(lines)
        .collect();
    tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    fn node(restart: Restart, max_restarts: u32) -> NodeConfig {
        NodeConfig {
            name: "planner".into(),
            command: "x".into(),
            args: vec![],
            env: Default::default(),
            restart,
            max_restarts,
            backoff_s: 0.5,
            ends_mission: false,
            realtime_priority: None,
            realtime_required: false,
        }
    }

    /// An exit status as `waitpid` reports it.
    fn code(c: i32) -> ExitStatus {
        ExitStatus::from_raw(c << 8)
    }

    fn killed(sig: i32) -> ExitStatus {
        ExitStatus::from_raw(sig)
    }

    #[test]
    fn a_mission_starts_its_node_log_afresh_and_a_restart_appends_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("planner.log");
        std::fs::write(&log, "the last run's lines\n").unwrap();
        let mut p = Proc::new(
            NodeConfig {
                command: "sh".into(),
                args: vec!["-c".into(), "echo started".into()],
                ..node(Restart::OnFailure, 3)
            },
            dir.path(),
        );
        let wait = |p: &mut Proc| p.child.take().unwrap().wait().unwrap();
        p.spawn("ns", &[]).unwrap();
        wait(&mut p);
        assert_eq!(std::fs::read_to_string(&log).unwrap(), "started\n");
        p.spawn("ns", &[]).unwrap();
        wait(&mut p);
        assert_eq!(std::fs::read_to_string(&log).unwrap(), "started\nstarted\n");
    }

    #[test]
    fn the_restart_policy_doubles_its_back_off_and_stops_at_the_limit() {
        let cfg = node(Restart::OnFailure, 3);
        let backoffs: Vec<Option<Duration>> =
            (0..4).map(|n| decide(&cfg, n, killed(9)).1).collect();
        assert_eq!(
            backoffs,
            [
                Some(Duration::from_millis(500)),
                Some(Duration::from_secs(1)),
                Some(Duration::from_secs(2)),
                None
            ]
        );
        assert!(matches!(decide(&cfg, 3, killed(9)).0, Exit::Final(_)));
        // A clean exit is not a failure.
        assert!(matches!(decide(&cfg, 0, code(0)).0, Exit::Final(_)));
        assert!(matches!(
            decide(&node(Restart::Always, 3), 0, code(0)).0,
            Exit::WillRestart(_)
        ));
        assert!(matches!(
            decide(&node(Restart::Never, 3), 0, killed(9)).0,
            Exit::Final(_)
        ));
    }

    #[test]
    fn a_configuration_exit_is_never_restarted() {
        let cfg = node(Restart::Always, 10);
        let (exit, backoff) = decide(&cfg, 0, code(navone_runtime::exit::CONFIG as i32));
        assert!(matches!(exit, Exit::Misconfigured(_)));
        assert_eq!(backoff, None);
    }
}
