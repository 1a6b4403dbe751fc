//! The ROS 2 bridge from the outside, against an independent ROS 2 peer: Eclipse Cyclone
//! DDS's Python binding (`tests/ros2/base.py`, in the project's Python environment) plays a
//! unicycle robot base with drifting odometry and a localiser. The loop (mapper, NavOne
//! planner, DWA controller and `navone-ros2`, no simulated robot) drives it over DDS, inside
//! a private network namespace so that no discovery traffic leaves the machine.

use navone_recording::zup;
use navone_runtime::{DatasetLayout, Pixel, TopDownMap};
use navone_tests::*;
use std::path::Path;
use std::process::Command;

/// The loop of the main job with the ROS 2 bridge in place of the simulated robot.
/// The replan rules of both loops of a comparison.
const REPLAN: &str =
    "(trigger: CrossTrack(max_m: 0.5, dwell_s: 1.0), kind: reextract, cooldown_s: 2.0),
        (trigger: NoProgress(window_s: 15.0, min_m: 0.2), kind: network, cooldown_s: 15.0)";

/// What a serving launch plans on: an episode's house (and its instruction first), or a
/// house alone (instructions only from ROS 2).
enum Source<'a> {
    Episode(&'a str),
    Scene(&'a Path),
}

fn launch_text(ns: &str, source: Source, out: &Path) -> String {
    let root = workspace();
    format!(
        r#"(
    namespace: "{ns}",
    {source}
    out: "{out}",
    serve: true,
    mission_timeout_s: 150.0,
    ready_timeout_s: 60.0,
    nodes: [
        (name: "mapper", command: "{{bin}}/navone-mapper", args: ["serve", "--scene", "{{scene}}"]),
        (name: "planner", command: "{{bin}}/navone-planner",
         args: ["serve", "--planner", "navone", "--checkpoint", "{ckpt}"],
         env: {{"RAYON_NUM_THREADS": "2"}}, max_restarts: 3),
        (name: "controller", command: "{{bin}}/navone-controller", args: ["serve", "--config", "{controller}"]),
        (name: "ros2", command: "{{bin}}/navone-ros2", args: ["serve", "--config", "{bridge}"]),
    ],
    replan: [{REPLAN}],
)"#,
        source = match source {
            Source::Episode(id) => format!(
                r#"episode: Some((data: "{}", split: "val_unseen", id: "{id}")),"#,
                dataset().display()
            ),
            Source::Scene(dir) => format!(r#"scene: Some("{}"),"#, dir.display()),
        },
        out = out.display(),
        ckpt = root.join("models/navone-tiny.safetensors").display(),
        controller = root.join("configs/controller.ron").display(),
        bridge = root.join("configs/ros2.ron").display(),
    )
}

/// Runs the peer in a private network namespace (loopback up, multicast routed on it) with
/// `args` (its mode first, then what that mode needs) and the supervisor on `cfg` it starts,
/// and returns what it measured.
fn peer(py: &str, cfg: &Path, out: &Path, args: &[String]) -> serde_json::Value {
    std::fs::create_dir_all(out).unwrap();
    let root = workspace();
    let user_ns = if unsafe { libc::geteuid() } == 0 {
        "-n"
    } else {
        "-rn"
    };
    let o = Command::new("unshare")
        .arg(user_ns)
        .args([
            "sh",
            "-c",
            "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$@\"",
            "netns",
        ])
        .arg(py)
        .arg(root.join("tests/ros2/base.py"))
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--")
        .arg(binary("navone-supervisor"))
        .arg(cfg)
        .env("ROS_DOMAIN_ID", "42")
        .env("RUST_LOG", "info")
        .current_dir(root.join("tests/ros2"))
        .output()
        .expect("unshare starts");
    let mode = &args[1];
    let log =
        std::fs::read_to_string(out.join(format!("supervisor-{mode}.log"))).unwrap_or_default();
    assert!(
        o.status.success(),
        "the peer failed:\n{}\nsupervisor:\n{log}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {stdout}\nsupervisor:\n{log}"))
}

