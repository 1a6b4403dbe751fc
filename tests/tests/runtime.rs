//! The loop as a user runs it: `navone-supervisor` launching the real mapper, planner
//! (NavOne with the shipped checkpoint), controller and simulated robot as processes that
//! talk over iceoryx2.

use navone_runtime::DatasetLayout;
use navone_tests::{
    binary, dataset, episode_ids, mission_of_batch_episode, namespace, navone_episodes,
    one_mission_at_a_time, report, run_ok, show, workspace, Launch, Running,
};
use serde_json::Value;
use std::path::Path;

fn assert_reached(r: &Value, what: &str) {
    assert_eq!(r["result"], "reached", "{what}: {}", r["reason"]);
    assert!(r["goal_distance_m"].as_f64().unwrap() <= 3.0);
    assert_eq!(
        r["collision_samples"], 0,
        "{what}: the robot touched an obstacle"
    );
    assert!(!r["plans"].as_array().unwrap().is_empty());
}

/// Distance from `p` to a polyline of `[x, z]` JSON points.
fn distance_to_polyline(p: [f64; 2], pts: &[Value]) -> f64 {
    let pt = |v: &Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
    let seg = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dz * dz;
        let t = if len2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dz)
    };
    match pts {
        [one] => seg(pt(one), pt(one)),
        _ => pts
            .windows(2)
            .map(|w| seg(pt(&w[0]), pt(&w[1])))
            .fold(f64::INFINITY, f64::min),
    }
}

/// The controller replayed along a run's recording with the live node's settings gives the
/// commands the node sent (all but a few, where a map or pose came in while it stepped):
/// what a run recorded is enough to look into what the controller did offline.
fn assert_replay_commands_as_recorded(bag: &Path) {
    let config = workspace().join("configs/controller.ron");
    let stdout = run_ok(
        std::process::Command::new(binary("navone-controller"))
            .args(["replay", "--bag"])
            .arg(bag)
            .arg("--config")
            .arg(config),
    );
    let last = stdout.lines().last().unwrap_or_default();
    // "replayed N commands (H held, not stepped): S of T as recorded, D otherwise…"
    let numbers: Vec<usize> = last
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let [commands, _, same, stepped, ..] = numbers[..] else {
        panic!("replay's summary reads {last:?}");
    };
    assert!(commands > 50, "{last}");
    assert!(same as f64 >= 0.98 * stepped as f64, "{last}");
}

