//! `navone-ipc-bench`: what each transport adds to a message between two processes, from the
//! moment the sender has the message complete in memory to the moment the receiver holds it,
//! for a pose, a 256×256 map, a 640×480 camera frame and a 4 MiB map, over iceoryx2 (the
//! producer writes into the loaned sample in place; the receiver reads it where it lies) and
//! over a Unix domain socket (the bytes copied through the kernel), in one run.
//!
//! iceoryx2 is run with both of its wake-up paths: the receiver in a `WaitSet` (what every
//! node uses, so it can wait on several channels and timers) and blocked on the channel's
//! `Listener` alone. For iceoryx2 the parts are timed too: the publish (loan, write of the
//! stamp, send), the notification (the datagram that wakes the receiver), the receiver's
//! wake-up (until its handler starts) and the handler (consume the wake-up, take the sample).
//!
//! The parent publishes; a child process (this binary with `--peer`) wakes, stamps the
//! arrival against the same monotonic clock and reports; the parent prints p50 / p99 and the
//! socket-to-iceoryx2 ratios of the same run.

use anyhow::{bail, Context, Result};
use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use navone_ipc::messages::{frame_payload_len, map_payload_len, PoseMsg};
use navone_ipc::{Bus, FrameReceiver, FrameSender, MapReceiver, MapSender, Names};
use navone_ipc::{Receiver, Sender};
use navone_runtime::clock::monotonic_ns;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "navone-ipc-bench",
    about = "Message latency between processes: iceoryx2 against a Unix socket, pose to 4 MiB"
)]
struct Cli {
    /// Messages per case and transport.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Gap between messages, µs (so that each is measured on its own, not queued).
    #[arg(long, default_value_t = 1000)]
    gap_us: u64,
    /// Run sender and receivers under SCHED_FIFO at this priority (1–99), as a launch
    /// config's `realtime_priority` runs a node: both transports alike.
    #[arg(long)]
    realtime: Option<u8>,
    /// Internal: run as the receiving process of one run (`waitset:pose`, `socket:map`, …).
    #[arg(long, hide = true)]
    peer: Option<String>,
    /// Internal: the socket a `socket:` peer connects to.
    #[arg(long, hide = true)]
    socket: Option<String>,
    /// Internal: the namespace an iceoryx2 peer subscribes under.
    #[arg(long, hide = true)]
    namespace: Option<String>,
}

/// What is sent.
#[derive(Clone, Copy, PartialEq)]
enum Case {
    Pose,
    /// A top-down map of this side (three layers, 5 bytes a cell).
    Map(u32),
    /// A camera frame of this size with labels (RGB, 16-bit depth, labels: 6 bytes a pixel).
    Frame(u32, u32),
}

const CASES: [(&str, Case); 4] = [
    ("pose", Case::Pose),
    ("map", Case::Map(256)),
    ("frame", Case::Frame(640, 480)),
    ("4MiB", Case::Map(916)),
];

impl Case {
    fn parse(name: &str) -> Result<Self> {
        CASES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| *c)
            .with_context(|| format!("unknown case {name:?}"))
    }

    fn bytes(self) -> usize {
        match self {
            Case::Pose => std::mem::size_of::<PoseMsg>(),
            Case::Map(side) => map_payload_len(side, side).expect("a map within the limits"),
            Case::Frame(w, h) => frame_payload_len(w, h, true).expect("a frame within the limits"),
        }
    }

    fn describe(self) -> String {
        match self {
            Case::Pose => format!("a pose ({} B)", self.bytes()),
            Case::Map(side) => format!("a {side}² map ({} KiB)", self.bytes() / 1024),
            Case::Frame(w, h) => format!(
                "a {w}×{h} frame with depth and labels ({} KiB)",
                self.bytes() / 1024
            ),
        }
    }
}

/// How the receiver learns of a message.
#[derive(Clone, Copy, PartialEq)]
enum Transport {
    WaitSet,
    Listener,
    Socket,
}

const TRANSPORTS: [(&str, Transport); 3] = [
    ("waitset", Transport::WaitSet),
    ("listener", Transport::Listener),
    ("socket", Transport::Socket),
];

impl Transport {
    fn parse(name: &str) -> Result<Self> {
        TRANSPORTS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .with_context(|| format!("unknown transport {name:?}"))
    }

    fn label(self) -> &'static str {
        match self {
            Transport::WaitSet => "iceoryx2, WaitSet",
            Transport::Listener => "iceoryx2, Listener",
            Transport::Socket => "Unix socket",
        }
    }
}

