//! Inter-process communication: message layouts and their checks, the named iceoryx2
//! channels of one loop, the node harness every node process runs in and its workers.
//! The only NavOne crate that names iceoryx2; it must not depend on a node or the supervisor.

pub mod bus;
mod health;
pub mod messages;
pub mod node;
pub mod worker;

/// What a message type is to iceoryx2: plain data whose type name the receiver checks
/// (the gateway's wire carries it too).
pub use iceoryx2::prelude::ZeroCopySend;

/// The listener a channel's sender notifies, for a node's own wait set.
pub type Listener = iceoryx2::port::listener::Listener<iceoryx2::prelude::ipc::Service>;

pub use bus::{
    Bus, Channel, FrameReceiver, FrameSender, IpcError, Latest, MapReceiver, MapSender, Names,
    Receiver, Sender, SliceReceiver, SliceSender,
};
pub use health::WorkerState;
pub use node::{
    Ended, ForeignFd, HeartbeatWatch, NodeHarness, NodeRole, Supervision, Wake, Wakes, Wakeup,
    HEARTBEAT_PERIOD, HOLD_AFTER, ORPHAN_EXIT,
};
pub use worker::{spawn_worker, Next, Offer, Queue, Worker, WorkerContext};
