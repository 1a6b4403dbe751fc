//! Mapping as a user runs it: `navone-sim render` explores a generated house with a camera,
//! `navone-mapper` rebuilds the top-down maps from the frames and scores them.

use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap};
use navone_tests::{binary, run_ok, small_dataset};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn first_unseen_scene(data: &Path) -> String {
    let f = EpisodeFile::read(&DatasetLayout::new(data).episodes_file("val_unseen")).unwrap();
    let mut ids: Vec<String> = f.episodes.into_iter().map(|e| e.scene_id).collect();
    ids.sort();
    ids[0].clone()
}

#[test]
fn a_rendered_house_maps_back_to_its_generated_maps() {
    let data = tempfile::tempdir().unwrap();
    small_dataset(data.path());
    let out = tempfile::tempdir().unwrap();
    let report = out.path().join("report.json");
    let table = run_ok(
        Command::new(binary("navone-mapper"))
            .args(["evaluate", "--split", "val_unseen", "--n", "1"])
            .args(["--width", "160", "--height", "120", "--data"])
            .arg(data.path())
            .arg("--out")
            .arg(&report),
    );
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let s = &r["summary"];
    assert_eq!(s["houses"], 1, "{r}");
    // Just under what the method reaches here (0.977, 0.993, 0.983 on 2026-12-16): the
    // true map moved by 10 cm scores a free IoU of 0.91–0.94 and fails.
    for (key, min) in [
        ("free_iou", 0.95),
        ("semantic_accuracy", 0.97),
        ("coverage", 0.95),
    ] {
        let v = s[key].as_f64().unwrap();
        assert!(v >= min, "{key} = {v} < {min}\n{table}");
    }
    let shift = &r["houses"][0]["alignment_cells"];
    let off = |i: usize| shift[i].as_i64().unwrap().abs();
    assert!(
        off(0) <= 1 && off(1) <= 1,
        "the map lies {shift} cells off the house"
    );
    // The mapped scene loads as a planner input, with the ROS pair beside it.
    let scene = first_unseen_scene(data.path());
    let map_dir = out.path().join("mapper-eval").join(&scene).join("map");
    let map = TopDownMap::load(&map_dir).unwrap();
    assert_eq!(map.meta.meters_per_pixel, 0.05);
    assert!(std::fs::read(map_dir.join("map.pgm"))
        .unwrap()
        .starts_with(b"P5"));
    let yaml = std::fs::read_to_string(map_dir.join("map.yaml")).unwrap();
    assert!(
        yaml.contains("image: map.pgm") && yaml.contains("resolution: 0.05"),
        "{yaml}"
    );
}