/// Each cell of the grid the peer received (`info` and its cells, 0 free, 100 occupied,
/// 255 unknown) as the loop's world point of its centre, placed by the grid's origin,
/// orientation and resolution, with its value.
fn grid_cells(info: &serde_json::Value, cells: &[u8]) -> Vec<([f64; 3], u8)> {
    assert_eq!(info["frame"], "map");
    let (w, h) = (
        info["width"].as_u64().unwrap() as usize,
        info["height"].as_u64().unwrap() as usize,
    );
    assert_eq!(cells.len(), w * h);
    let s = info["resolution"].as_f64().unwrap();
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (o, q) = (numbers(&info["origin"]), numbers(&info["origin_q"]));
    let yaw = 2.0 * q[2].atan2(q[3]);
    let mut out = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let (gx, gy) = ((i as f64 + 0.5) * s, (j as f64 + 0.5) * s);
            let x = o[0] + yaw.cos() * gx - yaw.sin() * gy;
            let y = o[1] + yaw.sin() * gx + yaw.cos() * gy;
            out.push((zup::point_back([x, y, 0.0]), cells[j * w + i]));
        }
    }
    out
}

/// Every cell of the grid the peer received holds the scene's occupancy at its place, and
/// the grid's resolution is the scene's.
fn assert_map_matches(info: &serde_json::Value, cells: &[u8], map: &TopDownMap) {
    let s = info["resolution"].as_f64().unwrap();
    assert!((s - map.meta.meters_per_pixel).abs() < 1e-6, "{info}");
    let (mut free, mut wrong) = (0, 0);
    let all = grid_cells(info, cells);
    for (p, cell) in &all {
        let px: Pixel = map.transform().world_to_pixel(p[0], p[2]);
        let want = match map.is_free(px) {
            true => 0u8,
            false => 100,
        };
        free += usize::from(want == 0);
        wrong += usize::from(*cell != want);
    }
    assert!(free > 1000, "{free} free cells");
    assert_eq!(
        wrong,
        0,
        "{wrong} of {} cells disagree with the scene",
        all.len()
    );
}

