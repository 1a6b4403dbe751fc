//! The one place that names every iceoryx2 service and sets its limits. Every channel lives
//! under a namespace (`navone/<namespace>/…`), so two robots or two test runs on one machine
//! never see each other's data. Each publish-subscribe service has an event service of the
//! same name: a [`Sender`] notifies after every sample, so a [`Receiver`]'s listener can be
//! attached to a `WaitSet` and a node wakes only when data arrives.

use super::messages::{
    ControllerStatusMsg, FrameHeader, InstructionMsg, MapHeader, MissionStatusMsg, NodeStatusMsg,
    PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use navone_rgbd::FrameView;
use navone_runtime::map::TopDownMap;
use std::fmt::Debug;
use std::marker::PhantomData;
use thiserror::Error;

/// Environment variable that carries the namespace from the supervisor to its nodes.
pub const NAMESPACE_ENV: &str = "NAVONE_NAMESPACE";
/// Environment variable in which the supervisor hands a restarted node the robot's last
/// pose, `x,y,z,qx,qy,qz,qw` (the simulated robot resumes there instead of at its start).
pub const RESUME_POSE_ENV: &str = "NAVONE_RESUME_POSE";
/// The namespace when none is given.
pub const DEFAULT_NAMESPACE: &str = "default";

/// Nodes (processes) one service admits: every node of a loop plus restarts not cleaned yet.
const MAX_NODES: usize = 32;
/// Publishers per service: one live, others dead and waiting for cleanup.
const MAX_PUBLISHERS: usize = 4;
const MAX_SUBSCRIBERS: usize = 16;

#[derive(Debug, Error)]
pub enum IpcError {
    #[error("namespace {0:?}: expected 1–40 characters of [A-Za-z0-9_-]")]
    BadNamespace(String),
    #[error("iceoryx2 {what} for service {service:?}: {detail}")]
    Service {
        what: &'static str,
        service: String,
        detail: String,
    },
}

fn err(what: &'static str, service: &str, e: impl Debug) -> IpcError {
    IpcError::Service {
        what,
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    name.try_into().map_err(|e| err("service name", name, e))
}

/// A typed channel: the service's name and its queue settings.
#[derive(Debug, Clone)]
pub struct Channel<T> {
    pub name: String,
    /// Samples a late subscriber gets on connecting.
    pub history: usize,
    /// Samples a subscriber holds; older ones are overwritten (latest-value semantics at 1).
    pub buffer: usize,
    _t: PhantomData<T>,
}

impl<T> Channel<T> {
    fn new(name: String, history: usize, buffer: usize) -> Self {
        Self {
            name,
            history,
            buffer,
            _t: PhantomData,
        }
    }
}

/// Every service of one loop, under its namespace.
#[derive(Debug, Clone)]
pub struct Names {
    namespace: String,
}

impl Names {
    pub fn new(namespace: &str) -> Result<Self, IpcError> {
        let ok = !namespace.is_empty()
            && namespace.len() <= 40
            && namespace
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(IpcError::BadNamespace(namespace.to_string()));
        }
        Ok(Self {
            namespace: namespace.to_string(),
        })
    }

    /// The namespace from `NAVONE_NAMESPACE`, else [`DEFAULT_NAMESPACE`].
    pub fn from_env() -> Result<Self, IpcError> {
        Self::new(&std::env::var(NAMESPACE_ENV).unwrap_or_else(|_| DEFAULT_NAMESPACE.into()))
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    fn name(&self, topic: &str) -> String {
        format!("navone/{}/{}", self.namespace, topic)
    }

    /// The robot's pose (latest value).
    pub fn pose(&self) -> Channel<PoseMsg> {
        Channel::new(self.name("pose"), 1, 1)
    }
    /// Plans from the planner (the latest one is what counts; a late controller gets it).
    pub fn plan(&self) -> Channel<PlanMsg> {
        Channel::new(self.name("plan"), 1, 2)
    }
    pub fn velocity(&self) -> Channel<VelocityMsg> {
        Channel::new(self.name("cmd_vel"), 1, 1)
    }
    pub fn controller_status(&self) -> Channel<ControllerStatusMsg> {
        Channel::new(self.name("controller_status"), 1, 4)
    }
    pub fn instruction(&self) -> Channel<InstructionMsg> {
        Channel::new(self.name("instruction"), 1, 4)
    }
    /// The supervisor's mission (latest value).
    pub fn mission(&self) -> Channel<MissionStatusMsg> {
        Channel::new(self.name("mission"), 1, 4)
    }
    pub fn replan(&self) -> Channel<ReplanMsg> {
        Channel::new(self.name("replan"), 0, 8)
    }
    /// A node's heartbeat, one service per node.
    pub fn heartbeat(&self, node: &str) -> Channel<NodeStatusMsg> {
        Channel::new(self.name(&format!("heartbeat/{node}")), 1, 1)
    }
    /// Top-down maps (latest value; a late subscriber gets the current map).
    pub fn map(&self) -> Channel<MapHeader> {
        Channel::new(self.name("map"), 1, 1)
    }
    /// Posed camera frames (no history; a slow mapper drops the oldest of 4 queued).
    pub fn camera(&self) -> Channel<FrameHeader> {
        Channel::new(self.name("camera"), 0, 4)
    }
}

/// iceoryx2's configuration: the first file found where iceoryx2 looks for one, else its
/// defaults. The lookup runs once, with iceoryx2's own log held to errors, so that the notice
/// that the defaults are used ("No config file was loaded") is not a warning at the top of
/// every node's log: running on the defaults is this project's normal case. (The cost: a
/// config file that exists but does not parse is also not reported; iceoryx2's defaults are
/// used then too.)
fn iceoryx2_config() -> &'static Config {
    static LOOKED_UP: std::sync::Once = std::sync::Once::new();
    LOOKED_UP.call_once(|| {
        set_log_level(LogLevel::Error);
        let _ = Config::global_config();
        set_log_level_from_env_or_default();
    });
    Config::global_config()
}

/// A process's attachment to the bus: one iceoryx2 node.
pub struct Bus {
    node: Node<ipc::Service>,
}

impl Bus {
    /// Creates the iceoryx2 node `name` (shown by `iox2 node list`).
    pub fn new(name: &str) -> Result<Self, IpcError> {
        let node_name = NodeName::new(name).map_err(|e| err("node name", name, e))?;
        let node = NodeBuilder::new()
            .config(iceoryx2_config())
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| err("node", name, e))?;
        Ok(Self { node })
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        self.node
            .service_builder(&service_name(name)?)
            .event()
            .max_nodes(MAX_NODES)
            .max_notifiers(MAX_SUBSCRIBERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .open_or_create()
            .map_err(|e| err("event service", name, e))
    }

    fn notifier(&self, name: &str) -> Result<Notifier<ipc::Service>, IpcError> {
        self.event(name)?
            .notifier_builder()
            .create()
            .map_err(|e| err("notifier", name, e))
    }

    fn listener(&self, name: &str) -> Result<Listener<ipc::Service>, IpcError> {
        self.event(name)?
            .listener_builder()
            .create()
            .map_err(|e| err("listener", name, e))
    }

    fn pubsub<T: Debug + ZeroCopySend + 'static>(
        &self,
        ch: &Channel<T>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        IpcError,
    > {
        self.node
            .service_builder(&service_name(&ch.name)?)
            .publish_subscribe::<T>()
            .history_size(ch.history)
            .subscriber_max_buffer_size(ch.buffer)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err("publish-subscribe service", &ch.name, e))
    }

    pub fn sender<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        ch: &Channel<T>,
    ) -> Result<Sender<T>, IpcError> {
        let publisher = self
            .pubsub(ch)?
            .publisher_builder()
            .create()
            .map_err(|e| err("publisher", &ch.name, e))?;
        let notifier = self.notifier(&ch.name)?;
        Ok(Sender {
            publisher,
            notifier,
            name: ch.name.clone(),
        })
    }

    pub fn receiver<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        ch: &Channel<T>,
    ) -> Result<Receiver<T>, IpcError> {
        let subscriber = self
            .pubsub(ch)?
            .subscriber_builder()
            .create()
            .map_err(|e| err("subscriber", &ch.name, e))?;
        let listener = self.listener(&ch.name)?;
        Ok(Receiver {
            subscriber,
            listener,
            name: ch.name.clone(),
        })
    }

    fn slice_service<H: Debug + ZeroCopySend + 'static>(
        &self,
        ch: &Channel<H>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], H>,
        IpcError,
    > {
        self.node
            .service_builder(&service_name(&ch.name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<H>()
            .history_size(ch.history)
            .subscriber_max_buffer_size(ch.buffer)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| err("slice service", &ch.name, e))
    }

    /// A publisher of `[u8]` payloads with a user header, whose samples start at
    /// `max_bytes` (the largest configured map or frame) and grow by powers of two if a
    /// larger one comes.
    fn slice_sender<H: Debug + ZeroCopySend + 'static>(
        &self,
        ch: &Channel<H>,
        max_bytes: usize,
    ) -> Result<SliceSender<H>, IpcError> {
        let publisher = self
            .slice_service(ch)?
            .publisher_builder()
            .initial_max_slice_len(max_bytes)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| err("slice publisher", &ch.name, e))?;
        let notifier = self.notifier(&ch.name)?;
        Ok(SliceSender {
            publisher,
            notifier,
            name: ch.name.clone(),
        })
    }

    fn slice_receiver<H: Debug + ZeroCopySend + 'static>(
        &self,
        ch: &Channel<H>,
    ) -> Result<SliceReceiver<H>, IpcError> {
        let subscriber = self
            .slice_service(ch)?
            .subscriber_builder()
            .create()
            .map_err(|e| err("slice subscriber", &ch.name, e))?;
        let listener = self.listener(&ch.name)?;
        Ok(SliceReceiver {
            subscriber,
            listener,
            name: ch.name.clone(),
        })
    }

    /// A map publisher sized for maps of up to `max_bytes` ([`map_payload_len`]).
    ///
    /// [`map_payload_len`]: super::messages::map_payload_len
    pub fn map_sender(
        &self,
        ch: &Channel<MapHeader>,
        max_bytes: usize,
    ) -> Result<MapSender, IpcError> {
        self.slice_sender(ch, max_bytes)
    }

    pub fn map_receiver(&self, ch: &Channel<MapHeader>) -> Result<MapReceiver, IpcError> {
        self.slice_receiver(ch)
    }

    /// A camera-frame publisher sized for frames of up to `max_bytes`
    /// ([`frame_payload_len`]).
    ///
    /// [`frame_payload_len`]: super::messages::frame_payload_len
    pub fn frame_sender(
        &self,
        ch: &Channel<FrameHeader>,
        max_bytes: usize,
    ) -> Result<FrameSender, IpcError> {
        self.slice_sender(ch, max_bytes)
    }

    pub fn frame_receiver(&self, ch: &Channel<FrameHeader>) -> Result<FrameReceiver, IpcError> {
        self.slice_receiver(ch)
    }
}

