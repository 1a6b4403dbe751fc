//! The one shape of every process of a loop, the supervisor's included: a [`NodeHarness`]
//! owns the process's iceoryx2 node, its heartbeat (published every [`HEARTBEAT_PERIOD`]
//! with its life-cycle state), the `WaitSet` (which returns on SIGINT / SIGTERM, so a node
//! ends cleanly and its ports are released on drop) and the policy for bad input. A node
//! makes its ports from [`NodeHarness::bus`], attaches what should wake it
//! ([`NodeHarness::wake_on`], [`NodeHarness::every`]) and hands [`NodeHarness::run`] a
//! closure that is called on every wake-up:
//!
//! ```ignore
//! let node = NodeHarness::new(NodeRole::CONTROLLER)?;
//! let plan_rx = node.bus().receiver(&node.names().plan())?;
//! let plan = node.wake_on(&plan_rx)?;
//! let tick = node.every(period)?;
//! node.run(|wake| {
//!     if wake.fired(&tick) { /* control step */ }
//!     Ok::<_, anyhow::Error>(())
//! })?;
//! ```
//!
//! Why a closure and not a task trait (as copper-rs's `CuTask`): the `WaitSet`'s guards
//! borrow the ports they wake on, while the handler changes its state; a task object that
//! owned both would borrow itself. Here the ports are the node's locals, shared by the guards
//! and the closure, and the state is the closure's alone. Everything the harness offers
//! takes `&self`, so the closure may call it too.
//!
//! The policy: an error the handler returns ends the loop and the node (a transport that
//! fails is not something a node can go on without); a bad message is not an error but
//! input: [`NodeHarness::take`] and [`NodeHarness::latest`] validate every sample
//! ([`Validate`]) and pass the bad ones to [`NodeHarness::reject`], which counts them per
//! channel (the counts travel in the heartbeat) and logs them at a limited rate, and the
//! node goes on.
//!
//! Supervision: every node but the supervisor follows the supervisor's heartbeat
//! ([`NodeHarness::supervision`]); the controller moves the robot only while it says
//! `ready`, and a node whose supervisor has been gone for [`ORPHAN_EXIT`] ends itself
//! (on a robot a node may have been started by another launcher, so it cannot rely on dying
//! with its parent). A supervisor that is only paused (SIGSTOP, Ctrl-Z) is not gone: the
//! nodes hold until it continues. Latest-value senders ([`NodeHarness::keep_latest`]) reach
//! late subscribers within a heartbeat period.

use super::bus::{Bus, IpcError, Latest, Names, Receiver, SliceReceiver};
use super::health::Health;
use super::messages::{now_ns, NodeState, NodeStatusMsg, RejectCount, Validate, MAX_CHANNEL_NAME};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSetAttachmentId, WaitSetGuard, WaitSetRunResult};
use std::cell::{Cell, RefCell};
use std::fmt::Display;
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a node says it is alive.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// A node (the supervisor included) whose heartbeat is missing this long counts as lost:
/// the robot holds still.
pub const HOLD_AFTER: Duration = Duration::from_millis(300);
/// A node whose supervisor has been lost this long ends itself.
pub const ORPHAN_EXIT: Duration = Duration::from_millis(1000);
/// A channel's rejections are logged at most this often (the first one at once).
const REJECT_LOG_PERIOD: Duration = Duration::from_secs(1);

/// A process of the loop the runtime knows: the name its heartbeat goes by and the binary
/// that runs it. A launch config that starts the binary under another name is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeRole {
    pub name: &'static str,
    pub binary: &'static str,
}

impl NodeRole {
    pub const MAPPER: Self = Self::new("mapper", "navone-mapper");
    pub const PLANNER: Self = Self::new("planner", "navone-planner");
    pub const CONTROLLER: Self = Self::new("controller", "navone-controller");
    pub const SIM: Self = Self::new("sim", "navone-sim");
    pub const SUPERVISOR: Self = Self::new("supervisor", "navone-supervisor");
    pub const GATEWAY: Self = Self::new("gateway", "navone-gateway");
    /// The ROS 2 bridge: a robot's drivers and ROS 2 tools on one side, the loop on the other.
    pub const ROS2: Self = Self::new("ros2", "navone-ros2");
    pub const ALL: [Self; 7] = [
        Self::MAPPER,
        Self::PLANNER,
        Self::CONTROLLER,
        Self::SIM,
        Self::SUPERVISOR,
        Self::GATEWAY,
        Self::ROS2,
    ];