#[test]
fn a_ros2_base_is_driven_instruction_after_instruction_over_dds_and_stopped_on_every_fault() {
    let py = python();
    let _one = one_mission_at_a_time();
    let ids = navone_episodes();
    let id = ids.last().unwrap();
    let layout = DatasetLayout::new(dataset());
    let episode = layout.episode("val_unseen", id).unwrap();
    // The next instruction: another solved episode's in the same house.
    let next = ids
        .iter()
        .rev()
        .map(|i| layout.episode("val_unseen", i).unwrap())
        .find(|e| e.scene_id == episode.scene_id && e.episode_id != episode.episode_id)
        .unwrap_or_else(|| episode.clone());
    let map = TopDownMap::load(&layout.scene_dir(&episode.scene_id)).unwrap();
    let start = episode.start_pose().unwrap();
    let p = zup::point(start.position_xyz());
    // Yaw is positive to the left in both frames (zup's tests).
    let start_ros = [p[0], p[1], start.yaw()];
    let texts = [
        episode.instruction.instruction_text.as_str(),
        next.instruction.instruction_text.as_str(),
    ];
    let tmp = tempfile::tempdir().unwrap();

    let ns = namespace("ros2");
    let cfg = tmp.path().join("ros2.ron");
    std::fs::write(
        &cfg,
        launch_text(&ns, Source::Episode(id), &tmp.path().join("run")),
    )
    .unwrap();
    let args = |mode: &str, ns: &str| {
        let mut a: Vec<String> = ["--mode", mode, "--namespace", ns].map(String::from).into();
        a.extend(["--instruction", texts[0], "--next-instruction", texts[1]].map(String::from));
        a.push("--start".into());
        a.extend(start_ros.map(|v| v.to_string()));
        // The goal pose: back where the first mission started.
        a.push("--goal-pose".into());
        a.extend(start_ros[..2].iter().map(|v| v.to_string()));
        a
    };
    let r = peer(&py, &cfg, &tmp.path().join("peer"), &args("drive", &ns));
    eprintln!("drive: {r}");
    assert_eq!(r["driving"], true, "{r}");
    let cells = std::fs::read(tmp.path().join("peer/map.bin")).unwrap();
    assert_map_matches(&r["map"], &cells, &map);
    // Faults on the way.
    let silence = r["silence_zero_s"]
        .as_f64()
        .expect("a zero Twist after odometry fell silent");
    assert!(
        silence <= 0.7,
        "zero Twist {silence:.3} s after odometry stopped: {r}"
    );
    assert_eq!(r["resumed"], true, "driving resumed with odometry: {r}");
    assert_eq!(r["alive_after_bad"], true, "{r}");
    assert_eq!(
        r["moving_during_bad"], true,
        "bad odometry between good ones stops nothing: {r}"
    );
    // The instruction sent again over ROS 2 replaced the mission, was planned and driven, and
    // reached the episode's goal.
    assert!(r["plans_after_instruction"].as_u64().unwrap() >= 1, "{r}");
    let after = strings(&r["states_after_instruction"]);
    assert!(
        after.starts_with(&["planning", "driving"]),
        "{after:?}: {r}"
    );
    assert_eq!(r["first_reached"]["state"], "reached", "{r}");
    // `reached` is the supervisor's judgement, not the controller's arrival: a client that
    // sends the next instruction on it ends no mission early (the mission list below).
    assert!(
        r["first_reached"]["reason"]
            .as_str()
            .unwrap()
            .starts_with("the controller reached the plan's goal"),
        "{r}"
    );
    assert_eq!(r["first_reached"]["localised"], true, "{r}");
    assert_eq!(r["alive_after_reached"], true, "the launch serves on: {r}");
    let goal = zup::point(episode.goal_position());
    let end = &r["pose_at_first_reached"];
    let off = (end[0].as_f64().unwrap() - goal[0]).hypot(end[1].as_f64().unwrap() - goal[1]);
    assert!(off < 3.0, "the base stopped {off:.2} m from the goal: {r}");
    // The next instruction in the same launch, then SIGINT.
    let next_states = strings(&r["states_after_next"]);
    assert!(
        next_states.starts_with(&["planning", "driving"]),
        "{next_states:?}: {r}"
    );
    assert_eq!(r["next_status"]["state"], "reached", "{r}");
    assert_eq!(r["next_status"]["instruction"], texts[1], "{r}");
    // The goal pose: planned without words, driven, reached where it was.
    assert_eq!(r["goal_status"]["state"], "reached", "{r}");
    let off = r["goal_pose_distance_m"].as_f64().unwrap();
    assert!(
        off < 0.5,
        "the base stopped {off:.2} m from the goal pose: {r}"
    );
    assert_eq!(
        r["moving_while_waiting"], false,
        "the robot holds between missions: {r}"
    );
    assert_eq!(
        r["supervisor_exit"], 0,
        "SIGINT ends a serving launch well: {r}"
    );
    assert_eq!(r["last_cmd"], serde_json::json!([0.0, 0.0]), "{r}");
    let report = report(&tmp.path().join("run"));
    assert_eq!(report["result"], "served", "{report}");
    let odom = report["rejected_messages"]["ros2"]["by_channel"]["odom"]
        .as_u64()
        .unwrap_or(0);
    let bad = r["bad_sent"].as_u64().unwrap();
    assert!(
        odom >= bad * 9 / 10 && odom <= bad,
        "{odom} of {bad} bad odometry messages counted: {report}"
    );

    let missions: Vec<&str> = report["missions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["result"].as_str().unwrap())
        .collect();
    assert_eq!(
        missions,
        ["replaced", "reached", "reached", "reached"],
        "{report}"
    );
    let last = &report["missions"][3];
    assert!(
        last["instruction"].as_str().unwrap().starts_with("go to ("),
        "{last}"
    );
    let lat = &r["latency_ms"];
    eprintln!(
        "cmd_vel after the newest odometry: p50 {} ms, p99 {} ms over {} commands; \
         odometry stamp to pose at the supervisor (last mission): {}",
        lat["p50"], lat["p99"], lat["n"], report["latencies"]["pose_age_ms"]
    );

    let ns = namespace("ros2_kill");
    let cfg = tmp.path().join("ros2-kill.ron");
    std::fs::write(
        &cfg,
        launch_text(&ns, Source::Episode(id), &tmp.path().join("kill")),
    )
    .unwrap();
    let r = peer(&py, &cfg, &tmp.path().join("peer-kill"), &args("kill", &ns));
    eprintln!("kill: {r}");
    assert_eq!(r["driving"], true, "{r}");
    let paused = r["zero_after_pause_s"]
        .as_f64()
        .expect("a zero Twist while the supervisor was paused");
    assert!(
        paused <= 0.7,
        "zero Twist {paused:.3} s after SIGSTOP of the supervisor: {r}"
    );
    assert_eq!(r["moving_while_paused"], false, "{r}");
    assert_eq!(
        r["nodes_while_paused"], 4,
        "the four nodes wait for it: {r}"
    );
    assert_eq!(
        r["resumed_after_pause"], true,
        "driving resumed after SIGCONT: {r}"
    );
    assert_eq!(
        r["alive_after_pause"], true,
        "the mission goes on after SIGCONT: {r}"
    );
    let zero = r["zero_after_kill_s"]
        .as_f64()
        .expect("a zero Twist after the supervisor died");
    assert!(
        zero <= 0.7,
        "zero Twist {zero:.3} s after SIGKILL of the supervisor: {r}"
    );
    assert_eq!(r["last_cmd"], serde_json::json!([0.0, 0.0]), "{r}");
    assert_eq!(
        r["nodes_left"],
        serde_json::json!([]),
        "every node gone 2 s after: {r}"
    );
}

fn strings(v: &serde_json::Value) -> Vec<&str> {
    v.as_array()
        .unwrap()
        .iter()
        .filter_map(|s| s.as_str())
        .collect()
}

/// The house's first `n` `val_unseen` episodes, which must lie at consecutive positions of
/// the split (a batch takes a range), and the first one's position.
fn episodes_of_first_house(n: usize) -> (usize, Vec<navone_runtime::Episode>) {
    let layout = DatasetLayout::new(dataset());
    let all: Vec<_> = episode_ids(dataset(), "val_unseen")
        .iter()
        .map(|id| layout.episode("val_unseen", id).unwrap())
        .collect();
    let scene = &all[0].scene_id;
    let at: Vec<usize> = (0..all.len())
        .filter(|&i| &all[i].scene_id == scene)
        .take(n)
        .collect();
    assert_eq!(
        at,
        (at[0]..at[0] + n).collect::<Vec<_>>(),
        "not consecutive"
    );
    (at[0], at.iter().map(|&i| all[i].clone()).collect())
}

#[test]
fn the_reached_goal_rate_over_dds_is_the_simulated_loops_on_the_same_episodes() {
    // Four in CI; NAVONE_DDS_EPISODES=N for a larger comparison.
    let n: usize = std::env::var("NAVONE_DDS_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let py = python();
    let _one = one_mission_at_a_time();
    let (first, episodes) = episodes_of_first_house(n);
    let tmp = tempfile::tempdir().unwrap();

    // The simulated loop: a closed-loop batch over the same episodes.
    let first_id = episodes[0].episode_id.to_string();
    let mut sim = Launch::new(&namespace("ros2_sim"), &first_id, &tmp.path().join("sim"));
    sim.replan = REPLAN.into();
    let cfg = tmp.path().join("sim.ron");
    std::fs::write(&cfg, sim.text()).unwrap();
    let batch = tmp.path().join("batch.json");
    run_ok(
        Command::new(binary("navone-supervisor"))
            .arg(&cfg)
            .args([
                "--episodes",
                &format!("val_unseen:{first}-{}", first + n - 1),
                "--report",
            ])
            .arg(&batch),
    );
    let b: serde_json::Value = serde_json::from_slice(&std::fs::read(&batch).unwrap()).unwrap();
    let in_sim: Vec<(String, bool, f64)> = b["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let id = e["episode_id"].as_str().unwrap().to_string();
            (
                id,
                e["success"] == true,
                e["navigation_error"].as_f64().unwrap(),
            )
        })
        .collect();

    // Over DDS: one serving launch on the house, the base carried to each start in turn.
    let layout = DatasetLayout::new(dataset());
    let list: Vec<serde_json::Value> = episodes
        .iter()
        .map(|e| {
            let start = e.start_pose().unwrap();
            let p = zup::point(start.position_xyz());
            let g = zup::point(e.goal_position());
            serde_json::json!({
                "id": e.episode_id.to_string(),
                "start": [p[0], p[1], start.yaw()],
                "goal": [g[0], g[1]],
                "instruction": e.instruction.instruction_text,
            })
        })
        .collect();
    let file = tmp.path().join("episodes.json");
    std::fs::write(&file, serde_json::to_string(&list).unwrap()).unwrap();
    let ns = namespace("ros2_eps");
    let cfg = tmp.path().join("dds.ron");
    let scene = layout.scene_dir(&episodes[0].scene_id);
    std::fs::write(
        &cfg,
        launch_text(&ns, Source::Scene(&scene), &tmp.path().join("dds")),
    )
    .unwrap();
    let start = &list[0]["start"];
    let mut args: Vec<String> = ["--mode", "episodes", "--namespace", &ns, "--drift", "0"]
        .map(String::from)
        .into();
    args.extend([
        "--episodes".to_string(),
        file.display().to_string(),
        "--start".into(),
    ]);
    args.extend((0..3).map(|i| start[i].to_string()));
    let r = peer(&py, &cfg, &tmp.path().join("peer-eps"), &args);
    assert_eq!(r["supervisor_exit"], 0, "{r}");
    let over_dds: Vec<(String, bool, f64)> = r["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let d = e["distance_m"].as_f64().unwrap();
            (
                e["id"].as_str().unwrap().to_string(),
                d <= navone_runtime::SUCCESS_DISTANCE_M,
                d,
            )
        })
        .collect();
    for ((id, s, ne), (id2, d, dist)) in in_sim.iter().zip(&over_dds) {
        assert_eq!(id, id2);
        eprintln!("episode {id}: simulated loop {s} ({ne:.2} m), over DDS {d} ({dist:.2} m)");
    }
    let count = |v: &[(String, bool, f64)]| v.iter().filter(|e| e.1).count() as i64;
    let (a, b) = (count(&in_sim), count(&over_dds));
    eprintln!("reached: {a} of {n} in the simulated loop, {b} of {n} over DDS");
    assert!((a - b).abs() <= 1, "{a} against {b}: {r}");
}

