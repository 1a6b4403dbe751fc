//! The Python package (`python/`) from the outside: its environment made by the project's
//! script, its own tests (the ctypes structures against the Rust messages), and its example
//! on a live loop: it reads the pose and the map, sends an instruction, gets the plan made
//! for it, and returns when the robot has reached the goal. The loop's recording is then read
//! as a ROS 2 bag, with the environment's rosbags.

use navone_runtime::{DatasetLayout, TopDownMap};
use navone_tests::*;
use std::process::Command;

#[test]
fn the_python_client_reads_a_live_loop_and_instructs_it_to_the_goal() {
    let root = workspace();
    let py = python();
    // Run from the workspace root, so that `navone` is the installed package.
    run_ok(
        Command::new(&py)
            .args(["-m", "unittest", "discover", "-s", "python/tests"])
            .current_dir(&root),
    );

    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    // The longest of the solved routes: the client's instruction must reach the planner
    // before the robot, still on the supervisor's first plan, arrives.
    let id = navone_episodes().last().unwrap();
    let layout = DatasetLayout::new(dataset());
    let episode = layout.episode("val_unseen", id).unwrap();
    let map = TopDownMap::load(&layout.scene_dir(&episode.scene_id)).unwrap();
    let launch = Launch::new(&namespace("python"), id, &tmp.path().join("run"));
    let mission = launch.start();
    let client = run_ok(
        Command::new(&py)
            .arg(root.join("python/examples/follow.py"))
            .args([
                "--namespace",
                &launch.namespace,
                "--json",
                "--timeout",
                "120",
            ])
            .args(["--instruction", &episode.instruction.instruction_text]),
    );
    let s: serde_json::Value = serde_json::from_str(client.trim()).expect(&client);
    assert_eq!(s["result"], "reached", "{s}");
    assert_eq!(
        s["plan"]["instruction_id"], s["sent_instruction"],
        "the plan answers the client's instruction: {s}"
    );
    assert!(s["plan"]["waypoints"].as_u64().unwrap() >= 2, "{s}");
    assert_eq!(
        (s["map"]["width"].as_u64(), s["map"]["height"].as_u64()),
        (Some(map.width() as u64), Some(map.height() as u64)),
        "{s}"
    );
    assert!(
        s["rejected"].as_object().unwrap().values().all(|v| v == 0),
        "{s}"
    );
    let goal = episode.goal_position();
    let end = &s["pose"];
    let off = (end[0].as_f64().unwrap() - goal[0]).hypot(end[2].as_f64().unwrap() - goal[2]);
    assert!(off < 3.0, "the robot stopped {off:.2} m from the goal: {s}");
    let o = mission.wait();
    assert!(o.status.success(), "{}", show(&o));
    recording_reads_as_a_ros2_bag(
        &py,
        &tmp.path().join("run"),
        &episode.instruction.instruction_text,
    );
}

/// The mission's recording as ROS 2 tools read it (rosbags: rosbag2's metadata, zstd MCAP,
/// the Humble message definitions) agrees with the mission's report: every pose lies on a
/// free cell of the recorded occupancy grid, the last pose is where the report's driven path
/// ends (turned Z-up), and the instruction is the client's.
fn recording_reads_as_a_ros2_bag(py: &str, out: &std::path::Path, instruction: &str) {
    let summary = run_ok(
        Command::new(py)
            .arg(workspace().join("tests/scripts/read_bag.py"))
            .arg(out.join("run")),
    );
    let b: serde_json::Value = serde_json::from_str(summary.trim()).expect(&summary);
    let counts = b["counts"].as_object().unwrap();
    for (topic, n) in b["metadata_counts"].as_object().unwrap() {
        let read = counts.get(topic).and_then(|c| c.as_u64()).unwrap_or(0);
        assert_eq!(
            n.as_u64(),
            Some(read),
            "{topic}: metadata.yaml against the file"
        );
    }
    for topic in [
        "/pose",
        "/tf",
        "/cmd_vel",
        "/controller_status",
        "/heartbeat",
        "/map",
        "/plan",
    ] {
        assert!(
            counts.get(topic).is_some_and(|n| n.as_u64() > Some(0)),
            "{topic}: {b}"
        );
    }
    assert_eq!(b["instruction"], instruction);
    assert_eq!(
        b["heartbeat_nodes"],
        serde_json::json!(["controller", "mapper", "planner", "sim"])
    );
    let map = &b["map"];
    assert_eq!(map["frame_id"], "map");
    let under: Vec<_> = map["under_poses"].as_array().unwrap().iter().collect();
    assert!(
        under.iter().all(|c| c.as_i64() == Some(0)),
        "poses off free cells: {map}"
    );
    let r = report(out);
    let end = r["driven_path"].as_array().unwrap().last().unwrap();
    let (x, z) = (end[0].as_f64().unwrap(), end[1].as_f64().unwrap());
    let last = b["poses"].as_array().unwrap().last().unwrap();
    let off = (last[0].as_f64().unwrap() + z).hypot(last[1].as_f64().unwrap() + x);
    assert!(
        off < 0.05,
        "last pose {last} against the driven path's end ({x}, {z})"
    );
}