    const fn new(name: &'static str, binary: &'static str) -> Self {
        Self { name, binary }
    }

    /// The role of a binary, by its file name (`{bin}/navone-planner` → planner).
    pub fn of_command(command: &str) -> Option<Self> {
        let file = command.rsplit('/').next()?;
        Self::ALL.into_iter().find(|r| r.binary == file)
    }
}

/// Something a node can wake on: a receiver's event listener.
pub trait Wakes {
    fn listener(&self) -> &Listener<ipc::Service>;
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Wakes for Receiver<T> {
    fn listener(&self) -> &Listener<ipc::Service> {
        Receiver::listener(self)
    }
}

impl<H: std::fmt::Debug + ZeroCopySend + 'static> Wakes for SliceReceiver<H> {
    fn listener(&self) -> &Listener<ipc::Service> {
        SliceReceiver::listener(self)
    }
}

/// A file descriptor of another event system (an epoll set, such as a DDS library's poll)
/// that a node wakes on when it becomes readable ([`NodeHarness::wake_on_fd`]). It does not
/// own the descriptor: the event system it belongs to must outlive it.
#[derive(Debug)]
pub struct ForeignFd(FileDescriptor);

impl ForeignFd {
    /// `None` when `fd` is not an open descriptor.
    pub fn new(fd: std::os::fd::RawFd) -> Option<Self> {
        FileDescriptor::non_owning_new(fd).map(Self)
    }
}

impl FileDescriptorBased for ForeignFd {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for ForeignFd {}

/// An attachment of the node's `WaitSet`: a port it wakes on or an interval.
pub struct Wakeup<'w, 'a>(WaitSetGuard<'w, 'a, ipc::Service>);

/// One wake-up, as the handler sees it.
pub struct Wake(WaitSetAttachmentId<ipc::Service>);

impl Wake {
    /// Whether this wake-up came from `w`.
    pub fn fired(&self, w: &Wakeup<'_, '_>) -> bool {
        self.0.has_event_from(&w.0)
    }
}

/// Why [`NodeHarness::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// SIGINT or SIGTERM.
    Signal,
    /// The handler called [`NodeHarness::stop`].
    Stopped,
    /// The supervisor, once seen, has been gone for [`ORPHAN_EXIT`].
    Orphaned,
}

/// What a node knows of its supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Supervision {
    /// No supervisor heartbeat seen yet (or this is the supervisor).
    Absent,
    /// The supervisor says the loop is whole and the mission runs.
    Ready,
    /// The supervisor is there but holds the robot (starting, a node down, stopping).
    Holding,
    /// The supervisor's heartbeat stopped.
    Lost,
}

struct Rejections {
    channel: String,
    count: u64,
    logged: Option<Instant>,
}

pub struct NodeHarness {
    role: NodeRole,
    names: Names,
    bus: Bus,
    heartbeat: super::bus::Sender<NodeStatusMsg>,
    seq: Cell<u64>,
    state: Cell<NodeState>,
    stop: Cell<bool>,
    dropped: Cell<u64>,
    rejections: RefCell<Vec<Rejections>>,
    latest: RefCell<Vec<Rc<dyn Latest>>>,
    workers: RefCell<Vec<Arc<Health>>>,
    /// The supervisor's heartbeat (not for the supervisor itself), and since when it has
    /// been lost.
    supervisor: Option<RefCell<HeartbeatWatch>>,
    orphaned_since: Cell<Option<Instant>>,
    // Declared last: dropped after nothing can wake on it any more.
    waitset: WaitSet<ipc::Service>,
}

fn waitset_err(what: &'static str, role: NodeRole, e: impl std::fmt::Debug) -> IpcError {
    IpcError::Service {
        what,
        service: role.name.to_string(),
        detail: format!("{e:?}"),
    }
}