/// The camera's frames as the peer sends them: `camera.json` (calibration, the camera's
/// mount on the base, the base's pose in the ROS map at each frame) and each frame's raw
/// `bgr8` and `16UC1` (mm) bytes; from a sequence `navone-sim render` made.
fn camera_frames(seq: &Path, out: &Path) -> usize {
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    use navone_rgbd::{Association, Sequence};
    use navone_runtime::geometry::yaw_of_direction;
    let iso = |t: [f64; 3], q: [f64; 4]| {
        Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
        )
    };
    std::fs::create_dir_all(out).unwrap();
    let s = Sequence::open(seq, Association::default()).unwrap();
    let (mut frames, mut mount) = (Vec::new(), None::<Isometry3<f64>>);
    for i in 0..s.frames.len() {
        let f = s.load(i).unwrap();
        // The base under the camera, facing where it looks.
        let look = f.pose.rotation * nalgebra::Vector3::z();
        let p = f.pose.position;
        let base = navone_runtime::Pose::from_yaw(p.x, 0.0, p.z, yaw_of_direction(look.x, look.z));
        let map_base = iso(
            zup::point(base.position_xyz()),
            zup::orientation(base.rotation_xyzw()),
        );
        let map_optical = iso(
            zup::point(f.pose.position_xyz()),
            zup::optical_orientation(f.pose.rotation_xyzw()),
        );
        let m = map_base.inverse() * map_optical;
        if let Some(first) = mount {
            let d = first.inverse() * m;
            assert!(d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-6);
        }
        mount.get_or_insert(m);
        let [x, y, _] = zup::point(base.position_xyz());
        frames.push([x, y, base.yaw()]);
        let bgr: Vec<u8> = f.rgb.pixels().flat_map(|p| [p[2], p[1], p[0]]).collect();
        let mm: Vec<u8> = f
            .depth
            .iter()
            .flat_map(|d| ((d * 1000.0).round() as u16).to_le_bytes())
            .collect();
        std::fs::write(out.join(format!("{i:05}.bgr")), bgr).unwrap();
        std::fs::write(out.join(format!("{i:05}.depth")), mm).unwrap();
    }
    let (m, c) = (mount.unwrap(), s.camera);
    let q = m.rotation.into_inner();
    let json = serde_json::json!({
        "width": c.width,
        "height": c.height,
        "k": [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        "mount_t": [m.translation.x, m.translation.y, m.translation.z],
        "mount_q": [q.i, q.j, q.k, q.w],
        "frames": frames,
        "rate_hz": 10.0,
        "late_s": 0.04,
    });
    std::fs::write(out.join("camera.json"), json.to_string()).unwrap();
    frames.len()
}

