//! `navone-ipc-bench`: the latency of a pose and of a 256×256 map (all three layers, 320 KiB)
//! from one process to another, publish to wake-up, over iceoryx2 (zero copy, `WaitSet`
//! wake-up) and over a Unix domain socket (the bytes copied through the kernel), in one run.
//! The parent publishes; a child process (this binary with `--peer`) wakes, stamps the
//! arrival against the same monotonic clock and reports the latencies; the parent prints
//! p50 / p99 and the ratios.

use anyhow::{bail, Context, Result};
use clap::Parser;
use navone_runtime::ipc::iceoryx2::prelude::*;
use navone_runtime::ipc::messages::PoseMsg;
use navone_runtime::ipc::{Bus, Names};
use navone_runtime::map::MapMeta;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, Stdio};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "navone-ipc-bench",
    about = "Pose and map latency: iceoryx2 against a Unix socket"
)]
struct Cli {
    /// Messages per case.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Gap between messages, µs (so that each is measured on its own, not queued).
    #[arg(long, default_value_t = 1000)]
    gap_us: u64,
    /// Internal: run as the receiving process of a case (`iceoryx:pose`, `uds:map`, …).
    #[arg(long, hide = true)]
    peer: Option<String>,
    #[arg(long, hide = true)]
    socket: Option<String>,
    #[arg(long, hide = true)]
    namespace: Option<String>,
}

const MAP_SIDE: u32 = 256;

/// `CLOCK_MONOTONIC` in ns: one clock for both processes.
fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the struct it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn map_meta() -> MapMeta {
    MapMeta {
        meters_per_pixel: 0.05,
        origin_x: 0.0,
        origin_z: 0.0,
        width: MAP_SIDE,
        height: MAP_SIDE,
        floor_y: 0.0,
    }
}

fn map_bytes() -> usize {
    navone_runtime::ipc::messages::map_payload_len(MAP_SIDE, MAP_SIDE)
        .expect("a map within the limits")
}