/// A publisher whose last sample must reach subscribers that connect later (a restarted
/// node, a viewer attached mid-run): iceoryx2 hands them its history only when the publisher
/// updates its connections, which the harness does on every heartbeat for the senders it
/// keeps ([`crate::NodeHarness::keep_latest`]).
pub trait Latest {
    fn update_connections(&self);
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Latest for Sender<T> {
    fn update_connections(&self) {
        Sender::update_connections(self)
    }
}

impl<H: Debug + ZeroCopySend + Default + 'static> Latest for SliceSender<H> {
    fn update_connections(&self) {
        SliceSender::update_connections(self)
    }
}

/// Publishes `T` and wakes the receivers.
pub struct Sender<T: Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    name: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Writes `value` straight into shared memory and notifies.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        self.publish(value)?;
        self.notify()
    }

    /// Writes `value` into shared memory without waking anyone: receivers see it on their
    /// next wake-up, or at once after [`Sender::notify`] (several samples, one wake-up).
    pub fn publish(&self, value: T) -> Result<(), IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan", &self.name, e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err("send", &self.name, e))?;
        Ok(())
    }

    /// Wakes every receiver's listener.
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map_err(|e| err("notify", &self.name, e))?;
        Ok(())
    }

    /// Delivers history to subscribers that connected since the last send.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }
}

