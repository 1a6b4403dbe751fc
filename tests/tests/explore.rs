//! Explore, map, navigate as a user runs it: `configs/explore.ron` (the shipped config, on a
//! house of the test dataset) explores with the sim camera, the live mapper mapping from its
//! images alone and the frontier planner, saves the map it built, then drives the episode on
//! that map with NavOne: on the test dataset's smallest house it must map most of it and
//! drive to the plan's goal on the map it built.

use navone_runtime::map::OCC_FREE;
use navone_runtime::{DatasetLayout, TopDownMap};
use navone_tests::{
    binary, dataset, episode_ids, mission_of_batch_episode, namespace, one_mission_at_a_time,
    run_ok, show, signal, solved_episodes, workspace, Running,
};
use serde_json::Value;

/// `configs/explore.ron` for episode `id` of `split` of the test dataset, with a test's
/// namespace and output folder and an exploration budget of `budget_s`.
fn explore_config(
    ns: &str,
    (split, id): (&str, &str),
    out: &std::path::Path,
    budget_s: f64,
) -> String {
    let root = workspace();
    let text = std::fs::read_to_string(root.join("configs/explore.ron")).unwrap();
    let swaps = [
        (
            r#"namespace: "explore""#.to_string(),
            format!("namespace: {ns:?}"),
        ),
        (
            r#"data: "out/data", split: "val_unseen", id: "3""#.to_string(),
            format!(r#"data: {:?}, split: {split:?}, id: {id:?}"#, dataset()),
        ),
        (
            r#"out: "out/explore""#.to_string(),
            format!("out: {:?}", out),
        ),
        (
            "budget_s: Some(300.0)".to_string(),
            format!("budget_s: Some({budget_s:.1})"),
        ),
        (
            r#""configs/controller.ron""#.to_string(),
            format!("{:?}", root.join("configs/controller.ron")),
        ),
        (
            r#""configs/body.ron""#.to_string(),
            format!("{:?}", root.join("configs/body.ron")),
        ),
        (
            r#""models/navone-tiny.safetensors""#.to_string(),
            format!("{:?}", root.join("models/navone-tiny.safetensors")),
        ),
    ];
    swaps.iter().fold(text, |t, (from, to)| {
        assert!(
            t.contains(from.as_str()),
            "configs/explore.ron no longer has {from}"
        );
        t.replace(from.as_str(), to)
    })
}

/// The shortest route the shipped checkpoint solves among the `val_seen` episodes (new
/// instructions in houses it was trained in) of the house with the least free floor.
fn episode_in_the_smallest_house() -> String {
    let layout = DatasetLayout::new(dataset());
    let free_cells = |scene: &str| {
        let map = TopDownMap::load(&layout.scene_dir(scene)).unwrap();
        map.occ.pixels().filter(|p| p.0[0] == OCC_FREE).count()
    };
    let solved = solved_episodes("val_seen");
    // Each house once (its map is read from disk), not once per episode.
    let houses: std::collections::BTreeSet<&String> = solved.iter().map(|s| &s.scene_id).collect();
    let smallest = houses
        .into_iter()
        .min_by_key(|scene| free_cells(scene))
        .expect("the shipped checkpoint solves no val_seen episode of the test dataset");
    let ep = solved.iter().find(|s| &s.scene_id == smallest).unwrap();
    ep.id.clone()
}

/// How the explore phase in `out` went, for a failure's message: why it ended, the
/// planner's last word on it, the replan requests by reason, and what the mapper dropped.
fn how_exploration_went(out: &std::path::Path) -> String {
    let read = |p: &str| std::fs::read_to_string(out.join(p)).unwrap_or_default();
    let phase: Value = serde_json::from_str(&read("explore/report.json")).unwrap_or_default();
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    for r in phase["replans"].as_array().into_iter().flatten() {
        *reasons.entry(r["trigger"].to_string()).or_default() += 1;
    }
    let last = |log: &str, what: &str| {
        read(log)
            .lines()
            .rfind(|l| l.contains(what))
            .unwrap_or("(none)")
            .to_string()
    };
    format!(
        "explore phase: {} ({}); replans by reason {reasons:?}; planner: {}; mapper: {}",
        phase["result"],
        phase["reason"],
        last("explore/logs/planner.log", "exploration over"),
        last("explore/logs/mapper.log", "dropped"),
    )
}

#[test]
fn a_mission_explores_maps_with_the_camera_and_navigates_on_its_own_map() {
    let _one = one_mission_at_a_time();
    let ep = episode_in_the_smallest_house();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let cfg = tmp.path().join("explore.ron");
    let text = explore_config(&namespace("explore"), ("val_seen", &ep), &out, 200.0);
    std::fs::write(&cfg, text).unwrap();
    let o = Running::supervisor(&cfg).wait();
    let r: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    // Both phases ran, in order; exploration ended well (done or out of budget).
    let phases = r["phases"].as_array().expect("a report of phases");
    let names: Vec<&str> = phases.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["explore", "navigate"], "{}", show(&o));
    assert_eq!(phases[0]["result"], "explored", "{}", phases[0]["reason"]);
    let e = &r["exploration"];
    assert!(e["path_length_m"].as_f64().unwrap() > 2.0, "{e}");
    assert!(e["targets"].as_u64().unwrap() >= 3, "{e}");
    // The map the robot built from its camera lies where the house is (to within a cell:
    // the house's grid is not on whole cells of the origin, and runs have come out (0, 0),
    // (1, 0) and (0, 1)) and names what it saw rightly (the issue's 0.85: since the live
    // mapper keeps the furniture tops its stereo matches, 0.88-0.91 offline on the main
    // job's and the default dataset's unseen houses, 0.97 before); navigation ran on it.
    let m = &r["map"];
    let off: Vec<i64> = m["alignment_cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert!(off.iter().all(|d| d.abs() <= 1), "{m}");
    assert!(m["semantic_accuracy"].as_f64().unwrap() >= 0.85, "{m}");
    for f in [
        "occ.png", "sem.png", "rgb.png", "map.ron", "map.pgm", "map.yaml",
    ] {
        assert!(out.join("map").join(f).exists(), "no {f} in the built map");
    }
    // Where it disagrees with the house, drawn and measured.
    assert!(out.join("map_vs_house.png").exists(), "no map_vs_house.png");
    let unseen = m["free_unseen_m2"].as_f64().unwrap();
    assert!(m["free_as_obstacle_m2"].as_f64().is_some(), "{m}");
    let coverage = m["coverage"].as_f64().unwrap();
    assert_eq!(unseen > 0.0, coverage < 1.0, "{m}");
    // …from the camera's images alone (the shipped config's `--depth multiview`).
    let explore_log = std::fs::read_to_string(out.join("explore/logs/mapper.log")).unwrap();
    assert!(
        explore_log.contains("; multiview: ") && !explore_log.contains("; multiview: 0 frames"),
        "{explore_log}"
    );
    let nav_log = std::fs::read_to_string(out.join("navigate/logs/mapper.log")).unwrap();
    assert!(
        nav_log.contains(&*out.join("map").to_string_lossy()),
        "{nav_log}"
    );
    // 200 s see most of this house (95-99 % in three runs) and map it well (free IoU
    // 0.92-0.95), and the robot drives on its own map to the goal the network puts there.
    // That the goal is the episode's (within 3 m) is not asserted: on the built map the
    // network's goal was 0.66 m off in one run of the same mission and 5.27 m off in
    // another (docs/exploring.md); neither phase touched anything.
    let reason = r["reason"].as_str().unwrap();
    assert!(
        reason.starts_with("the controller reached the plan's goal"),
        "{reason}: exploration {e}, map {m}, {}; {}",
        how_exploration_went(&out),
        show(&o)
    );
    let story = how_exploration_went(&out);
    assert!(m["free_iou"].as_f64().unwrap() >= 0.8, "{m}; {story}");
    assert!(e["coverage"].as_f64().unwrap() >= 0.8, "{e}; {story}");
    // The simulator checks the footprint against the true house (the supervisor's own
    // count is against the map it is sent, in exploration a map still being made).
    for phase in ["explore", "navigate"] {
        let log = std::fs::read_to_string(out.join(phase).join("logs/sim.log")).unwrap();
        assert!(
            log.contains(", 0 steps in collision"),
            "{phase}: the robot touched an obstacle: {}",
            log.lines()
                .find(|l| l.contains("steps in collision"))
                .unwrap_or("(no count in the log)")
        );
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("explored:") && stdout.contains("built map:"),
        "{stdout}"
    );
}

#[test]
fn a_batch_explores_each_house_once_and_runs_its_episodes_on_that_map() {
    let _one = one_mission_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("batch");
    let cfg = tmp.path().join("explore.ron");
    let ids = episode_ids(dataset(), "val_unseen");
    let text = explore_config(&namespace("xbatch"), ("val_unseen", &ids[0]), &out, 45.0);
    std::fs::write(&cfg, text).unwrap();
    let report = tmp.path().join("batch.json");
    let stdout = run_ok(
        std::process::Command::new(binary("navone-supervisor"))
            .arg(&cfg)
            .args(["--episodes", "val_unseen:0-2", "--report"])
            .arg(&report),
    );
    let r: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    // The test dataset's val_unseen split is one house: explored once, from the first
    // episode's start, and its map scored.
    let houses = r["houses"].as_array().expect("houses in the batch report");
    assert_eq!(houses.len(), 1, "{}", r["houses"]);
    let house = &houses[0];
    assert_eq!(house["result"], "explored", "{house}");
    assert_eq!(house["explored_from"], ids[0].as_str());
    assert!(house["map"]["free_iou"].as_f64().unwrap() > 0.2, "{house}");
    let built = std::path::PathBuf::from(house["map_dir"].as_str().unwrap());
    let explores = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("explore_")
        })
        .count();
    assert_eq!(explores, 1, "one exploration for the house");
    // Every episode navigated (and only navigated) on that map, scored by where the robot
    // stopped.
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(r["summary"]["episodes"], 3, "{stdout}");
    for (e, id) in episodes.iter().zip(&ids) {
        assert_eq!(&e["episode_id"], id);
        assert!(
            ["reached", "failed"].contains(&e["result"].as_str().unwrap()),
            "{e}"
        );
        let mission = mission_of_batch_episode(e);
        let names: Vec<&str> = mission["phases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            names,
            ["explore", "navigate"],
            "the house's exploration, then its own"
        );
        assert_eq!(mission["map"]["path"], house["map"]["path"]);
        let run = out.join(format!("val_unseen_{id}"));
        assert!(!run.join("explore").exists(), "episode {id} explored again");
        for f in ["occ.png", "sem.png", "map.ron"] {
            assert_eq!(
                std::fs::read(run.join("map").join(f)).unwrap(),
                std::fs::read(built.join(f)).unwrap(),
                "episode {id}'s {f} is not the house's"
            );
        }
    }
    assert!(
        stdout.contains("closed loop on val_unseen (3 episodes)"),
        "{stdout}"
    );
}

