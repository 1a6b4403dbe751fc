//! Loops on one machine joined by `navone-gateway`s over zenoh on `tcp/127.0.0.1`
//! (multicast scouting off: no packet leaves the loopback interface), as a robot and remote
//! machines would be: the robot's poses, map and camera frames arrive in the other loop as
//! they were sent, an instruction sent there arrives on the robot, a machine that joins later
//! gets the last map without the robot sending it again, and a message that fails validation
//! is rejected and counted by the gateway that received it.

use navone_ipc::messages::{now_ns, read_frame_payload, InstructionMsg, PoseMsg};
use navone_ipc::{Bus, HeartbeatWatch, Names};
use navone_rgbd::{FrameView, Intrinsics};
use navone_runtime::{MapMeta, Pose, TopDownMap};
use navone_tests::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn gateway(dir: &std::path::Path, ns: &str, config: &str) -> Process {
    let path = dir.join(format!("{ns}.ron"));
    std::fs::write(&path, config).unwrap();
    let log = std::fs::File::create(dir.join(format!("{ns}.log"))).unwrap();
    Process(
        Command::new(binary("navone-gateway"))
            .arg("--config")
            .arg(&path)
            .env("NAVONE_NAMESPACE", ns)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    )
}

/// Polls `f` every 20 ms until it gives a value or 15 s pass.
fn within<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(15) {
        if let Some(v) = f() {
            return v;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("{what}: nothing within 15 s");
}

fn small_map() -> TopDownMap {
    let meta = MapMeta {
        meters_per_pixel: 0.05,
        origin_x: -1.0,
        origin_z: 2.0,
        width: 300,
        height: 200,
        floor_y: 0.1,
    };
    let rgb = image::RgbImage::from_fn(300, 200, |x, y| image::Rgb([x as u8, y as u8, 7]));
    let sem = image::GrayImage::from_fn(300, 200, |x, _| image::Luma([(x % 40) as u8]));
    let occ = TopDownMap::occupancy_from_semantics(&sem);
    TopDownMap::new(meta, rgb, sem, occ).unwrap()
}

#[test]
fn two_loops_joined_by_gateways_exchange_poses_maps_and_instructions_over_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let (robot, remote) = (namespace("gw_robot"), namespace("gw_remote"));
    let port = free_port();
    let key = namespace("gw");
    let _a = gateway(
        dir.path(),
        &robot,
        &format!(
            r#"(listen: ["tcp/127.0.0.1:{port}"], zenoh_namespace: Some("{key}"),
                export: [pose, map, camera], import: [instruction])"#
        ),
    );
    let _b = gateway(
        dir.path(),
        &remote,
        &format!(
            r#"(connect: ["tcp/127.0.0.1:{port}"], zenoh_namespace: Some("{key}"),
                import: [pose, map, camera], export: [instruction])"#
        ),
    );
    let (on_robot, names_r) = (
        Bus::new(&format!("{robot}_test")).unwrap(),
        Names::new(&robot).unwrap(),
    );
    let (on_remote, names_x) = (
        Bus::new(&format!("{remote}_test")).unwrap(),
        Names::new(&remote).unwrap(),
    );
    let pose_tx = on_robot.sender(&names_r.pose()).unwrap();
    let map_tx = on_robot.map_sender(&names_r.map(), 1 << 20).unwrap();
    let pose_rx = on_remote.receiver(&names_x.pose()).unwrap();
    let map_rx = on_remote.map_receiver(&names_x.map()).unwrap();
    let instruction_rx = on_robot.receiver(&names_r.instruction()).unwrap();
    let instruction_tx = on_remote.sender(&names_x.instruction()).unwrap();

    // Poses, until the gateways have found each other.
    let sent = PoseMsg::new(&Pose::from_yaw(1.5, 0.0, -2.0, 0.7), 9, 0);
    let got = within("a pose through the gateways", || {
        let mut p = sent;
        p.stamp_ns = now_ns();
        pose_tx.send(p).unwrap();
        pose_rx.latest().unwrap().map(|r| (p, r))
    });
    let (p, r) = got;
    assert_eq!(
        (r.seq, r.position, r.orientation),
        (p.seq, p.position, p.orientation)
    );
    assert!(r.stamp_ns <= now_ns() && now_ns() - r.stamp_ns < 1_000_000_000);

    // A 300×200 map (300 KB) arrives whole.
    let map = small_map();
    let (m, seq) = within("a map through the gateways", || {
        map_tx.send(&map, 4).unwrap();
        map_rx.latest().unwrap().map(|m| m.unwrap())
    });
    assert_eq!(seq, 4);
    assert_eq!(
        (m.rgb.as_raw(), m.sem.as_raw(), m.occ.as_raw()),
        (map.rgb.as_raw(), map.sem.as_raw(), map.occ.as_raw())
    );
    assert_eq!(m.meta.origin_z, 2.0);

    // A 320×240 camera frame with depth and labels (460 KB).
    let camera = Intrinsics {
        width: 320,
        height: 240,
        fx: 160.0,
        fy: 160.0,
        cx: 160.0,
        cy: 120.0,
        depth_scale: 1000.0,
    };
    let rgb = image::RgbImage::from_fn(320, 240, |x, y| image::Rgb([x as u8, y as u8, 1]));
    let labels = image::GrayImage::from_fn(320, 240, |x, _| image::Luma([(x % 41) as u8]));
    let depth: Vec<f32> = (0..320 * 240)
        .map(|i| 0.5 + (i % 300) as f32 * 0.01)
        .collect();
    let at = Pose::from_yaw(0.3, 1.0, -0.5, 0.2);
    let view = FrameView {
        t: 12.5,
        camera: &camera,
        pose: &at,
        rgb: &rgb,
        depth: &depth,
        labels: Some(&labels),
    };
    let frame_tx = on_robot.frame_sender(&names_r.camera(), 1 << 20).unwrap();
    let frame_rx = on_remote.frame_receiver(&names_x.camera()).unwrap();
    let f = within("a camera frame through the gateways", || {
        frame_tx.send_frame(&view, 5).unwrap();
        let mut got = None;
        frame_rx
            .for_each(|h, p| got = Some(read_frame_payload(h, p).unwrap()))
            .unwrap();
        got
    });
    assert_eq!((f.seq, f.camera), (5, camera));
    assert_eq!(f.frame.rgb.as_raw(), rgb.as_raw());
    assert_eq!(f.frame.labels.as_ref().unwrap().as_raw(), labels.as_raw());
    assert!(f
        .frame
        .depth
        .iter()
        .zip(&depth)
        .all(|(a, b)| (a - b).abs() < 1e-3));

    // The other way: an instruction sent on the remote machine reaches the robot.
    let text = "go to the kitchen sink";
    let i = within("an instruction back to the robot", || {
        instruction_tx
            .send(InstructionMsg::new(77, text).unwrap())
            .unwrap();
        instruction_rx.latest().unwrap()
    });
    assert_eq!((i.id, i.text().unwrap()), (77, text));

    // A machine that joins later gets the last map at once, as a late iceoryx2 subscriber
    // would, without the robot sending it again.
    let late = namespace("gw_late");
    let _c = gateway(
        dir.path(),
        &late,
        &format!(
            r#"(connect: ["tcp/127.0.0.1:{port}"], zenoh_namespace: Some("{key}"),
                import: [map])"#
        ),
    );
    let on_late = Bus::new(&format!("{late}_test")).unwrap();
    let late_rx = on_late
        .map_receiver(&Names::new(&late).unwrap().map())
        .unwrap();
    let (m, seq) = within("the last map for a late gateway", || {
        late_rx.latest().unwrap().map(|m| m.unwrap())
    });
    assert_eq!((seq, m.occ.as_raw()), (4, map.occ.as_raw()));

    // A pose that is not finite is rejected by the robot's gateway and counted.
    let mut bad = sent;
    bad.position[0] = f64::NAN;
    pose_tx.send(bad).unwrap();
    let mut beat = HeartbeatWatch::new(&on_robot, &names_r, "gateway").unwrap();
    let rejected = within("the rejection in the gateway's heartbeat", || {
        beat.poll().unwrap();
        beat.last().map(|(_, b)| b).filter(|b| b.rejected > 0)
    });
    assert_eq!(rejected.rejected_by[0].channel(), "pose");
}
