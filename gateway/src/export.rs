//! iceoryx2 → zenoh: the gateway's node wakes on each exported channel and puts every valid
//! message it takes on the topic's key expression (a message that fails validation is
//! rejected and counted, as in every node).

use crate::wire::{attachment, bytes_of, Plain};
use crate::GatewayError;
use navone_runtime::ipc::iceoryx2::port::listener::Listener;
use navone_runtime::ipc::iceoryx2::prelude::ipc;
use navone_runtime::ipc::messages::{now_ns, FrameHeader, MapHeader, Validate};
use navone_runtime::ipc::{
    Bus, Channel, IpcError, NodeHarness, Receiver, SliceReceiver, SliceSender, Wakes,
};
use std::fmt::Debug;
use zenoh::Wait;

/// One exported channel.
pub trait Export {
    fn listener(&self) -> &Listener<ipc::Service>;
    /// Sends what came since the last call; the number sent.
    fn forward(&self, node: &NodeHarness) -> Result<usize, GatewayError>;
}

/// An exported channel as something the node's event loop wakes on.
pub struct Exported(pub Box<dyn Export>);

impl Wakes for Exported {
    fn listener(&self) -> &Listener<ipc::Service> {
        self.0.listener()
    }
}

fn put(
    out: &zenoh::pubsub::Publisher<'static>,
    bytes: Vec<u8>,
    att: Vec<u8>,
) -> Result<(), GatewayError> {
    out.put(bytes)
        .attachment(att)
        .wait()
        .map_err(|e| GatewayError::Zenoh(format!("put on {}: {e}", out.key_expr())))
}

pub struct Fixed<T: Plain + Validate + Debug> {
    pub rx: Receiver<T>,
    pub out: zenoh::pubsub::Publisher<'static>,
}

impl<T: Plain + Validate + Debug> Export for Fixed<T> {
    fn listener(&self) -> &Listener<ipc::Service> {
        self.rx.listener()
    }

    fn forward(&self, node: &NodeHarness) -> Result<usize, GatewayError> {
        let mut sent = Ok(0);
        node.take(&self.rx, |m| {
            if let Ok(n) = &mut sent {
                match put(&self.out, bytes_of(m).to_vec(), attachment::<T>(now_ns())) {
                    Ok(()) => *n += 1,
                    Err(e) => sent = Err(e),
                }
            }
        })?;
        sent
    }
}

/// A header with a payload behind it (a map, a camera frame).
pub trait Framed: Plain + Debug + Default {
    /// Whether `payload` is what the header says, and if not why.
    fn check(&self, payload: &[u8]) -> Result<(), String>;
    /// A publisher of such samples (it grows with the payloads it is given).
    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError>;
}

/// A slice publisher's first size; it doubles as larger samples come.
const FIRST_SLICE_BYTES: usize = 1 << 16;

impl Framed for MapHeader {
    fn check(&self, payload: &[u8]) -> Result<(), String> {
        let expected = self.validate().map_err(|e| e.to_string())?;
        (payload.len() == expected)
            .then_some(())
            .ok_or_else(|| format!("{} payload bytes; expected {expected}", payload.len()))
    }

    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError> {
        bus.map_sender(ch, FIRST_SLICE_BYTES)
    }
}

impl Framed for FrameHeader {
    fn check(&self, payload: &[u8]) -> Result<(), String> {
        navone_runtime::ipc::messages::read_frame_payload(self, payload)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError> {
        bus.frame_sender(ch, FIRST_SLICE_BYTES)
    }
}

pub struct Slice<H: Framed> {
    pub rx: SliceReceiver<H>,
    pub out: zenoh::pubsub::Publisher<'static>,
}

impl<H: Framed> Export for Slice<H> {
    fn listener(&self) -> &Listener<ipc::Service> {
        self.rx.listener()
    }

    fn forward(&self, node: &NodeHarness) -> Result<usize, GatewayError> {
        let mut sent = Ok(0);
        self.rx.for_each(|h, payload| {
            if let Err(why) = h.check(payload) {
                node.reject(self.rx.name(), why);
                return;
            }
            if let Ok(n) = &mut sent {
                let mut bytes = Vec::with_capacity(size_of::<H>() + payload.len());
                bytes.extend_from_slice(bytes_of(h));
                bytes.extend_from_slice(payload);
                match put(&self.out, bytes, attachment::<H>(now_ns())) {
                    Ok(()) => *n += 1,
                    Err(e) => sent = Err(e),
                }
            }
        })?;
        sent
    }
}