/// The receiving side: prints one latency (ns) per line, then exits.
fn peer(case: &str, n: usize, socket: Option<&str>, namespace: Option<&str>) -> Result<()> {
    let mut lat = Vec::with_capacity(n);
    match case {
        "uds:pose" | "uds:map" => {
            let mut s = UnixStream::connect(socket.context("--socket")?)?;
            let size = if case == "uds:pose" {
                std::mem::size_of::<PoseMsg>()
            } else {
                map_bytes()
            };
            let mut buf = vec![0u8; 8 + size];
            for _ in 0..n {
                s.read_exact(&mut buf)?;
                let stamp = u64::from_le_bytes(buf[..8].try_into().unwrap());
                lat.push(mono_ns() - stamp);
            }
        }
        "iceoryx:pose" | "iceoryx:map" => {
            let names = Names::new(namespace.context("--namespace")?)?;
            let bus = Bus::new("bench_peer")?;
            let waitset = WaitSetBuilder::new()
                .create::<ipc::Service>()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let pose = bus.receiver(&names.pose())?;
            let map = bus.map_receiver(&names.map())?;
            let listener = if case == "iceoryx:pose" {
                pose.listener()
            } else {
                map.listener()
            };
            let _g = waitset
                .attach_notification(listener)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            // Gives up when nothing arrived for two seconds (a sample overwritten in the
            // one-deep buffer is reported as lost).
            let idle = waitset
                .attach_interval(Duration::from_secs(2))
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let mut seen_at_last_check = 0;
            // Ready: the parent starts once it reads this line.
            println!("ready");
            std::io::stdout().flush()?;
            waitset
                .wait_and_process(|id| {
                    if id.has_event_from(&idle) {
                        if lat.len() == seen_at_last_check && !lat.is_empty() {
                            return CallbackProgression::Stop;
                        }
                        seen_at_last_check = lat.len();
                    }
                    if case == "iceoryx:pose" {
                        let _ = pose.drain(|m| lat.push(mono_ns() - m.stamp_ns));
                    } else {
                        // The header's stamp carries the monotonic send time; the payload is
                        // read where it lies, in shared memory.
                        let _ = map.peek_latest(|h, p| {
                            let t = mono_ns();
                            std::hint::black_box((p[0], p[p.len() - 1]));
                            lat.push(t - h.stamp_ns)
                        });
                    }
                    if lat.len() >= n {
                        CallbackProgression::Stop
                    } else {
                        CallbackProgression::Continue
                    }
                })
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
        _ => bail!("unknown case {case}"),
    }
    let mut out = std::io::stdout().lock();
    for l in lat {
        writeln!(out, "{l}")?;
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(case) = &cli.peer {
        return peer(case, cli.n, cli.socket.as_deref(), cli.namespace.as_deref());
    }
    println!("{} messages per case, one every {} µs; latency = publish (before the copy into the channel) to the receiver's wake-up", cli.n, cli.gap_us);
    let mut rows = Vec::new();
    for what in ["pose", "map"] {
        let ice = run_case(&cli, &format!("iceoryx:{what}"))?;
        let uds = run_case(&cli, &format!("uds:{what}"))?;
        rows.push((what, ice, uds));
    }
    println!(
        "{:<6} {:>14} {:>14} {:>14} {:>14} {:>9}",
        "", "iceoryx2 p50", "iceoryx2 p99", "UDS p50", "UDS p99", "UDS/ice"
    );
    for (what, ice, uds) in rows {
        println!(
            "{what:<6} {:>11.1} µs {:>11.1} µs {:>11.1} µs {:>11.1} µs {:>8.2}×",
            ice.0,
            ice.1,
            uds.0,
            uds.1,
            uds.0 / ice.0
        );
    }
    Ok(())
}

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

/// Runs one case and returns (p50, p99) in µs.
fn run_case(cli: &Cli, case: &str) -> Result<(f64, f64)> {
    let exe = std::env::current_exe()?;
    let gap = Duration::from_micros(cli.gap_us);
    let dir = tempfile::tempdir()?;
    let sock = dir.path().join("bench.sock");
    let ns = format!("bench_{}", std::process::id());
    let mut cmd = Command::new(exe);
    cmd.args(["--peer", case, "--n", &cli.n.to_string()])
        .stdout(Stdio::piped());
    let is_map = case.ends_with("map");
    let pose = PoseMsg::new(&navone_runtime::Pose::from_yaw(1.0, 0.0, 2.0, 0.5), 0, 0);
    let map_payload = vec![7u8; map_bytes()];
    let mut child;
    if case.starts_with("uds") {
        let listener = UnixListener::bind(&sock)?;
        cmd.args(["--socket", sock.to_str().unwrap()]);
        child = cmd.spawn()?;
        let (mut s, _) = listener.accept()?;
        let mut buf = vec![
            0u8;
            8 + if is_map {
                map_bytes()
            } else {
                std::mem::size_of::<PoseMsg>()
            }
        ];
        for _ in 0..cli.n {
            let stamp = mono_ns();
            buf[..8].copy_from_slice(&stamp.to_le_bytes());
            if is_map {
                buf[8..].copy_from_slice(&map_payload);
            } else {
                // SAFETY: PoseMsg is repr(C) plain data.
                let bytes = unsafe {
                    std::slice::from_raw_parts(
                        (&pose as *const PoseMsg).cast::<u8>(),
                        std::mem::size_of::<PoseMsg>(),
                    )
                };
                buf[8..].copy_from_slice(bytes);
            }
            s.write_all(&buf)?;
            std::thread::sleep(gap);
        }
    } else {
        let names = Names::new(&ns)?;
        let bus = Bus::new("bench_parent")?;
        let pose_tx = bus.sender(&names.pose())?;
        let map_tx = bus.map_sender(&names.map(), map_bytes())?;
        cmd.args(["--namespace", &ns]);
        child = cmd.spawn()?;
        let mut line = String::new();
        let stdout = child.stdout.as_mut().context("peer stdout")?;
        let mut byte = [0u8; 1];
        while !line.ends_with('\n') {
            stdout.read_exact(&mut byte)?;
            line.push(byte[0] as char);
        }
        let meta = map_meta();
        let map = navone_runtime::TopDownMap::new(
            meta,
            image::RgbImage::from_pixel(MAP_SIDE, MAP_SIDE, image::Rgb([7, 7, 7])),
            image::GrayImage::from_pixel(MAP_SIDE, MAP_SIDE, image::Luma([2])),
            image::GrayImage::from_pixel(MAP_SIDE, MAP_SIDE, image::Luma([255])),
        )?;
        for i in 0..cli.n {
            let stamp = mono_ns();
            if is_map {
                map_tx.send_stamped(&map, i as u64, stamp)?;
            } else {
                let mut p = pose;
                p.stamp_ns = stamp;
                pose_tx.send(p)?;
            }
            std::thread::sleep(gap);
        }
    }
    let out = child.wait_with_output()?;
    if !out.status.success() {
        bail!("peer of {case} failed");
    }
    let lat: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.parse::<f64>().ok())
        .map(|ns| ns * 1e-3)
        .collect();
    if lat.len() < cli.n / 2 {
        bail!("{case}: only {} of {} messages arrived", lat.len(), cli.n);
    }
    Ok(stats(lat))
}