#[test]
fn a_serving_launch_without_a_map_explores_first_then_serves_what_came_meanwhile_on_its_map() {
    use navone_ipc::messages::InstructionMsg;
    use navone_ipc::{Bus, Names};
    let _one = one_mission_at_a_time();
    let ep = episode_in_the_smallest_house();
    let start = DatasetLayout::new(dataset())
        .episode("val_seen", &ep)
        .unwrap()
        .start_position;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let ns = namespace("explore_serve");
    // configs/explore.ron as configs/robot.ron has it: serving, the explore phase skipped
    // when a scene is given, the navigate phase on `{scene}`.
    let text = explore_config(&ns, ("val_seen", &ep), &out, 30.0);
    let swaps = [
        (
            "mission_timeout_s: 180.0,",
            "mission_timeout_s: 60.0, serve: true,",
        ),
        ("task: explore,", "task: explore, unless_scene: true,"),
        (r#""--scene", "{out}/map""#, r#""--scene", "{scene}""#),
    ];
    let text = swaps.iter().fold(text, |t, (from, to)| {
        assert!(t.contains(from), "configs/explore.ron no longer has {from}");
        t.replacen(from, to, 1)
    });
    let cfg = tmp.path().join("robot.ron");
    std::fs::write(&cfg, text).unwrap();
    let running = Running::supervisor(&cfg);
    let wait_for = |what: &str, seconds: u64, done: &dyn Fn() -> bool| {
        let t = std::time::Instant::now();
        while !done() {
            assert!(
                t.elapsed().as_secs() < seconds,
                "no {what} within {seconds} s"
            );
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
    };
    let phase_report = |p: &str| -> Value {
        std::fs::read(out.join(p))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default()
    };
    // A goal given while exploring, on the way the robot has driven 1.5 m from where it
    // began (free on the map it builds): held, and the first mission of the serving phase,
    // which starts there again.
    let far = |p: &Value| {
        let (x, z) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        (x - start[0]).hypot(z - start[2]) > 1.5
    };
    wait_for("exploring 1.5 m from the start", 60, &|| {
        phase_report("explore/report.json")["driven_path"]
            .as_array()
            .is_some_and(|p| p.iter().any(far))
    });
    let path = phase_report("explore/report.json")["driven_path"].clone();
    let there = path.as_array().unwrap().iter().find(|p| far(p)).unwrap();
    let goal = [there[0].as_f64().unwrap(), 0.0, there[1].as_f64().unwrap()];
    let bus = Bus::new(&format!("{ns}_test")).unwrap();
    let tx = bus
        .sender::<InstructionMsg>(&Names::new(&ns).unwrap().instruction())
        .unwrap();
    let held = "go where exploring passed";
    tx.send(InstructionMsg::to_goal(9_000, held, goal).unwrap())
        .unwrap();
    wait_for("first served mission", 200, &|| {
        out.join("navigate/missions/001.json").exists()
    });
    signal(running.pid(), libc::SIGINT);
    let o = running.wait();
    assert_eq!(o.status.code(), Some(0), "{}", show(&o));
    let r = phase_report("report.json");
    let names: Vec<&str> = r["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["explore", "navigate"], "{}", show(&o));
    assert_eq!(r["phases"][0]["result"], "explored", "{r}");
    assert_eq!(r["result"], "served", "{r}");
    // The goal did not stop exploring: the robot explored on, and the planner left it.
    let explored_m = r["phases"][0]["driven_length_m"].as_f64().unwrap();
    assert!(explored_m > 1.0, "{explored_m:.2} m driven exploring: {r}");
    let planner = std::fs::read_to_string(out.join("explore/logs/planner.log")).unwrap();
    assert!(planner.contains("left for after exploring"), "{planner}");
    let first = phase_report("navigate/missions/001.json");
    eprintln!(
        "phases {}; first mission {} ({}, {} s)",
        r["phases"], first["result"], first["reason"], first["duration_s"]
    );
    assert_eq!(first["instruction"], held, "{first}");
    assert_eq!(first["result"], "reached", "{first}");
    // On the map exploring built, which `{scene}` named.
    let nav_log = std::fs::read_to_string(out.join("navigate/logs/mapper.log")).unwrap();
    assert!(
        nav_log.contains(&*out.join("map").to_string_lossy()),
        "{nav_log}"
    );
}