/// Receives `T`; attach [`Receiver::listener`] to a `WaitSet` to wake on data.
pub struct Receiver<T: Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    name: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// The channel's service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Consumes the pending wake-ups (so the `WaitSet` does not fire again) and calls `f` on
    /// every sample received since the last call, oldest first.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<(), IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| err("listener wait", &self.name, e))?;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| err("receive", &self.name, e))?
        {
            f(sample.payload());
        }
        Ok(())
    }

    /// The newest sample since the last call, if any.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        self.drain(|v| last = Some(*v))?;
        Ok(last)
    }
}

/// Publishes `[u8]` payloads with a user header `H` (maps, camera frames).
pub struct SliceSender<H: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, [u8], H>,
    notifier: Notifier<ipc::Service>,
    name: String,
}

pub type MapSender = SliceSender<MapHeader>;
pub type FrameSender = SliceSender<FrameHeader>;

impl<H: Debug + ZeroCopySend + Default + 'static> SliceSender<H> {
    /// Loans a `len`-byte sample, lets `fill` write every byte of it in place (no
    /// intermediate copy), sends it with `header` and notifies.
    pub fn send_with(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<(), IpcError> {
        self.publish_with(header, len, fill)?;
        self.notify()
    }

    /// [`SliceSender::send_with`] without the wake-up ([`SliceSender::notify`]).
    pub fn publish_with(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| err("loan", &self.name, e))?;
        *sample.user_header_mut() = header;
        let payload = sample.payload_mut();
        // SAFETY: `u8` has no invalid bit patterns; zeroing first means every byte is
        // initialised whatever `fill` writes.
        let bytes: &mut [u8] = unsafe {
            std::ptr::write_bytes(payload.as_mut_ptr(), 0, payload.len());
            std::slice::from_raw_parts_mut(payload.as_mut_ptr().cast(), payload.len())
        };
        fill(bytes);
        // SAFETY: every byte was initialised above.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| err("send", &self.name, e))?;
        Ok(())
    }

    /// Wakes every receiver's listener.
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map_err(|e| err("notify", &self.name, e))?;
        Ok(())
    }

    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }
}

