//! zenoh → iceoryx2: one thread per imported topic blocks on its zenoh subscriber, checks
//! each message (type, size, then the same validation every node applies, after moving its
//! stamps into this machine's clock) and publishes it into the loop. Rejections go to the
//! node's loop to be counted in its heartbeat. Each thread refreshes its publisher's
//! connections every [`REFRESH`], so that a node started later gets the last message (a map,
//! a plan), as from the node that made it.

use crate::export::Framed;
use crate::wire::{check_attachment, read, Plain};
use crate::GatewayError;
use crossbeam_channel::Sender as Rejections;
use navone_ipc::messages::{now_ns, Validate};
use navone_ipc::{Bus, Channel, Sender, SliceSender};
use std::fmt::Debug;
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

const REFRESH: Duration = Duration::from_millis(100);

/// A rejected message: the channel and why.
pub type Rejection = (String, String);

/// What a thread publishes into the loop.
trait Inject {
    fn inject(&self, sample: &Sample) -> Result<(), String>;
    fn refresh(&self);
}

/// The offset that moves the sender's clock into ours.
fn clock_offset<T: Plain>(sample: &Sample) -> Result<i64, String> {
    let att = sample.attachment().map(|a| a.to_bytes());
    let sent = check_attachment::<T>(att.as_deref()).map_err(|e| e.to_string())?;
    Ok((now_ns() as i128 - sent as i128) as i64)
}

/// The sender and the node it belongs to, which must outlive it.
struct Fixed<T: Plain + Validate + Debug> {
    tx: Sender<T>,
    _bus: Bus,
}

impl<T: Plain + Validate + Debug> Inject for Fixed<T> {
    fn inject(&self, sample: &Sample) -> Result<(), String> {
        let by = clock_offset::<T>(sample)?;
        let bytes = sample.payload().to_bytes();
        let (mut m, _) = read::<T>(&bytes, true).map_err(|e| e.to_string())?;
        m.shift_clock(by);
        m.validate(now_ns()).map_err(|e| e.to_string())?;
        self.tx.send(m).map_err(|e| e.to_string())
    }

    fn refresh(&self) {
        self.tx.update_connections();
    }
}

/// The same for a map or camera-frame channel.
struct Slice<H: Framed> {
    tx: SliceSender<H>,
    _bus: Bus,
}

impl<H: Framed> Inject for Slice<H> {
    fn inject(&self, sample: &Sample) -> Result<(), String> {
        let by = clock_offset::<H>(sample)?;
        let bytes = sample.payload().to_bytes();
        let (mut h, payload) = read::<H>(&bytes, false).map_err(|e| e.to_string())?;
        h.shift_clock(by);
        h.check(payload).map_err(|e| e.to_string())?;
        self.tx
            .send_with(h, payload.len(), |out| out.copy_from_slice(payload))
            .map_err(|e| e.to_string())
    }

    fn refresh(&self) {
        self.tx.update_connections();
    }
}

/// Runs one imported topic until the session closes, starting with its history.
fn pump(s: Pump, to: &dyn Inject, channel: &str) {
    let Pump {
        sub,
        history,
        rejections,
    } = s;
    for sample in &history {
        if let Err(why) = to.inject(sample) {
            let _ = rejections.send((channel.to_string(), why));
        }
    }
    loop {
        match sub.recv_timeout(REFRESH) {
            Ok(Some(sample)) => {
                if let Err(why) = to.inject(&sample) {
                    let _ = rejections.send((channel.to_string(), why));
                }
            }
            Ok(None) => {}
            Err(_) => return,
        }
        to.refresh();
    }
}

/// What an import thread needs: its own iceoryx2 node (ports stay on the thread that made
/// them), the channel, the subscriber, the last message of a latched topic from before the
/// gateway started, and where rejections go.
pub struct ImportSpec<T> {
    pub node_name: String,
    pub channel: Channel<T>,
    pub sub: Subscriber<FifoChannelHandler<Sample>>,
    pub history: Vec<Sample>,
    pub rejections: Rejections<Rejection>,
}

/// What [`pump`] reads from.
struct Pump {
    sub: Subscriber<FifoChannelHandler<Sample>>,
    history: Vec<Sample>,
    rejections: Rejections<Rejection>,
}

fn spawn(
    name: String,
    make: impl FnOnce() -> Result<(Box<dyn Inject>, String), GatewayError> + Send + 'static,
    from: Pump,
) -> Result<std::thread::JoinHandle<()>, GatewayError> {
    let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
    let handle = std::thread::Builder::new()
        .name(name)
        .spawn(move || match make() {
            Ok((to, channel)) => {
                let _ = ready_tx.send(Ok(()));
                pump(from, to.as_ref(), &channel);
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
            }
        })
        .map_err(|e| GatewayError::Zenoh(format!("import thread: {e}")))?;
    ready_rx
        .recv()
        .map_err(|_| GatewayError::Zenoh("import thread ended before it was ready".into()))??;
    Ok(handle)
}

impl<T: Send + 'static> ImportSpec<T> {
    /// Starts the thread: its node, the publisher `make` builds on it, then the pump.
    fn start(
        self,
        make: impl FnOnce(Bus, &Channel<T>) -> Result<Box<dyn Inject>, GatewayError> + Send + 'static,
    ) -> Result<std::thread::JoinHandle<()>, GatewayError> {
        let ImportSpec {
            node_name,
            channel,
            sub,
            history,
            rejections,
        } = self;
        let thread = node_name.clone();
        let build = move || -> Result<(Box<dyn Inject>, String), GatewayError> {
            let to = make(Bus::new(&node_name)?, &channel)?;
            Ok((to, channel.name.clone()))
        };
        let from = Pump {
            sub,
            history,
            rejections,
        };
        spawn(thread, build, from)
    }
}

/// Starts the import of a fixed-size message type.
pub fn fixed<T: Plain + Validate + Debug + Send>(
    s: ImportSpec<T>,
) -> Result<std::thread::JoinHandle<()>, GatewayError> {
    s.start(|bus, channel| {
        let tx = bus.sender(channel)?;
        Ok(Box::new(Fixed { tx, _bus: bus }))
    })
}

/// Starts the import of a map or camera-frame channel.
pub fn slice<H: Framed + Send>(
    s: ImportSpec<H>,
) -> Result<std::thread::JoinHandle<()>, GatewayError> {
    s.start(|bus, channel| {
        let tx = H::sender(&bus, channel)?;
        Ok(Box::new(Slice { tx, _bus: bus }))
    })
}