#[test]
fn camera_frames_over_dds_reach_the_live_mapper_and_its_map_covers_what_they_saw() {
    let py = python();
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let layout = DatasetLayout::new(dataset());
    let scene = layout
        .episode("val_unseen", &episode_ids(dataset(), "val_unseen")[0])
        .unwrap()
        .scene_id;
    let seq = tmp.path().join("seq");
    run_ok(
        Command::new(binary("navone-sim"))
            .args([
                "render", "--scene", &scene, "--width", "160", "--height", "120",
            ])
            .args(["--max-frames", "150", "--data"])
            .arg(dataset())
            .arg("--out")
            .arg(&seq),
    );
    let frames = tmp.path().join("frames");
    let n = camera_frames(&seq, &frames);
    // The robot's camera sends no labels: occupancy from its depth alone.
    let mapper_cfg = tmp.path().join("mapper.ron");
    std::fs::write(&mapper_cfg, "(labels: none)").unwrap();
    let ns = namespace("ros2_camera");
    let cfg = tmp.path().join("launch.ron");
    let launch = format!(
        r#"(
    namespace: "{ns}",
    out: "{out}",
    serve: true,
    mission_timeout_s: 60.0,
    ready_timeout_s: 60.0,
    nodes: [
        (name: "mapper", command: "{{bin}}/navone-mapper",
         args: ["serve", "--frames", "--config", "{mapper}", "--publish-period", "0.5"]),
        (name: "ros2", command: "{{bin}}/navone-ros2",
         args: ["serve", "--config", "{bridge}", "--camera"]),
    ],
)"#,
        out = tmp.path().join("run").display(),
        mapper = mapper_cfg.display(),
        bridge = workspace().join("configs/ros2.ron").display(),
    );
    std::fs::write(&cfg, launch).unwrap();
    let mut args: Vec<String> = ["--mode", "camera", "--namespace", &ns, "--frames"]
        .map(String::from)
        .into();
    args.push(frames.display().to_string());
    args.extend(["--start", "0", "0", "0"].map(String::from));
    let r = peer(&py, &cfg, &tmp.path().join("peer"), &args);
    eprintln!(
        "camera: {}",
        serde_json::json!({"status": r["status"], "map": r["map"]})
    );
    assert_eq!(r["bridge_up"], true, "{r}");
    assert_eq!(r["frames_sent"].as_u64(), Some(n as u64), "{r}");
    // Every frame reached the mapper (none refused, none lost), and the map is built.
    assert_eq!(r["status"]["camera_frames"].as_u64(), Some(n as u64), "{r}");
    assert_eq!(r["status"]["rejected"], 0, "{r}");
    assert_eq!(r["supervisor_exit"], 0, "{r}");
    // What the same frames map to offline: the live map over DDS covers it, and what it
    // calls free is free in the house.
    let offline = tmp.path().join("offline");
    run_ok(
        Command::new(binary("navone-mapper"))
            .args(["build", "--seq"])
            .arg(&seq)
            .arg("--config")
            .arg(&mapper_cfg)
            .arg("--out")
            .arg(&offline),
    );
    let offline = TopDownMap::load(&offline).unwrap();
    let truth = TopDownMap::load(&layout.scene_dir(&scene)).unwrap();
    let cells = std::fs::read(tmp.path().join("peer/map.bin")).unwrap();
    let mut live_free = std::collections::HashSet::new();
    let (mut free, mut free_in_house) = (0, 0);
    for (world, cell) in grid_cells(&r["map"], &cells) {
        if cell == 0 {
            free += 1;
            free_in_house +=
                usize::from(truth.is_free(truth.transform().world_to_pixel(world[0], world[2])));
            live_free.insert(offline.transform().world_to_pixel(world[0], world[2]));
        }
    }
    let (mut seen, mut covered) = (0, 0);
    for r in 0..offline.height() as i64 {
        for c in 0..offline.width() as i64 {
            let px = Pixel::new(r, c);
            if offline.is_free(px) {
                seen += 1;
                covered += usize::from(live_free.contains(&px));
            }
        }
    }
    eprintln!("live: {free} free cells, {free_in_house} free in the house; offline: {seen} free, {covered} of them free live");
    assert!(seen > 500, "the frames saw {seen} free cells");
    assert!(
        covered as f64 >= 0.95 * seen as f64,
        "the live map calls free {covered} of the {seen} cells the frames show free"
    );
    assert!(
        free_in_house as f64 >= 0.98 * free as f64,
        "{free_in_house} of the live map's {free} free cells are free in the house"
    );
}