impl NodeHarness {
    /// Joins the loop whose namespace `NAVONE_NAMESPACE` names, as `role`.
    pub fn new(role: NodeRole) -> Result<Self, IpcError> {
        Self::join(role, Names::from_env()?)
    }

    /// Joins the loop of `names` as `role`.
    pub fn join(role: NodeRole, names: Names) -> Result<Self, IpcError> {
        let bus = Bus::new(&format!("{}_{}", names.namespace(), role.name))?;
        let heartbeat = bus.sender(&names.heartbeat(role.name))?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| waitset_err("waitset", role, e))?;
        let supervisor = match role == NodeRole::SUPERVISOR {
            true => None,
            false => Some(RefCell::new(HeartbeatWatch::new(
                &bus,
                &names,
                NodeRole::SUPERVISOR.name,
            )?)),
        };
        let node = Self {
            role,
            names,
            bus,
            heartbeat,
            seq: Cell::new(0),
            state: Cell::new(NodeState::STARTING),
            stop: Cell::new(false),
            dropped: Cell::new(0),
            rejections: RefCell::new(Vec::new()),
            latest: RefCell::new(Vec::new()),
            workers: RefCell::new(Vec::new()),
            supervisor,
            orphaned_since: Cell::new(None),
            waitset,
        };
        node.beat();
        Ok(node)
    }

    pub fn role(&self) -> NodeRole {
        self.role
    }

    pub fn names(&self) -> &Names {
        &self.names
    }

    /// The node's attachment to the loop, to make its ports with.
    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    /// Publishes one heartbeat with the current state, the rejection counts and the
    /// workers' busy time.
    pub fn beat(&self) {
        self.seq.set(self.seq.get() + 1);
        let mut msg = match NodeStatusMsg::new(self.role.name, self.state.get(), self.seq.get()) {
            Ok(m) => m,
            Err(e) => return tracing::warn!("{}: {e}", self.role.name),
        };
        msg.dropped = self.dropped.get();
        let rejections = self.rejections.borrow();
        msg.rejected = rejections.iter().map(|r| r.count).sum();
        for (slot, r) in msg.rejected_by.iter_mut().zip(rejections.iter()) {
            *slot = RejectCount {
                count: r.count,
                channel: [0; MAX_CHANNEL_NAME],
            };
            let n = r.channel.len().min(MAX_CHANNEL_NAME);
            slot.channel[..n].copy_from_slice(&r.channel.as_bytes()[..n]);
        }
        msg.busy_since_ns = self
            .workers
            .borrow()
            .iter()
            .map(|h| h.busy_since_ns())
            .filter(|&t| t != 0)
            .min()
            .unwrap_or(0);
        if let Err(e) = self.heartbeat.send(msg) {
            tracing::warn!("{}: heartbeat not sent: {e}", self.role.name);
        }
    }

    /// Changes the life-cycle state and says so at once.
    pub fn set_state(&self, state: NodeState) {
        if state != self.state.get() {
            self.state.set(state);
            self.beat();
        }
    }

    pub fn state(&self) -> NodeState {
        self.state.get()
    }

    /// Wakes the node whenever `port` receives a sample.
    pub fn wake_on<'a>(&'a self, port: &'a impl Wakes) -> Result<Wakeup<'a, 'a>, IpcError> {
        self.waitset
            .attach_notification(port.listener())
            .map(Wakeup)
            .map_err(|e| waitset_err("waitset attachment", self.role, e))
    }

    /// Wakes the node when `fd` becomes readable. The handler must consume what made it
    /// readable (drain the other event system), or the node wakes again at once.
    pub fn wake_on_fd<'a>(&'a self, fd: &'a ForeignFd) -> Result<Wakeup<'a, 'a>, IpcError> {
        self.waitset
            .attach_notification(fd)
            .map(Wakeup)
            .map_err(|e| waitset_err("attach", self.role, e))
    }

    /// Wakes the node every `period`.
    pub fn every(&self, period: Duration) -> Result<Wakeup<'_, 'static>, IpcError> {
        self.waitset
            .attach_interval(period)
            .map(Wakeup)
            .map_err(|e| waitset_err("waitset interval", self.role, e))
    }

    /// Ends [`NodeHarness::run`] after the current wake-up.
    pub fn stop(&self) {
        self.stop.set(true);
    }

    /// Drops a bad message from `channel`: counts it, and logs `why` unless this channel's
    /// last one was logged within the last second.
    pub fn reject(&self, channel: &str, why: impl Display) {
        // The topic of a service name `navone/<namespace>/<topic>`.
        let channel = channel.splitn(3, '/').nth(2).unwrap_or(channel);
        let mut all = self.rejections.borrow_mut();
        let i = match all.iter().position(|r| r.channel == channel) {
            Some(i) => i,
            None => {
                all.push(Rejections {
                    channel: channel.to_string(),
                    count: 0,
                    logged: None,
                });
                all.len() - 1
            }
        };
        let r = &mut all[i];
        r.count += 1;
        if r.logged.is_none_or(|t| t.elapsed() >= REJECT_LOG_PERIOD) {
            r.logged = Some(Instant::now());
            tracing::warn!(
                "{}: dropped a message from {channel} ({} so far): {why}",
                self.role.name,
                r.count
            );
        }
    }

    /// Counts one input let go unprocessed because the node is behind (it travels in the
    /// heartbeat); how many so far.
    pub fn count_dropped(&self) -> u64 {
        self.dropped.set(self.dropped.get() + 1);
        self.dropped.get()
    }

    /// The message `decoded` holds, or `None` after rejecting it ([`NodeHarness::reject`]):
    /// how a node takes a message that may not decode.
    pub fn valid<T, E: Display>(&self, channel: &str, decoded: Result<T, E>) -> Option<T> {
        decoded.map_err(|e| self.reject(channel, e)).ok()
    }

    /// Messages rejected so far, over all channels.
    pub fn rejected(&self) -> u64 {
        self.rejections.borrow().iter().map(|r| r.count).sum()
    }

    /// Every valid sample `rx` received since the last call, oldest first; the invalid ones
    /// are rejected.
    pub fn take<T: Validate + std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        rx: &Receiver<T>,
        mut f: impl FnMut(&T),
    ) -> Result<(), IpcError> {
        let now = now_ns();
        rx.drain(|m| match m.validate(now) {
            Ok(()) => f(m),
            Err(e) => self.reject(rx.name(), e),
        })
    }

    /// The newest valid sample `rx` received since the last call.
    pub fn latest<T: Validate + std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        rx: &Receiver<T>,
    ) -> Result<Option<T>, IpcError> {
        let mut last = None;
        self.take(rx, |m| last = Some(*m))?;
        Ok(last)
    }

    /// Keeps `sender`'s last sample reaching subscribers that connect later.
    pub fn keep_latest<S: Latest + 'static>(&self, sender: S) -> Rc<S> {
        let s = Rc::new(sender);
        self.latest.borrow_mut().push(s.clone());
        s
    }

    pub(crate) fn watch_worker(&self, health: Arc<Health>) {
        self.workers.borrow_mut().push(health);
    }

    /// What the node knows of its supervisor now.
    pub fn supervision(&self) -> Supervision {
        let Some(watch) = &self.supervisor else {
            return Supervision::Absent;
        };
        let mut watch = watch.borrow_mut();
        if watch.poll().is_err() {
            return Supervision::Lost;
        }
        match watch.last() {
            None => Supervision::Absent,
            Some((age, m)) if age > HOLD_AFTER || m.state == NodeState::STOPPING => {
                Supervision::Lost
            }
            Some((_, m)) if m.state == NodeState::READY => Supervision::Ready,
            Some(_) => Supervision::Holding,
        }
    }

    /// Whether the supervisor's process is there but stopped (SIGSTOP, or Ctrl-Z in its
    /// terminal): the node holds until it continues instead of ending itself.
    fn supervisor_paused(&self) -> bool {
        let Some(watch) = &self.supervisor else {
            return false;
        };
        let pid = watch.borrow().last().map(|(_, m)| m.pid);
        pid.is_some_and(process_stopped)
    }

    /// On every heartbeat: the kept senders reach late subscribers, and a supervisor lost
    /// for [`ORPHAN_EXIT`] (gone, not paused) ends the loop.
    fn on_heartbeat(&self) -> bool {
        self.beat();
        for s in self.latest.borrow().iter() {
            s.update_connections();
        }
        if self.supervision() != Supervision::Lost || self.supervisor_paused() {
            self.orphaned_since.set(None);
            return false;
        }
        let since = self.orphaned_since.get().unwrap_or_else(Instant::now);
        self.orphaned_since.set(Some(since));
        since.elapsed() >= ORPHAN_EXIT
    }

    /// The event loop: beats on the heartbeat interval and calls `handler` on every wake-up
    /// until SIGINT / SIGTERM, [`NodeHarness::stop`], or the handler's first error, which is
    /// returned.
    pub fn run<E: From<IpcError>>(
        &self,
        mut handler: impl FnMut(&Wake) -> Result<(), E>,
    ) -> Result<Ended, E> {
        let heartbeat = self.every(HEARTBEAT_PERIOD)?;
        let mut failure = None;
        let mut orphaned = false;
        let run = loop {
            let run = self.waitset.wait_and_process(|id| {
                let wake = Wake(id);
                if wake.fired(&heartbeat) && self.on_heartbeat() {
                    orphaned = true;
                    return CallbackProgression::Stop;
                }
                if let Err(e) = handler(&wake) {
                    failure = Some(e);
                }
                if failure.is_some() || self.stop.get() {
                    CallbackProgression::Stop
                } else {
                    CallbackProgression::Continue
                }
            });
            // EINTR without a termination request: the process was stopped and continued
            // (SIGSTOP or Ctrl-Z, then SIGCONT). Wait again; a SIGINT or SIGTERM shows as a
            // termination request on the next call.
            let interrupted = matches!(run, Ok(WaitSetRunResult::Interrupt));
            let over = failure.is_some() || orphaned || self.stop.get();
            if !interrupted || over {
                break run;
            }
            tracing::debug!(
                "{}: the wait was interrupted; waiting again",
                self.role.name
            );
        };
        if let Some(e) = failure {
            return Err(e);
        }
        if orphaned {
            tracing::warn!(
                "{}: the supervisor's heartbeat is gone; stopping",
                self.role.name
            );
            return Ok(Ended::Orphaned);
        }
        match run {
            Ok(WaitSetRunResult::TerminationRequest) => Ok(Ended::Signal),
            Ok(_) => Ok(Ended::Stopped),
            Err(e) => Err(E::from(waitset_err("event loop", self.role, e))),
        }
    }
}

