//! The harness every node process runs in: its iceoryx2 node, its heartbeat (published at
//! [`HEARTBEAT_PERIOD`] from the node's `WaitSet` interval, with its life-cycle state) and a
//! watch over other nodes' heartbeats. The `WaitSet` returns on SIGINT / SIGTERM, so a node's
//! event loop ends cleanly and its ports are released on drop.

use super::bus::{Bus, IpcError, Names, Receiver, Sender};
use super::messages::{node_state, NodeStatusMsg};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// How often a node says it is alive.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

pub struct NodeHarness {
    pub names: Names,
    pub bus: Bus,
    name: String,
    heartbeat: Sender<NodeStatusMsg>,
    seq: u64,
    state: u32,
}

impl NodeHarness {
    /// Joins the loop whose namespace `NAVONE_NAMESPACE` names, as node `name`.
    pub fn new(name: &str) -> Result<Self, IpcError> {
        let names = Names::from_env()?;
        let bus = Bus::new(&format!("{}_{}", names.namespace(), name))?;
        let heartbeat = bus.sender(&names.heartbeat(name))?;
        let mut h = Self {
            names,
            bus,
            name: name.to_string(),
            heartbeat,
            seq: 0,
            state: node_state::STARTING,
        };
        h.beat();
        Ok(h)
    }

    /// Publishes one heartbeat with the current state.
    pub fn beat(&mut self) {
        self.seq += 1;
        if let Ok(msg) = NodeStatusMsg::new(&self.name, self.state, self.seq) {
            if let Err(e) = self.heartbeat.send(msg) {
                tracing::warn!("{}: heartbeat not sent: {e}", self.name);
            }
        }
    }

    /// Changes the life-cycle state and says so at once.
    pub fn set_state(&mut self, state: u32) {
        if state != self.state {
            self.state = state;
            self.beat();
        }
    }

    /// A `WaitSet` that ends its loop on SIGINT / SIGTERM.
    pub fn waitset(&self) -> Result<WaitSet<ipc::Service>, IpcError> {
        WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::Service {
                what: "waitset",
                service: self.name.clone(),
                detail: format!("{e:?}"),
            })
    }
}

impl Drop for NodeHarness {
    fn drop(&mut self) {
        self.set_state(node_state::STOPPING);
    }
}

/// Follows one node's heartbeat: alive while beats keep coming within a timeout.
pub struct HeartbeatWatch {
    rx: Receiver<NodeStatusMsg>,
    last: Option<(Instant, NodeStatusMsg)>,
}

impl HeartbeatWatch {
    pub fn new(bus: &Bus, names: &Names, node: &str) -> Result<Self, IpcError> {
        Ok(Self {
            rx: bus.receiver(&names.heartbeat(node))?,
            last: None,
        })
    }

    /// Takes in the beats received since the last call.
    pub fn poll(&mut self) -> Result<(), IpcError> {
        if let Some(msg) = self.rx.latest()? {
            self.last = Some((Instant::now(), msg));
        }
        Ok(())
    }

    /// Whether a beat with state `READY` came within `timeout`.
    pub fn ready(&self, timeout: Duration) -> bool {
        matches!(self.last, Some((t, m)) if m.state == node_state::READY && t.elapsed() <= timeout)
    }

    /// The newest beat, its age and the pid it came from.
    pub fn last(&self) -> Option<(Duration, NodeStatusMsg)> {
        self.last.map(|(t, m)| (t.elapsed(), m))
    }

    /// Forgets what was seen (after the node was restarted).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Runs a node's event loop: `f` on every wake-up until SIGINT / SIGTERM; the first error
/// `f` returns stops the loop and is returned.
pub fn run_event_loop<E: From<IpcError>>(
    waitset: &WaitSet<ipc::Service>,
    mut f: impl FnMut(WaitSetAttachmentId<ipc::Service>) -> Result<(), E>,
) -> Result<(), E> {
    let mut failure = None;
    let run = waitset.wait_and_process(|id| match f(id) {
        Ok(()) => CallbackProgression::Continue,
        Err(e) => {
            failure = Some(e);
            CallbackProgression::Stop
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    run.map(|_| ()).map_err(|e| {
        E::from(IpcError::Service {
            what: "event loop",
            service: String::new(),
            detail: format!("{e:?}"),
        })
    })
}