impl SliceSender<MapHeader> {
    /// Writes `map` into a loaned sample and notifies.
    pub fn send(&self, map: &TopDownMap, seq: u64) -> Result<(), IpcError> {
        self.send_stamped(map, seq, super::messages::now_ns())
    }

    /// [`MapSender::send`] with the header's stamp given.
    pub fn send_stamped(&self, map: &TopDownMap, seq: u64, stamp_ns: u64) -> Result<(), IpcError> {
        let mut header = MapHeader::new(&map.meta, seq);
        header.stamp_ns = stamp_ns;
        let len = header
            .payload_len()
            .ok_or_else(|| err("map size", &self.name, (map.width(), map.height())))?;
        self.send_with(header, len, |bytes| {
            super::messages::write_map_payload(map, bytes)
        })
    }
}

impl SliceSender<FrameHeader> {
    /// Writes a camera frame into a loaned sample and notifies.
    pub fn send_frame(&self, frame: &FrameView, seq: u64) -> Result<(), IpcError> {
        let header = FrameHeader::new(frame, seq);
        let len = header
            .payload_len()
            .ok_or_else(|| err("frame size", &self.name, (header.width, header.height)))?;
        self.send_with(header, len, |bytes| {
            super::messages::write_frame_payload(frame, bytes)
        })
    }
}