#[test]
fn the_sim_loop_reaches_the_goal_of_a_val_unseen_episode() {
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = Launch::new(&namespace("e2e_reach"), &navone_episodes()[0], &out)
        .start()
        .wait();
    assert!(o.status.success(), "{}", show(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("mission reached"));
    let r = report(&out);
    assert_reached(&r, "plain run");
    assert!(r["driven_length_m"].as_f64().unwrap() > 1.0);
    assert_eq!(r["restarts"], 0);
    assert!(r["recording"]["complete"] == true, "{}", r["recording"]);
    assert!(out.join("run.png").exists());
    assert!(out.join("run/run_0.mcap").exists() && out.join("run/metadata.yaml").exists());
    assert_replay_commands_as_recorded(&out.join("run"));
    // Every node logged into its own file, in plain text, every line through `tracing`
    // (iceoryx2's own messages included) and without iceoryx2's defaults notice.
    for n in ["mapper", "sim", "planner", "controller"] {
        let log = std::fs::read_to_string(out.join("logs").join(format!("{n}.log"))).unwrap();
        assert!(
            !log.contains('\u{1b}'),
            "{n}.log holds terminal colour codes"
        );
        assert!(
            !log.contains("No config file was loaded") && !log.contains("[W]"),
            "{n}.log holds iceoryx2's console output:\n{log}"
        );
    }
}

#[test]
fn a_push_off_the_path_fires_the_cross_track_trigger_and_the_goal_is_still_reached() {
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut launch = Launch::new(&namespace("e2e_drift"), &navone_episodes()[1], &out);
    launch.sim_args = ["--push", "2.0,0.8", "--yaw-drift", "0.05"]
        .map(String::from)
        .to_vec();
    launch.replan =
        "(trigger: CrossTrack(max_m: 0.25, dwell_s: 0.3), kind: reextract, cooldown_s: 1.0)".into();
    let o = launch.start().wait();
    assert!(o.status.success(), "{}", show(&o));
    let r = report(&out);
    assert_reached(&r, "pushed run");
    let replans = r["replans"].as_array().unwrap();
    let answered: Vec<&Value> = replans
        .iter()
        .filter(|p| p["trigger"] == "cross_track" && p["kind"] == "reextract")
        .filter(|p| p["latency_ms"].is_number())
        .collect();
    assert!(
        !answered.is_empty(),
        "no answered cross-track replan: {replans:?}"
    );
    // Measured here, not taken from the controller: where the supervisor saw the robot when
    // it asked, against the plan it was following then.
    let plans = r["plans"].as_array().unwrap();
    for rp in &answered {
        let at = rp["at_s"].as_f64().unwrap();
        let followed = plans
            .iter()
            .rev()
            .find(|p| p["at_s"].as_f64().unwrap() <= at)
            .expect("a plan before the replan");
        let xz = rp["robot_xz"].as_array().expect("robot position recorded");
        let d = distance_to_polyline(
            [xz[0].as_f64().unwrap(), xz[1].as_f64().unwrap()],
            followed["waypoints"].as_array().unwrap(),
        );
        assert!(d > 0.25, "replan {} asked {d:.3} m from the plan", rp["id"]);
        // The controller acts on a new plan when it arrives, not at its next 20 Hz tick.
        let gap = rp["controller_ms"].as_f64().unwrap() - rp["latency_ms"].as_f64().unwrap();
        assert!(
            gap < 25.0,
            "replan {}: the controller took {gap:.1} ms",
            rp["id"]
        );
    }
    let kinds: Vec<&str> = plans.iter().map(|p| p["kind"].as_str().unwrap()).collect();
    assert!(kinds.contains(&"reextract"), "plans: {kinds:?}");
}

#[test]
fn bad_configs_are_refused_before_anything_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let good = Launch::new(&namespace("e2e_bad"), &navone_episodes()[0], &out).text();
    let refused = |name: &str, text: String| {
        let cfg = tmp.path().join(name);
        std::fs::write(&cfg, text).unwrap();
        let o = Running::supervisor(&cfg).wait();
        assert_eq!(o.status.code(), Some(78), "{}", show(&o));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    // An unknown field: file, line and field named.
    let err = refused(
        "typo.ron",
        good.replace("mission_timeout_s", "mision_timeout_s"),
    );
    assert!(
        err.contains("typo.ron:5:") && err.contains("mision_timeout_s"),
        "{err}"
    );
    // A binary that does not exist: the node and the command named.
    let err = refused(
        "missing.ron",
        good.replace("{bin}/navone-mapper", "{bin}/navone-mapperr"),
    );
    assert!(
        err.contains("node mapper") && err.contains("navone-mapperr"),
        "{err}"
    );
    // A node named otherwise than its binary announces itself.
    let err = refused(
        "named.ron",
        good.replace(r#"(name: "planner""#, r#"(name: "planr""#),
    );
    assert!(
        err.contains(r#"is "planr""#) && err.contains("planner"),
        "{err}"
    );
    // A folder a node argument names that is not there (as configs/robot.ron on a machine
    // without maps/building).
    let err = refused(
        "folder.ron",
        good.replace(r#""--scene", "{scene}""#, r#""--scene", "maps/building""#),
    );
    assert!(
        err.contains("node mapper") && err.contains("--scene maps/building"),
        "{err}"
    );
    // A real-time priority SCHED_FIFO does not have.
    let err = refused(
        "realtime.ron",
        good.replace(
            r#"(name: "controller","#,
            r#"(name: "controller", realtime_priority: Some(0),"#,
        ),
    );
    assert!(
        err.contains("node controller")
            && err.contains("realtime_priority")
            && err.contains("1 to 99"),
        "{err}"
    );
    assert!(
        !out.exists(),
        "something was started: {} exists",
        out.display()
    );
}

#[test]
fn two_loops_in_two_namespaces_run_at_once_without_interference() {
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let ids = navone_episodes();
    let layout = DatasetLayout::new(dataset());
    let runs: Vec<(std::path::PathBuf, Running, String)> = ["e2e_ns_a", "e2e_ns_b"]
        .iter()
        .zip([&ids[2], &ids[3]])
        .map(|(ns, ep)| {
            let out = tmp.path().join(ns);
            let running = Launch::new(&namespace(ns), ep, &out).start();
            (out, running, ep.clone())
        })
        .collect();
    for (out, running, ep) in runs {
        let o = running.wait();
        assert!(o.status.success(), "{}", show(&o));
        let r = report(Path::new(&out));
        assert_reached(&r, &format!("loop of episode {ep}"));
        // Each loop drove its own robot: its path starts at its own episode's start.
        let start = layout.episode("val_unseen", &ep).unwrap().start_position;
        let p0 = &r["driven_path"][0];
        let d = (p0[0].as_f64().unwrap() - start[0]).hypot(p0[1].as_f64().unwrap() - start[2]);
        assert!(
            d < 0.2,
            "episode {ep}: driven path starts {d} m from its start"
        );
    }
}

#[test]
fn a_closed_loop_batch_scores_the_paths_the_robot_drove() {
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("batch");
    let launch = Launch::new(&namespace("batch"), &navone_episodes()[0], &out);
    let cfg = out.with_extension("ron");
    std::fs::write(&cfg, launch.text()).unwrap();
    let supervisor = || {
        let mut c = std::process::Command::new(binary("navone-supervisor"));
        c.arg(&cfg);
        c
    };
    // A range past the split's end is refused before any mission, naming the split's size.
    let o = supervisor()
        .args(["--episodes", "val_unseen:0-99999"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("positions 0-"), "{err}");

    let batch = tmp.path().join("batch.json");
    run_ok(
        supervisor()
            .args(["--episodes", "val_unseen:0-1", "--report"])
            .arg(&batch),
    );
    let r: Value = serde_json::from_slice(&std::fs::read(&batch).unwrap()).unwrap();
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(
        (r["summary"]["episodes"].as_u64(), episodes.len()),
        (Some(2), 2)
    );
    let ids = episode_ids(dataset(), "val_unseen");
    for (e, id) in episodes.iter().zip(&ids) {
        assert_eq!(&e["episode_id"], id);
        // Scored where the robot stopped: the mission's own final distance to the goal.
        mission_of_batch_episode(e);
        let ne = e["navigation_error"].as_f64().unwrap();
        assert_eq!(e["success"].as_bool().unwrap(), ne <= 3.0);
        assert!(e["trajectory_length"].as_f64().unwrap() > 0.5, "{e}");
    }
    let sr = episodes.iter().filter(|e| e["success"] == true).count() as f64 / 2.0;
    assert_eq!(r["summary"]["sr"].as_f64(), Some(sr));
    // The first plan's latency, per episode and over the batch.
    let first: Vec<f64> = episodes
        .iter()
        .map(|e| e["first_plan_ms"].as_f64().expect("every mission plans"))
        .collect();
    assert!(
        first.iter().all(|&ms| ms > 0.0 && ms < 10_000.0),
        "{first:?}"
    );
    let summary = &r["summary"]["first_plan_ms"];
    assert_eq!(summary["count"].as_u64(), Some(2), "{summary}");
    assert_eq!(summary["max"].as_f64(), Some(first[0].max(first[1])));
}
