//! Inter-process communication over iceoryx2: the message layouts, the named channels of one
//! loop and the harness every node process runs in.

pub mod bus;
pub mod messages;
pub mod node;

/// The iceoryx2 crate, so that node binaries use the same version as the runtime.
pub use iceoryx2;

pub use bus::{
    Bus, Channel, FrameReceiver, FrameSender, IpcError, MapReceiver, MapSender, Names, Receiver,
    Sender, SliceReceiver, SliceSender,
};
pub use node::{HeartbeatWatch, NodeHarness, HEARTBEAT_PERIOD};