impl Drop for NodeHarness {
    fn drop(&mut self) {
        self.set_state(NodeState::STOPPING);
    }
}

/// Whether process `pid` exists and is stopped (`T`, or `t` under a tracer).
fn process_stopped(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        let state = stat
            .rsplit(')')
            .next()
            .and_then(|r| r.split_whitespace().next());
        matches!(state, Some("T" | "t"))
    })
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

    /// Takes in the beats received since the last call (a beat that does not validate is
    /// ignored) and returns the newest, if one came.
    pub fn poll(&mut self) -> Result<Option<NodeStatusMsg>, IpcError> {
        let now = now_ns();
        let mut newest = None;
        self.rx.drain(|m| {
            if m.validate(now).is_ok() {
                newest = Some(*m);
            }
        })?;
        if let Some(msg) = newest {
            self.last = Some((Instant::now(), msg));
        }
        Ok(newest)
    }

    /// Whether a beat with state `READY` came within `timeout`.
    pub fn ready(&self, timeout: Duration) -> bool {
        matches!(self.last, Some((t, m)) if m.state == NodeState::READY && t.elapsed() <= timeout)
    }

    /// The newest beat and its age.
    pub fn last(&self) -> Option<(Duration, NodeStatusMsg)> {
        self.last.map(|(t, m)| (t.elapsed(), m))
    }

    /// Forgets what was seen (after the node was restarted).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_found_by_the_binary_a_command_names() {
        assert_eq!(
            NodeRole::of_command("{bin}/navone-planner"),
            Some(NodeRole::PLANNER)
        );
        assert_eq!(NodeRole::of_command("navone-sim"), Some(NodeRole::SIM));
        assert_eq!(NodeRole::of_command("/usr/bin/my-driver"), None);
    }
}
