//! iceoryx2 → zenoh: the gateway's node wakes on each exported channel and puts every valid
//! message it takes on the topic's key expression (a message that fails validation is
//! rejected and counted, as in every node). For a latched topic (a map, a plan) it also keeps
//! the last message and answers a `get` on the key with it, so that a gateway that starts
//! later gets it at once, as a late iceoryx2 subscriber does.

use crate::wire::{attachment, bytes_of, type_name, Plain};
use crate::GatewayError;
use navone_ipc::messages::{
    frame_layers, map_layers, now_ns, FrameHeader, MapHeader, MessageError, Validate,
};
use navone_ipc::{
    Bus, Channel, IpcError, Listener, NodeHarness, Receiver, SliceReceiver, SliceSender, Wakes,
};
use std::fmt::Debug;
use std::sync::{Arc, Mutex};
use zenoh::Wait;

/// One exported channel.
pub trait Export {
    fn listener(&self) -> &Listener;
    /// Sends what came since the last call.
    fn forward(&self, node: &NodeHarness) -> Result<(), GatewayError>;
}

/// An exported channel as something the node's event loop wakes on, with the queryable that
/// answers for its last message when the topic is latched.
pub struct Exported(pub Box<dyn Export>, pub Option<zenoh::query::Queryable<()>>);

impl Wakes for Exported {
    fn listener(&self) -> &Listener {
        self.0.listener()
    }
}

/// A message as sent: its bytes and its type name.
type Sent = (Vec<u8>, &'static str);

/// The last message sent on a latched topic.
#[derive(Clone, Default)]
pub struct Last(Arc<Mutex<Option<Sent>>>);

impl Last {
    fn keep(&self, bytes: &[u8], type_name: &'static str) {
        if let Ok(mut last) = self.0.lock() {
            *last = Some((bytes.to_vec(), type_name));
        }
    }

    /// Answers a query with the last message, stamped with the clock of now (so that its
    /// age survives the move into the asker's clock).
    pub fn answer(&self, query: &zenoh::query::Query) {
        let last = self.0.lock().ok().and_then(|l| l.clone());
        if let Some((bytes, name)) = last {
            let reply = query.reply(query.key_expr().clone(), bytes);
            if let Err(e) = reply.attachment(attachment(name, now_ns())).wait() {
                tracing::warn!("gateway: answering {}: {e}", query.key_expr());
            }
        }
    }
}

/// Puts `bytes` (a message of type `name`) and keeps it when the topic is latched.
fn put(
    out: &zenoh::pubsub::Publisher<'static>,
    last: Option<&Last>,
    bytes: Vec<u8>,
    name: &'static str,
) -> Result<(), GatewayError> {
    if let Some(l) = last {
        l.keep(&bytes, name);
    }
    out.put(bytes)
        .attachment(attachment(name, now_ns()))
        .wait()
        .map_err(|e| GatewayError::Zenoh(format!("put on {}: {e}", out.key_expr())))
}

pub struct Fixed<T: Plain + Validate + Debug> {
    pub rx: Receiver<T>,
    pub out: zenoh::pubsub::Publisher<'static>,
    pub last: Option<Last>,
}

impl<T: Plain + Validate + Debug> Export for Fixed<T> {
    fn listener(&self) -> &Listener {
        self.rx.listener()
    }

    fn forward(&self, node: &NodeHarness) -> Result<(), GatewayError> {
        let mut sent = Ok(());
        node.take(&self.rx, |m| {
            if sent.is_ok() {
                let bytes = bytes_of(m).to_vec();
                sent = put(&self.out, self.last.as_ref(), bytes, type_name::<T>());
            }
        })?;
        sent
    }
}

/// A header with a payload behind it (a map, a camera frame).
pub trait Framed: Plain + Debug + Default {
    /// Whether `payload` is what the header says, and if not why.
    fn check(&self, payload: &[u8]) -> Result<(), MessageError>;
    /// A publisher of such samples (it grows with the payloads it is given).
    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError>;
}

/// A slice publisher's first size; it doubles as larger samples come.
const FIRST_SLICE_BYTES: usize = 1 << 16;

impl Framed for MapHeader {
    fn check(&self, payload: &[u8]) -> Result<(), MessageError> {
        map_layers(self, payload).map(|_| ())
    }

    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError> {
        bus.map_sender(ch, FIRST_SLICE_BYTES)
    }
}

impl Framed for FrameHeader {
    fn check(&self, payload: &[u8]) -> Result<(), MessageError> {
        frame_layers(self, payload).map(|_| ())
    }

    fn sender(bus: &Bus, ch: &Channel<Self>) -> Result<SliceSender<Self>, IpcError> {
        bus.frame_sender(ch, FIRST_SLICE_BYTES)
    }
}

pub struct Slice<H: Framed> {
    pub rx: SliceReceiver<H>,
    pub out: zenoh::pubsub::Publisher<'static>,
    pub last: Option<Last>,
}

impl<H: Framed> Export for Slice<H> {
    fn listener(&self) -> &Listener {
        self.rx.listener()
    }

    fn forward(&self, node: &NodeHarness) -> Result<(), GatewayError> {
        let mut sent = Ok(());
        self.rx.for_each(|h, payload| {
            if let Err(why) = h.check(payload) {
                node.reject(self.rx.name(), why);
                return;
            }
            if sent.is_ok() {
                let mut bytes = Vec::with_capacity(size_of::<H>() + payload.len());
                bytes.extend_from_slice(bytes_of(h));
                bytes.extend_from_slice(payload);
                sent = put(&self.out, self.last.as_ref(), bytes, type_name::<H>());
            }
        })?;
        sent
    }
}
