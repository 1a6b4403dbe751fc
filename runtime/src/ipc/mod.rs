//! Inter-process communication over iceoryx2: the message layouts, the named channels of one
//! loop and the harness every node process runs in.

pub mod bus;
pub mod messages;
pub mod node;

pub use bus::{Bus, Channel, IpcError, MapReceiver, MapSender, Names, Receiver, Sender};
pub use node::{HeartbeatWatch, NodeHarness, HEARTBEAT_PERIOD};
