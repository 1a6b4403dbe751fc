//! `navone-ros2 bench`: what one message costs the bridge's event loop, the loop that also
//! sends `cmd_vel`. It times an odometry message (decode, the pose) and one RGB-D frame of a
//! camera (decode the colour and depth images, check, pair, convert, place, write to the
//! loop's camera channel) side by side in one run. It prints p50 / p99, their ratio, the
//! frame's memory floor from this machine's measured copy rate, and how much of the
//! controller's 50 ms period one frame holds the loop.

use crate::camera::CameraInput;
use crate::config::Frames;
use crate::localisation::{optical_pose, Localisation};
use crate::stamp::ros_ns;
use crate::tf_tree::TfTree;
use anyhow::{Context, Result};
use navone_ipc::messages::frame_payload_len;
use navone_ipc::{Bus, Names};
use navone_recording::encode::{cdr, from_cdr};
use navone_recording::ros_msgs::*;
use navone_runtime::metrics::quantile;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Camera width, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Camera height, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Messages of each kind.
    #[arg(long, default_value_t = 200)]
    n: usize,
}

/// The controller's period (20 Hz), ms.
const CONTROL_PERIOD_MS: f64 = 50.0;
const OPTICAL: &str = "camera_color_optical_frame";

pub fn run(a: BenchArgs) -> Result<()> {
    anyhow::ensure!(a.n > 0, "--n must be positive");
    let (w, h) = (a.width, a.height);
    let ns = format!("ros2_bench_{}", std::process::id());
    let bus = Bus::new(&ns)?;
    let bytes = frame_payload_len(w, h, false).context("--width / --height out of bounds")?;
    let tx = bus.frame_sender(&Names::new(&ns)?.camera(), bytes)?;
    let wire = Messages::new(w, h);
    let mut loc = Localisation::new(Frames::default());
    let mut tree = TfTree::default();
    tree.insert(&wire.mount)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut cam = CameraInput::new(0.02, 1e6);
    cam.info(&wire.info).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut odom_ms, mut frame_ms) = (Vec::new(), Vec::new());
    for i in 0..a.n {
        // 100 ms apart in ROS time, odometry and frame at the same stamp.
        let stamp = Time::from_ns(1_700_000_000_000_000_000 + i as u64 * 100_000_000);
        let t = Instant::now();
        let mut m: Odometry = from_cdr(&wire.odom).map_err(anyhow::Error::msg)?;
        m.header.stamp = stamp;
        loc.odometry(&m, i as u64)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        std::hint::black_box(loc.pose());
        odom_ms.push(t.elapsed().as_secs_f64() * 1e3);

        let t = Instant::now();
        let (mut c, mut d): (Image, Image) = (
            from_cdr(&wire.colour).map_err(anyhow::Error::msg)?,
            from_cdr(&wire.depth).map_err(anyhow::Error::msg)?,
        );
        (c.header.stamp, d.header.stamp) = (stamp, stamp);
        cam.colour(c).map_err(|e| anyhow::anyhow!("{e}"))?;
        cam.depth(d).map_err(|e| anyhow::anyhow!("{e}"))?;
        let pair = cam.pair().context("a frame paired")?;
        let base = loc
            .base_at(ros_ns(pair.stamp))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let mount = tree.lookup("base_link", &pair.frame_id)?;
        let pose = optical_pose(&(base * mount)).context("a finite pose")?;
        let view = cam.view(i as f64, &pose).context("a calibrated camera")?;
        tx.send_frame(&view, i as u64 + 1)?;
        frame_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    report(w, h, &odom_ms, &frame_ms);
    Ok(())
}

/// The messages as they come off the wire (CDR).
struct Messages {
    odom: Vec<u8>,
    colour: Vec<u8>,
    depth: Vec<u8>,
    info: CameraInfo,
    mount: TfMessage,
}