/// One message as the receiver saw it, ns.
struct Arrival {
    /// Send stamp to the sample in hand.
    total: u64,
    /// Send stamp to the handler's start (iceoryx2 only).
    woke: u64,
    /// The handler: consume the wake-up and take the sample (iceoryx2 only).
    handler: u64,
}

/// The stamp a payload carries in its first 8 bytes (the parent writes it last).
fn stamp_of(payload: &[u8]) -> u64 {
    std::hint::black_box(payload[payload.len() - 1]);
    u64::from_le_bytes(payload[..8].try_into().expect("8 bytes"))
}

/// The receiving side of an iceoryx2 run.
enum Rx {
    Pose(Receiver<PoseMsg>),
    Map(MapReceiver),
    Frame(FrameReceiver),
}

impl Rx {
    fn new(bus: &Bus, names: &Names, case: Case) -> Result<Self> {
        Ok(match case {
            Case::Pose => Rx::Pose(bus.receiver(&names.pose())?),
            Case::Map(_) => Rx::Map(bus.map_receiver(&names.map())?),
            Case::Frame(..) => Rx::Frame(bus.frame_receiver(&names.camera())?),
        })
    }

    fn listener(&self) -> &Listener<ipc::Service> {
        match self {
            Rx::Pose(r) => r.listener(),
            Rx::Map(r) => r.listener(),
            Rx::Frame(r) => r.listener(),
        }
    }

    /// The newest sample's send stamp, read in shared memory.
    fn take(&self) -> Result<Option<u64>> {
        Ok(match self {
            Rx::Pose(r) => r.latest()?.map(|m| m.stamp_ns),
            Rx::Map(r) => r.peek_latest(|_, p| stamp_of(p))?,
            Rx::Frame(r) => r.peek_latest(|_, p| stamp_of(p))?,
        })
    }

    /// Times one wake-up's handling from `woke_at`.
    fn arrival(&self, woke_at: u64) -> Result<Option<Arrival>> {
        let stamp = self.take()?;
        let done = monotonic_ns();
        Ok(stamp.map(|s| Arrival {
            total: done - s,
            woke: woke_at - s,
            handler: done - woke_at,
        }))
    }
}

