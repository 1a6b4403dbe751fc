//! Inter-process communication over iceoryx2: the message layouts, the named channels of one
//! loop, the harness every node process runs in and the workers that take heavy work off its
//! event loop.

pub mod bus;
pub mod messages;
pub mod node;
pub mod worker;

/// The iceoryx2 crate, so that node binaries use the same version as the runtime.
pub use iceoryx2;

pub use bus::{
    Bus, Channel, FrameReceiver, FrameSender, IpcError, Latest, MapReceiver, MapSender, Names,
    Receiver, Sender, SliceReceiver, SliceSender,
};
pub use node::{
    Ended, ForeignFd, HeartbeatWatch, NodeHarness, NodeRole, Supervision, Wake, Wakes, Wakeup,
    HEARTBEAT_PERIOD, HOLD_AFTER, ORPHAN_EXIT,
};
pub use worker::{spawn_worker, Next, Offer, Queue, Worker, WorkerContext, WorkerState};
