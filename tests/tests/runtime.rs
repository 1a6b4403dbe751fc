//! The loop as a user runs it: `navone-supervisor` launching the real mapper, planner,
//! controller and simulated robot as processes that talk over iceoryx2.

use navone_runtime::ipc::{Bus, HeartbeatWatch, Names};
use navone_runtime::{DatasetLayout, EpisodeFile};
use navone_tests::{binary, small_dataset};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One small dataset shared by the tests of this file.
fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        small_dataset(d.path());
        d
    })
    .path()
}

fn episode_ids(data: &Path) -> Vec<String> {
    let f = EpisodeFile::read(&DatasetLayout::new(data).episodes_file("val_unseen")).unwrap();
    f.episodes
        .iter()
        .map(|e| e.episode_id.to_string())
        .collect()
}

/// A launch config for the oracle planner on one episode.
fn config(
    ns: &str,
    episode: &str,
    out: &Path,
    sim_args: &str,
    planner_backoff: f64,
    replan: &str,
) -> String {
    let controller = workspace().join("configs/controller.ron");
    format!(
        r#"(
    namespace: "{ns}",
    episode: Some((data: "{data}", split: "val_unseen", id: "{episode}")),
    out: "{out}",
    mission_timeout_s: 150.0,
    ready_timeout_s: 60.0,
    nodes: [
        (name: "mapper", command: "{{bin}}/navone-mapper", args: ["serve", "--scene", "{{scene}}"]),
        (name: "sim", command: "{{bin}}/navone-sim",
         args: ["serve", "--data", "{{data}}", "--split", "{{split}}", "--episode", "{{episode}}"{sim_args}],
         restart: never),
        (name: "planner", command: "{{bin}}/navone-planner",
         args: ["serve", "--planner", "oracle", "--data", "{{data}}", "--split", "{{split}}", "--episode", "{{episode}}"],
         restart: on_failure, max_restarts: 2, backoff_s: {planner_backoff}),
        (name: "controller", command: "{{bin}}/navone-controller", args: ["serve", "--config", "{controller}"]),
    ],
    replan: [{replan}],
)"#,
        data = dataset().display(),
        out = out.display(),
        controller = controller.display(),
    )
}

fn supervisor(cfg: &Path) -> Command {
    let mut c = Command::new(binary("navone-supervisor"));
    c.arg(cfg).env("RUST_LOG", "info");
    c
}

fn report(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("report.json")).expect("report written");
    serde_json::from_str(&text).unwrap()
}

fn show(out: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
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

fn assert_reached(r: &Value, what: &str) {
    assert_eq!(r["result"], "reached", "{what}: {}", r["reason"]);
    assert!(r["goal_distance_m"].as_f64().unwrap() <= 3.0);
    assert_eq!(
        r["collision_samples"], 0,
        "{what}: the robot touched an obstacle"
    );
    assert!(!r["plans"].as_array().unwrap().is_empty());
}

#[test]
fn the_sim_loop_reaches_the_goal_of_a_val_unseen_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let cfg = tmp.path().join("sim.ron");
    let ep = &episode_ids(dataset())[0];
    std::fs::write(&cfg, config("e2e_reach", ep, &out, "", 0.5, "")).unwrap();
    let o = supervisor(&cfg).output().unwrap();
    assert!(o.status.success(), "{}", show(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("mission reached"));
    let r = report(&out);
    assert_reached(&r, "plain run");
    assert!(r["driven_length_m"].as_f64().unwrap() > 1.0);
    assert!(out.join("run.png").exists() && out.join("run.mcap").exists());
    // Every node logged into its own file.
    for n in ["mapper", "sim", "planner", "controller"] {
        assert!(out.join("logs").join(format!("{n}.log")).exists());
    }
}

#[test]
fn a_push_off_the_path_fires_the_cross_track_trigger_and_the_goal_is_still_reached() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let cfg = tmp.path().join("drift.ron");
    let ep = &episode_ids(dataset())[1];
    let rule = "(trigger: CrossTrack(max_m: 0.25, dwell_s: 0.3), kind: reextract, cooldown_s: 1.0)";
    std::fs::write(
        &cfg,
        config(
            "e2e_drift",
            ep,
            &out,
            r#", "--push", "2.0,0.8", "--yaw-drift", "0.05""#,
            0.5,
            rule,
        ),
    )
    .unwrap();
    let o = supervisor(&cfg).output().unwrap();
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
    }
    let kinds: Vec<&str> = r["plans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"reextract"), "plans: {kinds:?}");
}