/// Waits in a `WaitSet`; gives up when nothing arrived for two seconds (a sample overwritten
/// in a one-deep buffer is lost, not waited for).
fn receive_in_waitset(rx: &Rx, n: usize, out: &mut Vec<Arrival>) -> Result<()> {
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _guard = waitset
        .attach_notification(rx.listener())
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let idle = waitset
        .attach_interval(Duration::from_secs(2))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut seen_at_last_check = 0;
    let mut failed = None;
    ready()?;
    waitset
        .wait_and_process(|id| {
            let woke_at = monotonic_ns();
            if id.has_event_from(&idle) {
                if out.len() == seen_at_last_check && !out.is_empty() {
                    return CallbackProgression::Stop;
                }
                seen_at_last_check = out.len();
                return CallbackProgression::Continue;
            }
            match rx.arrival(woke_at) {
                Ok(a) => out.extend(a),
                Err(e) => {
                    failed = Some(e);
                    return CallbackProgression::Stop;
                }
            }
            if out.len() >= n {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    failed.map_or(Ok(()), Err)
}

/// Blocks on the channel's listener alone.
fn receive_on_listener(rx: &Rx, n: usize, out: &mut Vec<Arrival>) -> Result<()> {
    ready()?;
    let mut last_arrival = std::time::Instant::now();
    while out.len() < n && last_arrival.elapsed() < Duration::from_secs(2) {
        // A wake-up can come with no event left to report (the previous handler consumed
        // it), so only time decides that nothing more is coming.
        rx.listener()
            .timed_wait(|_| {}, Duration::from_secs(2))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        if let Some(a) = rx.arrival(monotonic_ns())? {
            out.push(a);
            last_arrival = std::time::Instant::now();
        }
    }
    Ok(())
}

fn receive_on_socket(case: Case, n: usize, socket: &str, out: &mut Vec<Arrival>) -> Result<()> {
    let mut s = UnixStream::connect(socket)?;
    ready()?;
    let mut buf = vec![0u8; 8 + case.bytes()];
    for _ in 0..n {
        s.read_exact(&mut buf)?;
        let total = monotonic_ns() - stamp_of(&buf);
        out.push(Arrival {
            total,
            woke: 0,
            handler: 0,
        });
    }
    Ok(())
}

/// Tells the parent the peer is subscribed.
fn ready() -> Result<()> {
    println!("ready");
    std::io::stdout().flush()?;
    Ok(())
}

/// The receiving side: prints `total woke handler` (ns) per message, then exits.
fn peer(cli: &Cli, which: &str) -> Result<()> {
    let (transport, case) = which.split_once(':').context("--peer TRANSPORT:CASE")?;
    let (transport, case) = (Transport::parse(transport)?, Case::parse(case)?);
    let mut out = Vec::with_capacity(cli.n);
    if transport == Transport::Socket {
        receive_on_socket(
            case,
            cli.n,
            cli.socket.as_deref().context("--socket")?,
            &mut out,
        )?;
    } else {
        let names = Names::new(cli.namespace.as_deref().context("--namespace")?)?;
        let bus = Bus::new("bench_peer")?;
        let rx = Rx::new(&bus, &names, case)?;
        match transport {
            Transport::WaitSet => receive_in_waitset(&rx, cli.n, &mut out)?,
            _ => receive_on_listener(&rx, cli.n, &mut out)?,
        }
    }
    let mut stdout = std::io::stdout().lock();
    for a in out {
        writeln!(stdout, "{} {} {}", a.total, a.woke, a.handler)?;
    }
    Ok(())
}

/// The sending side of an iceoryx2 run.
enum Tx {
    Pose(Sender<PoseMsg>),
    Map(MapSender),
    Frame(FrameSender),
}

impl Tx {
    fn new(bus: &Bus, names: &Names, case: Case) -> Result<Self> {
        Ok(match case {
            Case::Pose => Tx::Pose(bus.sender(&names.pose())?),
            Case::Map(_) => Tx::Map(bus.map_sender(&names.map(), case.bytes())?),
            Case::Frame(..) => Tx::Frame(bus.frame_sender(&names.camera(), case.bytes())?),
        })
    }

    /// Publishes `payload` (the producer's bytes, written into the loaned sample before the
    /// stamp), then notifies; returns the publish and notify times, ns.
    fn send(&self, pose: PoseMsg, payload: &[u8]) -> Result<(u64, u64)> {
        let fill = |bytes: &mut [u8], stamp: &mut u64| {
            bytes.copy_from_slice(payload);
            *stamp = monotonic_ns();
            bytes[..8].copy_from_slice(&stamp.to_le_bytes());
        };
        let mut stamp = 0;
        match self {
            Tx::Pose(tx) => {
                stamp = monotonic_ns();
                tx.publish(PoseMsg {
                    stamp_ns: stamp,
                    ..pose
                })?
            }
            Tx::Map(tx) => {
                tx.publish_with(Default::default(), payload.len(), |b| fill(b, &mut stamp))?
            }
            Tx::Frame(tx) => {
                tx.publish_with(Default::default(), payload.len(), |b| fill(b, &mut stamp))?
            }
        }
        let published = monotonic_ns();
        match self {
            Tx::Pose(tx) => tx.notify()?,
            Tx::Map(tx) => tx.notify()?,
            Tx::Frame(tx) => tx.notify()?,
        }
        Ok((published - stamp, monotonic_ns() - published))
    }
}

/// Percentiles of one column, µs.
#[derive(Clone, Copy, Default)]
struct Spread {
    p50: f64,
    p99: f64,
}

fn spread(mut ns: Vec<u64>) -> Spread {
    if ns.is_empty() {
        return Spread::default();
    }
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
    Spread {
        p50: at(0.5),
        p99: at(0.99),
    }
}

/// One case over one transport.
struct Outcome {
    total: Spread,
    publish: Spread,
    notify: Spread,
    woke: Spread,
    handler: Spread,
}

/// Starts the peer and waits for its `ready` line.
fn start_peer(cli: &Cli, which: &str, extra: &[&str]) -> Result<Child> {
    let mut child = Command::new(std::env::current_exe()?)
        .args(["--peer", which, "--n", &cli.n.to_string()])
        .args(extra)
        .stdout(Stdio::piped())
        .spawn()?;
    let mut line = String::new();
    let stdout = child.stdout.as_mut().context("peer stdout")?;
    let mut byte = [0u8; 1];
    while !line.ends_with('\n') {
        stdout.read_exact(&mut byte)?;
        line.push(byte[0] as char);
    }
    Ok(child)
}

/// The bytes a producer has ready: the pose as it lies in memory, or a filled payload.
fn producer_bytes(case: Case, pose: &PoseMsg) -> Vec<u8> {
    match case {
        // SAFETY: PoseMsg is repr(C) plain data.
        Case::Pose => unsafe {
            std::slice::from_raw_parts(
                (pose as *const PoseMsg).cast::<u8>(),
                std::mem::size_of::<PoseMsg>(),
            )
        }
        .to_vec(),
        _ => (0..case.bytes()).map(|i| (i % 251) as u8).collect(),
    }
}

/// Runs one case over one transport.
fn run(cli: &Cli, case: (&str, Case), transport: (&str, Transport)) -> Result<Outcome> {
    let which = format!("{}:{}", transport.0, case.0);
    let gap = Duration::from_micros(cli.gap_us);
    let pose = PoseMsg::new(&navone_runtime::Pose::from_yaw(1.0, 0.0, 2.0, 0.5), 0, 0);
    let payload = producer_bytes(case.1, &pose);
    let (mut publish, mut notify) = (Vec::new(), Vec::new());
    let child = if transport.1 == Transport::Socket {
        let dir = tempfile::tempdir()?;
        let sock = dir.path().join("bench.sock");
        let listener = UnixListener::bind(&sock)?;
        let child = start_peer(cli, &which, &["--socket", sock.to_str().unwrap()])?;
        let (mut s, _) = listener.accept()?;
        let mut buf = vec![0u8; 8];
        buf.extend_from_slice(&payload);
        for _ in 0..cli.n {
            buf[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
            s.write_all(&buf)?;
            std::thread::sleep(gap);
        }
        child
    } else {
        let ns = format!("bench_{}", std::process::id());
        let names = Names::new(&ns)?;
        let bus = Bus::new("bench_parent")?;
        let tx = Tx::new(&bus, &names, case.1)?;
        let child = start_peer(cli, &which, &["--namespace", &ns])?;
        for _ in 0..cli.n {
            let (p, n) = tx.send(pose, &payload)?;
            publish.push(p);
            notify.push(n);
            std::thread::sleep(gap);
        }
        child
    };
    let out = child.wait_with_output()?;
    if !out.status.success() {
        bail!("peer of {which} failed");
    }
    let mut cols = [Vec::new(), Vec::new(), Vec::new()];
    for line in BufReader::new(&out.stdout[..]).lines() {
        let line = line?;
        let v: Vec<u64> = line.split(' ').filter_map(|x| x.parse().ok()).collect();
        if let [total, woke, handler] = v[..] {
            for (c, x) in cols.iter_mut().zip([total, woke, handler]) {
                c.push(x);
            }
        }
    }
    if cols[0].len() < cli.n / 2 {
        bail!(
            "{which}: only {} of {} messages arrived",
            cols[0].len(),
            cli.n
        );
    }
    let [total, woke, handler] = cols;
    Ok(Outcome {
        total: spread(total),
        publish: spread(publish),
        notify: spread(notify),
        woke: spread(woke),
        handler: spread(handler),
    })
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(which) = &cli.peer {
        return peer(&cli, which);
    }
    if let Some(p) = cli.realtime {
        // The peers inherit the policy across fork and exec.
        navone_runtime::realtime::enter(p)?;
    }
    println!(
        "{} messages per case and transport, one every {} µs{}; latency = the sender has the \
         message complete in memory -> the receiver holds it",
        cli.n,
        cli.gap_us,
        cli.realtime
            .map_or(String::new(), |p| format!(", all processes SCHED_FIFO {p}"))
    );
    println!(
        "{:<6} {:<19} {:>10} {:>10} {:>14} {:>14}",
        "", "", "p50", "p99", "socket/this p50", "socket/this p99"
    );
    let mut parts = Vec::new();
    for case in CASES {
        let outcomes: Vec<Outcome> = TRANSPORTS
            .iter()
            .map(|&t| run(&cli, case, t))
            .collect::<Result<_>>()?;
        let socket = outcomes[2].total;
        for (&(_, t), o) in TRANSPORTS.iter().zip(&outcomes) {
            println!(
                "{:<6} {:<19} {:>7.1} µs {:>7.1} µs {:>14.2}× {:>14.2}×",
                case.0,
                t.label(),
                o.total.p50,
                o.total.p99,
                socket.p50 / o.total.p50,
                socket.p99 / o.total.p99
            );
            if t != Transport::Socket {
                parts.push((case, t, (o.publish, o.notify, o.woke, o.handler)));
            }
        }
    }
    println!("\niceoryx2's parts, p50 / p99 µs (publish: loan, write the stamp, send; notify: the wake-up datagram; woke: stamp -> handler starts; handler: consume the wake-up, take the sample)");
    for ((name, case), t, (p, n, w, h)) in parts {
        println!(
            "{name:<6} {:<19} publish {:>5.1} / {:>5.1}  notify {:>5.1} / {:>5.1}  woke {:>5.1} / {:>5.1}  handler {:>5.1} / {:>5.1}   {}",
            t.label(),
            p.p50, p.p99, n.p50, n.p99, w.p50, w.p99, h.p50, h.p99,
            case.describe()
        );
    }
    Ok(())
}