/// Receives `[u8]` payloads with a user header `H`.
pub struct SliceReceiver<H: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<ipc::Service, [u8], H>,
    listener: Listener<ipc::Service>,
    name: String,
}

pub type MapReceiver = SliceReceiver<MapHeader>;
pub type FrameReceiver = SliceReceiver<FrameHeader>;

impl<H: Debug + ZeroCopySend + 'static> SliceReceiver<H> {
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// The channel's service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Consumes the pending wake-ups and hands over every sample received since, oldest
    /// first.
    fn receive_each(
        &self,
        mut each: impl FnMut(iceoryx2::sample::Sample<ipc::Service, [u8], H>),
    ) -> Result<(), IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| err("listener wait", &self.name, e))?;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| err("receive", &self.name, e))?
        {
            each(sample);
        }
        Ok(())
    }

    /// Calls `f` on every sample received since the last call, oldest first, in shared
    /// memory (no copy).
    pub fn for_each(&self, mut f: impl FnMut(&H, &[u8])) -> Result<usize, IpcError> {
        let mut n = 0;
        self.receive_each(|s| {
            f(s.user_header(), s.payload());
            n += 1;
        })?;
        Ok(n)
    }

    /// Calls `f` on the newest sample since the last call, in shared memory (no copy).
    pub fn peek_latest<R>(&self, f: impl FnOnce(&H, &[u8]) -> R) -> Result<Option<R>, IpcError> {
        let mut newest = None;
        self.receive_each(|s| newest = Some(s))?;
        Ok(newest.map(|s| f(s.user_header(), s.payload())))
    }
}

impl SliceReceiver<MapHeader> {
    /// The newest map since the last call, decoded and validated, with its sequence
    /// number; a map that does not decode is returned as its error, for the node to reject.
    #[allow(clippy::type_complexity)]
    pub fn latest(
        &self,
    ) -> Result<Option<Result<(TopDownMap, u64), super::messages::MessageError>>, IpcError> {
        self.peek_latest(|h, p| super::messages::read_map_payload(h, p).map(|m| (m, h.seq)))
    }
}

/// Removes the shared-memory resources of every dead iceoryx2 node on this machine (a process
/// killed with SIGKILL leaves them behind); returns how many nodes were cleaned.
pub fn remove_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(iceoryx2_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_are_checked_and_separate_the_names() {
        assert!(Names::new("").is_err());
        assert!(Names::new("a/b").is_err());
        let a = Names::new("robot_a").unwrap();
        let b = Names::new("robot_b").unwrap();
        assert_ne!(a.pose().name, b.pose().name);
        assert_eq!(a.pose().name, "navone/robot_a/pose");
    }

    #[test]
    fn a_sample_reaches_the_receiver_and_wakes_its_listener() {
        let names = Names::new(&format!("unit_{}", std::process::id())).unwrap();
        let bus = Bus::new("unit_test").unwrap();
        let ch = names.velocity();
        let rx = bus.receiver(&ch).unwrap();
        let tx = bus.sender(&ch).unwrap();
        tx.send(VelocityMsg {
            stamp_ns: 1,
            seq: 1,
            v: 0.5,
            w: -0.1,
            deadline_ns: 2,
        })
        .unwrap();
        let woke = rx
            .listener()
            .timed_wait(|_| {}, std::time::Duration::from_secs(1))
            .unwrap();
        assert!(woke > 0, "listener was not notified");
        let got = rx.latest().unwrap().expect("sample");
        assert_eq!((got.v, got.w), (0.5, -0.1));
        assert!(rx.latest().unwrap().is_none(), "a sample is delivered once");
    }
}
