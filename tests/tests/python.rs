//! The Python package (`python/`) from the outside: its environment made by the project's
//! script, its own tests (the ctypes structures against the Rust messages), and its example
//! on a live loop: it reads the pose and the map, sends an instruction, gets the plan made
//! for it, and returns when the robot has reached the goal.

use navone_runtime::{DatasetLayout, TopDownMap};
use navone_tests::*;
use std::process::Command;

#[test]
fn the_python_client_reads_a_live_loop_and_instructs_it_to_the_goal() {
    let root = workspace();
    let env = run_ok(&mut Command::new(root.join("scripts/python-env.sh")));
    let py = env
        .lines()
        .last()
        .expect("the environment's python")
        .to_string();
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
}