impl Messages {
    fn new(w: u32, h: u32) -> Self {
        let header = |frame: &str| Header {
            stamp: Time::default(),
            frame_id: frame.into(),
        };
        let n = (w * h) as usize;
        let image = |enc: &str, bytes: u32, data: Vec<u8>| Image {
            header: header(OPTICAL),
            height: h,
            width: w,
            encoding: enc.into(),
            is_bigendian: 0,
            step: w * bytes,
            data,
        };
        let odom = Odometry::at_rest(
            header("odom"),
            "base_link",
            Pose {
                position: [1.0, 2.0, 0.0].into(),
                orientation: [0.0, 0.0, 0.0, 1.0].into(),
            },
        );
        let colour: Vec<u8> = (0..3 * n).map(|i| (i * 7 % 251) as u8).collect();
        let depth: Vec<u8> = (0..n)
            .flat_map(|i| (500 + (i % 3000) as u16).to_le_bytes())
            .collect();
        let (fx, cx, cy) = (
            w as f64 / 2.0,
            (w as f64 - 1.0) / 2.0,
            (h as f64 - 1.0) / 2.0,
        );
        Self {
            odom: cdr(&odom),
            colour: cdr(&image("bgr8", 3, colour)),
            depth: cdr(&image("16UC1", 2, depth)),
            info: CameraInfo {
                header: header(OPTICAL),
                height: h,
                width: w,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: [0.0; 12],
                binning_x: 0,
                binning_y: 0,
                roi: RegionOfInterest::default(),
            },
            mount: TfMessage {
                transforms: vec![TransformStamped {
                    header: header("base_link"),
                    child_frame_id: OPTICAL.into(),
                    transform: Transform {
                        translation: [0.1, 0.0, 0.3].into(),
                        rotation: [-0.5, 0.5, -0.5, 0.5].into(),
                    },
                }],
            },
        }
    }
}

/// Bytes a frame moves: the CDR decode copies each image once, the conversion reads it and
/// writes the loop's layers (colour bytes, depth as f32), and the channel's write reads the
/// layers and writes the payload (colour, depth as u16).
fn frame_bytes(w: u32, h: u32) -> f64 {
    let n = (w * h) as f64;
    let decode = 2.0 * (3.0 * n + 2.0 * n);
    let convert = (3.0 * n + 3.0 * n) + (2.0 * n + 4.0 * n);
    let write = (3.0 * n + 4.0 * n) + (3.0 * n + 2.0 * n);
    decode + convert + write
}

/// This machine's memory copy rate (bytes read plus written per second) on 256 MiB, far
/// past any cache, the best of 5.
fn copy_rate() -> f64 {
    let src = vec![1u8; 256 << 20];
    let mut dst = vec![0u8; 256 << 20];
    let best = (0..5)
        .map(|_| {
            let t = Instant::now();
            dst.copy_from_slice(&src);
            std::hint::black_box(&dst);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    2.0 * src.len() as f64 / best
}

fn report(w: u32, h: u32, odom_ms: &[f64], frame_ms: &[f64]) {
    let (o50, o99) = (quantile(odom_ms, 0.5), quantile(odom_ms, 0.99));
    let (f50, f99) = (quantile(frame_ms, 0.5), quantile(frame_ms, 0.99));
    println!("{} of each, one run", odom_ms.len());
    println!("| message | p50 ms | p99 ms |");
    println!("|---|---|---|");
    println!("| odometry (decode, pose) | {o50:.4} | {o99:.4} |");
    println!("| {w}×{h} RGB-D frame (decode, convert, place, send) | {f50:.3} | {f99:.3} |");
    println!(
        "frame / odometry: p50 {:.0}×, p99 {:.0}×",
        f50 / o50,
        f99 / o99
    );
    let rate = copy_rate();
    let floor_ms = frame_bytes(w, h) / rate * 1e3;
    println!(
        "floor: {:.1} MB moved a frame at the measured memory copy rate {:.1} GB/s = {floor_ms:.3} ms; p50 is {:.1}× it",
        frame_bytes(w, h) / 1e6,
        rate / 1e9,
        f50 / floor_ms
    );
    println!(
        "a frame holds the loop {:.1} % of a {CONTROL_PERIOD_MS} ms control period (p99); at 10 frames a second, {:.1} % of the loop's time",
        100.0 * f99 / CONTROL_PERIOD_MS,
        100.0 * f50 * 10.0 / 1e3
    );
}