#[test]
fn a_sequence_with_a_missing_depth_image_is_refused_naming_it() {
    let data = tempfile::tempdir().unwrap();
    small_dataset(data.path());
    let work = tempfile::tempdir().unwrap();
    let seq = work.path().join("seq");
    run_ok(
        Command::new(binary("navone-sim"))
            .args([
                "render",
                "--width",
                "32",
                "--height",
                "24",
                "--max-frames",
                "6",
            ])
            .args(["--scene", &first_unseen_scene(data.path()), "--data"])
            .arg(data.path())
            .arg("--out")
            .arg(&seq),
    );
    let depth_list = std::fs::read_to_string(seq.join("depth.txt")).unwrap();
    let third = depth_list
        .lines()
        .filter(|l| !l.starts_with('#'))
        .nth(2)
        .unwrap()
        .split_whitespace()
        .nth(1)
        .unwrap()
        .to_owned();
    std::fs::remove_file(seq.join(&third)).unwrap();
    let out = work.path().join("scene");
    let res = Command::new(binary("navone-mapper"))
        .args(["build", "--seq"])
        .arg(&seq)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains("depth.txt:5") && err.contains(&third) && err.contains("does not exist"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written for a refused sequence");
}

/// Kills the child processes when the test ends, however it ends.
struct Children(Vec<std::process::Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Drives the simulated robot as a controller would, by velocity commands: turns to face
/// `to`, drives there, then turns once round on the spot; the pose it ends at.
fn drive_then_turn_round(
    bus: &navone_ipc::Bus,
    names: &navone_ipc::Names,
    to: [f64; 3],
) -> navone_runtime::Pose {
    use navone_ipc::messages::{now_ns, PoseMsg, VelocityMsg};
    use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
    use std::time::{Duration, Instant};
    let cmd = bus.sender::<VelocityMsg>(&names.velocity()).unwrap();
    let poses = bus.receiver::<PoseMsg>(&names.pose()).unwrap();
    let mut seq = 0;
    let mut send = |v: f64, w: f64| {
        seq += 1;
        let now = now_ns();
        let deadline_ns = now + 200_000_000;
        let c = VelocityMsg {
            stamp_ns: now,
            seq,
            v,
            w,
            deadline_ns,
        };
        cmd.send(c).unwrap();
    };
    let started = Instant::now();
    let (mut arrived, mut turned, mut last_yaw) = (false, 0.0, None::<f64>);
    loop {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the drive took over 60 s"
        );
        std::thread::sleep(Duration::from_millis(50));
        let Some(p) = poses.latest().unwrap().and_then(|m| m.pose()) else {
            continue;
        };
        let (dx, dz) = (to[0] - p.position.x, to[2] - p.position.z);
        arrived |= dx.hypot(dz) < 0.1;
        if !arrived {
            let heading = wrap_angle(yaw_of_direction(dx, dz) - p.yaw());
            let v = if heading.abs() < 0.2 { 0.2 } else { 0.0 };
            send(v, (1.5 * heading).clamp(-0.6, 0.6));
            continue;
        }
        if let Some(y) = last_yaw {
            turned += wrap_angle(p.yaw() - y);
        }
        last_yaw = Some(p.yaw());
        if turned >= std::f64::consts::TAU {
            send(0.0, 0.0);
            return p;
        }
        send(0.0, 0.6);
    }
}

#[test]
fn the_live_mapper_maps_what_the_sim_camera_sees() {
    // After the drive and the turn about 10 000 free cells, 99.9 % of them free in the
    // house (2026-12-17).
    live_mapping(&["--camera", "160x120"], &[], 0.98);
}

#[test]
fn the_live_mapper_maps_from_the_camera_images_alone() {
    // The camera and mapper of configs/explore.ron. About 10 400 free cells, 98.0 % of them
    // free in the house (2026-12-17): the map's cells straddle the house's (whose grid is
    // not on whole cells of the origin), and a foot marks the cell half a cell past it.
    live_mapping(
        &["--camera", "320x240", "--camera-pitch", "45"],
        &["--depth", "multiview"],
        0.97,
    );
}

/// The simulator with a camera (`camera_args`) and the live mapper (with `mapper_args`) as
/// processes; the robot drives, and the map must lie where the house is and call free only
/// what is free (at least the fraction `agreement` of its free cells).
fn live_mapping(camera_args: &[&str], mapper_args: &[&str], agreement: f64) {
    use navone_ipc::messages::FrameHeader;
    use navone_ipc::{Bus, Names};
    use navone_runtime::map::OCC_FREE;
    use std::time::{Duration, Instant};

    let data = tempfile::tempdir().unwrap();
    small_dataset(data.path());
    let layout = DatasetLayout::new(data.path());
    let episodes = EpisodeFile::read(&layout.episodes_file("val_unseen")).unwrap();
    let ep = &episodes.episodes[0];
    let ns = format!("live_map_{}_{}", std::process::id(), mapper_args.len());
    let spawn = |cmd: &mut Command| {
        cmd.env("NAVONE_NAMESPACE", &ns)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let _children = Children(vec![
        spawn(
            Command::new(binary("navone-sim"))
                .args(["serve", "--split", "val_unseen"])
                .args(camera_args)
                .args(["--episode", &ep.episode_id.to_string(), "--data"])
                .arg(data.path()),
        ),
        spawn(
            Command::new(binary("navone-mapper"))
                .args(["serve", "--frames", "--publish-period", "0.3"])
                .args(mapper_args),
        ),
    ]);
    let bus = Bus::new(&format!("{ns}_test")).unwrap();
    let names = Names::new(&ns).unwrap();
    let rx = bus.map_receiver(&names.map()).unwrap();
    let mut mapper = navone_ipc::HeartbeatWatch::new(&bus, &names, "mapper").unwrap();
    // Malformed frames from a foreign publisher: a size that wraps, a payload shorter than
    // the header says, a pose that is not finite. The mapper drops them and goes on.
    let frames = bus.frame_sender(&names.camera(), 4096).unwrap();
    let good = FrameHeader {
        fx: 80.0,
        fy: 80.0,
        cx: 80.0,
        cy: 60.0,
        depth_scale: 5000.0,
        rotation: [0.0, 0.0, 0.0, 1.0],
        width: 16,
        height: 12,
        has_labels: 1,
        ..Default::default()
    };
    let bad = [
        FrameHeader {
            width: u32::MAX,
            height: u32::MAX,
            ..good
        },
        good,
        FrameHeader {
            position: [f64::NAN; 3],
            ..good
        },
    ];
    let started = Instant::now();
    while mapper.last().is_none() {
        mapper.poll().unwrap();
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no mapper heartbeat"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    for (i, h) in bad.into_iter().enumerate() {
        // The second header's payload lacks a byte; the others' sizes do not match at all.
        frames
            .send_with(h, 16 * 12 * 6 - 1, |b| b.fill(i as u8))
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    // The robot drives (to the reference path's first waypoint, then once round on the
    // spot), so the map is made of frames taken from moving poses.
    let end = drive_then_turn_round(&bus, &names, ep.reference_path[1]);
    let driven = end.position - ep.start_pose().unwrap().position;
    assert!(
        driven.norm() > 0.3,
        "the robot moved only {:.2} m",
        driven.norm()
    );
    let after_drive = rx.latest().unwrap().map_or(0, |m| m.unwrap().1);
    let started = Instant::now();
    let map = loop {
        if let Some((map, seq)) = rx.latest().unwrap().map(Result::unwrap) {
            if seq > after_drive {
                break map;
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no map from the live mapper within 60 s of the drive"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    // The floor under the robot is free (footprint clearing), the map lies where the house
    // is (to within one cell), and what it calls free is free in the generated house.
    let truth = TopDownMap::load(&layout.scene_dir(&ep.scene_id)).unwrap();
    let at = map
        .transform()
        .world_to_pixel(end.position.x, end.position.z);
    assert!(map.is_free(at), "the robot's own cell is free");
    let [dr, dc] = navone_mapper::score::alignment(&map, &truth);
    assert!(
        dr.abs() <= 1 && dc.abs() <= 1,
        "the live map lies ({dr}, {dc}) cells off the house"
    );
    let (mut free, mut agree) = (0, 0);
    for r in 0..map.height() {
        for c in 0..map.width() {
            if map.occ.get_pixel(c, r).0[0] != OCC_FREE {
                continue;
            }
            let w = map
                .transform()
                .pixel_center_to_world(navone_runtime::Pixel::new(r as i64, c as i64));
            free += 1;
            agree += truth.is_free(truth.transform().world_to_pixel(w.x, w.y)) as usize;
        }
    }
    assert!(free > 4000, "only {free} free cells mapped");
    mapper.poll().unwrap();
    let (_, beat) = mapper.last().unwrap();
    assert_eq!(beat.rejected, 3, "{beat:?}");
    assert_eq!(beat.rejected_by[0].channel(), "camera");
    assert!(
        agree as f64 >= agreement * free as f64,
        "{agree} of {free} mapped free cells are free in the house"
    );
}