#[test]
fn a_planner_killed_mid_mission_is_restarted_the_robot_holds_still_and_the_mission_completes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let cfg = tmp.path().join("kill.ron");
    let ns = "e2e_kill";
    let ep = &episode_ids(dataset())[2];
    // A back-off longer than the controller's planner timeout, so the hold shows.
    std::fs::write(&cfg, config(ns, ep, &out, "", 2.0, "")).unwrap();
    let child: Child = supervisor(&cfg).spawn().unwrap();
    let bus = Bus::new("e2e_kill_test").unwrap();
    let names = Names::new(ns).unwrap();
    let mut planner = HeartbeatWatch::new(&bus, &names, "planner").unwrap();
    let plans = bus.receiver(&names.plan()).unwrap();
    let started = Instant::now();
    let mut first_plan = None;
    // Test code, not a control loop: poll until the robot has been driving for a second.
    let pid = loop {
        assert!(
            started.elapsed() < Duration::from_secs(90),
            "no plan within 90 s"
        );
        planner.poll().unwrap();
        if first_plan.is_none() && plans.latest().unwrap().is_some() {
            first_plan = Some(Instant::now());
        }
        if let (Some(t), Some((_, beat))) = (first_plan, planner.last()) {
            if t.elapsed() > Duration::from_secs(1) {
                break beat.pid;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let status = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", show(&o));
    let r = report(&out);
    assert_reached(&r, "run with a killed planner");
    let restarts = r["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    let x = &restarts[0];
    assert_eq!(x["node"], "planner");
    assert!(
        x["ready_again_s"].is_number(),
        "the planner never came back: {x}"
    );
    let held = x["held_after_s"]
        .as_f64()
        .expect("the robot was never held still");
    assert!(held < 1.0, "held only after {held} s");
    assert_eq!(x["max_speed_while_down"].as_f64().unwrap(), 0.0, "{x}");
}

#[test]
fn bad_configs_are_refused_before_anything_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let ep = &episode_ids(dataset())[0];
    let good = config("e2e_bad", ep, &out, "", 0.5, "");
    // An unknown field: file, line and field named.
    let typo = tmp.path().join("typo.ron");
    std::fs::write(&typo, good.replace("mission_timeout_s", "mision_timeout_s")).unwrap();
    let o = supervisor(&typo).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("typo.ron:5:") && err.contains("mision_timeout_s"),
        "{err}"
    );
    // A binary that does not exist: the node and the command named.
    let missing = tmp.path().join("missing.ron");
    std::fs::write(
        &missing,
        good.replace("{bin}/navone-mapper", "{bin}/navone-mapperr"),
    )
    .unwrap();
    let o = supervisor(&missing).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("node mapper") && err.contains("navone-mapperr"),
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
    let tmp = tempfile::tempdir().unwrap();
    let ids = episode_ids(dataset());
    let layout = DatasetLayout::new(dataset());
    let runs: Vec<(PathBuf, Child, String)> = ["e2e_ns_a", "e2e_ns_b"]
        .iter()
        .zip([&ids[3], &ids[6]])
        .map(|(ns, ep)| {
            let out = tmp.path().join(ns);
            let cfg = tmp.path().join(format!("{ns}.ron"));
            std::fs::write(&cfg, config(ns, ep, &out, "", 0.5, "")).unwrap();
            (out, supervisor(&cfg).spawn().unwrap(), ep.clone())
        })
        .collect();
    for (out, child, ep) in runs {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", show(&o));
        let r = report(&out);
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
