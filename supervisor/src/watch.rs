//! A loop seen from outside, as a test or the chaos bench sees it: every velocity command
//! with when it came and the nodes' heartbeats (their pids), read by a thread of its own (an
//! iceoryx2 node stays on the thread that made it), and when the robot was held still by
//! those commands.

use navone_ipc::messages::{NodeState, VelocityMsg};
use navone_ipc::{Bus, HeartbeatWatch, IpcError, Names};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Time from `since` until the robot was held still by the commands the watch saw: a
/// robot follows the newest command until its deadline, so it is still from the first
/// moment the newest command is zero or has expired.
pub fn held_after(commands: &[(Instant, VelocityMsg)], since: Instant) -> Duration {
    let still_from = |at: Instant, m: &VelocityMsg| -> Instant {
        if m.v == 0.0 && m.w == 0.0 {
            return at;
        }
        at + Duration::from_nanos(m.deadline_ns.saturating_sub(m.stamp_ns))
    };
    let mut current = commands.iter().rev().find(|(t, _)| *t < since).copied();
    for &(t, m) in commands.iter().filter(|(t, _)| *t >= since) {
        if let Some((at, c)) = current {
            let still = still_from(at, &c).max(since);
            if still <= t {
                return still.duration_since(since);
            }
        }
        current = Some((t, m));
    }
    current.map_or(Duration::ZERO, |(at, c)| {
        still_from(at, &c).max(since).duration_since(since)
    })
}

/// A view of a loop from outside: node heartbeats, and every velocity command with when it
/// came, read by a thread of its own (an iceoryx2 node stays on the thread that made it).
pub struct Watch {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// The commands and heartbeats a watch collects.
#[derive(Default)]
struct Seen {
    commands: Vec<(Instant, VelocityMsg)>,
    pids: BTreeMap<String, (u32, NodeState)>,
}

impl Watch {
    /// Starts watching `namespace`'s commands and the heartbeats of `nodes`.
    pub fn start(namespace: &str, nodes: &[&str]) -> Result<Self, IpcError> {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let names = Names::new(namespace)?;
        let nodes: Vec<String> = nodes.iter().map(|s| s.to_string()).collect();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (shared, halt) = (seen.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let setup = || -> Result<_, IpcError> {
                let bus = Bus::new(&format!("{}_watch", names.namespace()))?;
                let cmd = bus.receiver(&names.velocity())?;
                let beats = nodes
                    .iter()
                    .map(|n| Ok((n.clone(), HeartbeatWatch::new(&bus, &names, n)?)))
                    .collect::<Result<Vec<_>, IpcError>>()?;
                Ok((bus, cmd, beats))
            };
            let (_bus, cmd, mut beats) = match setup() {
                Ok(v) => {
                    let _ = ready_tx.send(Ok(()));
                    v
                }
                Err(e) => return drop(ready_tx.send(Err(e))),
            };
            // An observer, not a control loop: it polls every 5 ms.
            while !halt.load(Ordering::Relaxed) {
                let mut seen = lock(&shared);
                let _ = cmd.drain(|m| seen.commands.push((Instant::now(), *m)));
                for (name, w) in &mut beats {
                    let _ = w.poll();
                    if let Some((_, beat)) = w.last() {
                        seen.pids.insert(name.clone(), (beat.pid, beat.state));
                    }
                }
                drop(seen);
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        ready_rx.recv().unwrap_or(Ok(()))?;
        Ok(Self {
            seen,
            stop,
            thread: Some(thread),
        })
    }

    /// The velocity commands so far.
    pub fn commands(&self) -> Vec<(Instant, VelocityMsg)> {
        lock(&self.seen).commands.clone()
    }

    /// The pid of `node`'s process, waiting for its heartbeat up to `timeout`.
    pub fn pid(&self, node: &str, timeout: Duration) -> Option<u32> {
        let until = Instant::now() + timeout;
        loop {
            if let Some((pid, _)) = lock(&self.seen).pids.get(node) {
                return Some(*pid);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until the robot has been told to move for `moving`; `false` after `timeout`.
    pub fn wait_moving(&self, moving: Duration, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        loop {
            let first = lock(&self.seen)
                .commands
                .iter()
                .find(|(_, m)| m.v > 0.05)
                .map(|(t, _)| *t);
            if first.is_some_and(|t| t.elapsed() >= moving) {
                return true;
            }
            if Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn lock(seen: &Mutex<Seen>) -> std::sync::MutexGuard<'_, Seen> {
    seen.lock().unwrap_or_else(|e| e.into_inner())
}

impl Drop for Watch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
