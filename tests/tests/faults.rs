//! The loop under faults, from outside, as a user would cause them: nodes killed or stopped
//! mid-mission, the supervisor killed, malformed samples and commands from a foreign
//! publisher, a second supervisor on a namespace in use, a recording on a full disk, a node
//! that refuses its configuration. Every mission runs the main job's planner (NavOne with the
//! shipped checkpoint) in a namespace of its own; a failed assertion kills the mission's
//! process group.

use navone_ipc::messages::{now_ns, InstructionMsg, MapHeader, VelocityMsg};
use navone_ipc::{Bus, Names};
use navone_tests::{
    alive, dataset, held_after, namespace, navone_episodes, one_mission_at_a_time, report, show,
    signal, Launch, Process, Running, Watch,
};
use serde_json::Value;
use std::time::{Duration, Instant};

const NODES: [&str; 4] = ["mapper", "sim", "planner", "controller"];

/// The outage record of `node` in a report.
fn outage<'a>(r: &'a Value, node: &str) -> &'a Value {
    r["outages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["node"] == node)
        .unwrap_or_else(|| panic!("no outage of {node}: {}", r["outages"]))
}

/// Held still within 0.5 s of losing the node, and not moved until it was back, by the
/// recorded commands (both speeds).
fn assert_held(o: &Value) {
    let held = o["held_after_s"]
        .as_f64()
        .expect("the robot was never held still");
    assert!(held <= 0.5, "held only after {held} s: {o}");
    assert_eq!(o["max_speed_while_down"].as_f64().unwrap(), 0.0, "{o}");
    assert_eq!(o["max_turn_while_down"].as_f64().unwrap(), 0.0, "{o}");
    assert!(
        o["ready_again_s"].is_number(),
        "the node never came back: {o}"
    );
}

/// A mission of `test` on the fault tests' episode, watched from outside.
fn mission(test: &str, episode: usize) -> (tempfile::TempDir, std::path::PathBuf, Launch) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let launch = Launch::new(&namespace(test), &navone_episodes()[episode], &out);
    (tmp, out, launch)
}

/// A mission in which `node` gets signal `sig` once the robot has moved for a second: the
/// robot must be held still within 0.5 s (by its commands) and the mission reached.
/// Returns the report.
fn signalled_mission(test: &str, episode: usize, node: &str, sig: i32) -> Value {
    let _one = one_mission_at_a_time();
    let (_tmp, out, launch) = mission(test, episode);
    let watch = Watch::start(&launch.namespace, &[node]).unwrap();
    let running = launch.start();
    assert!(
        watch.wait_moving(Duration::from_secs(1), Duration::from_secs(90)),
        "the robot never moved"
    );
    let pid = watch
        .pid(node, Duration::from_secs(5))
        .expect("a heartbeat");
    signal(pid, sig);
    let at = Instant::now();
    std::thread::sleep(Duration::from_secs(1));
    let held = held_after(&watch.commands(), at);
    assert!(
        held <= Duration::from_millis(500),
        "{node}: held after {held:?}"
    );
    let o = running.wait();
    assert!(o.status.success(), "{node}: {}", show(&o));
    let r = report(&out);
    assert_eq!(r["result"], "reached", "{node}: {}", r["reason"]);
    r
}

#[test]
fn each_node_killed_mid_mission_is_restarted_while_the_robot_holds_and_the_mission_is_reached() {
    for (k, node) in NODES.iter().enumerate() {
        let r = signalled_mission(&format!("kill_{node}"), k % 2, node, libc::SIGKILL);
        assert_eq!(r["restarts"], 1, "{node}");
        let x = outage(&r, node);
        assert!(x["cause"].as_str().unwrap().contains("SIGKILL"), "{x}");
        assert_eq!(x["restarted"], true);
        assert_held(x);
    }
}

#[test]
fn a_killed_supervisor_takes_every_node_with_it_and_leaves_a_readable_recording() {
    let _one = one_mission_at_a_time();
    let (_tmp, out, launch) = mission("kill_supervisor", 0);
    let watch = Watch::start(&launch.namespace, &NODES).unwrap();
    let running = launch.start();
    assert!(
        watch.wait_moving(Duration::from_secs(2), Duration::from_secs(90)),
        "the robot never moved"
    );
    let pids: Vec<u32> = NODES
        .iter()
        .map(|n| watch.pid(n, Duration::from_secs(5)).expect("a heartbeat"))
        .collect();
    let killed_at = navone_runtime::clock::wall_ns();
    signal(running.pid(), libc::SIGKILL);
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(1));
    let left: Vec<u32> = pids.iter().copied().filter(|&p| alive(p)).collect();
    assert!(left.is_empty(), "nodes still running 1 s later: {left:?}");
    // The controller's way out: the last command holds the robot still.
    let commands = watch.commands();
    let (last_at, last) = commands.last().expect("commands");
    assert_eq!((last.v, last.w), (0.0, 0.0), "last command {last:?}");
    assert!(
        last_at.duration_since(killed) < Duration::from_millis(500),
        "the zero command came late"
    );
    // Readable by a streaming reader up to at most a second before the kill.
    let bytes = std::fs::read(out.join("run/run_0.mcap")).unwrap();
    let newest = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map_while(Result::ok)
        .map(|m| m.log_time)
        .max()
        .expect("messages in the recording");
    let lost_s = killed_at.saturating_sub(newest) as f64 * 1e-9;
    assert!(lost_s <= 1.0, "{lost_s:.2} s of recording lost");
    // The last snapshot says how far the mission got.
    let r = report(&out);
    assert_eq!(r["result"], "running");
    assert!(
        r["duration_s"].as_f64().unwrap() > 1.0,
        "{}",
        r["duration_s"]
    );
    drop(running);
}

#[test]
fn a_stopped_planner_or_controller_is_noticed_the_robot_held_and_the_node_restarted() {
    for (k, node) in ["planner", "controller"].iter().enumerate() {
        let r = signalled_mission(&format!("stop_{node}"), k, node, libc::SIGSTOP);
        let x = outage(&r, node);
        let cause = x["cause"].as_str().unwrap();
        assert!(
            cause.contains("heartbeat lost") && cause.contains("no heartbeat"),
            "{x}"
        );
        assert_eq!(x["restarted"], true, "{x}");
        assert_held(x);
    }
}

#[test]
fn malformed_maps_and_instructions_are_rejected_and_the_mission_is_reached() {
    let _one = one_mission_at_a_time();
    let (_tmp, out, launch) = mission("bad_samples", 1);
    let watch = Watch::start(&launch.namespace, &["planner"]).unwrap();
    let running = launch.start();
    assert!(
        watch.wait_moving(Duration::from_millis(500), Duration::from_secs(90)),
        "the robot never moved"
    );
    // A foreign publisher on the loop's own channels.
    let bus = Bus::new(&format!("{}_foreign", launch.namespace)).unwrap();
    let names = Names::new(&launch.namespace).unwrap();
    let maps = bus.map_sender(&names.map(), 64).unwrap();
    // 5·w·h wraps in 64 bits for these sides; a NaN resolution; a size the payload lacks.
    for (w, h, mpp) in [
        (1u32 << 31, 1u32 << 31, 0.05),
        (4, 4, f64::NAN),
        (100, 100, 0.05),
    ] {
        let header = MapHeader {
            stamp_ns: now_ns(),
            seq: 99,
            meters_per_pixel: mpp,
            width: w,
            height: h,
            ..Default::default()
        };
        maps.send_with(header, 16, |b| b.fill(7)).unwrap();
    }
    let instructions = bus.sender(&names.instruction()).unwrap();
    let mut text = InstructionMsg::new(42, "go to the kitchen").unwrap();
    text.text[0] = 0xff;
    instructions.send(text).unwrap();
    let mut long = InstructionMsg::new(43, "x").unwrap();
    long.len = u32::MAX;
    instructions.send(long).unwrap();
    let o = running.wait();
    assert!(o.status.success(), "{}", show(&o));
    let r = report(&out);
    assert_eq!(r["result"], "reached", "{}", r["reason"]);
    assert_eq!(r["restarts"], 0, "a node crashed: {}", r["outages"]);
    let rejected = &r["rejected_messages"];
    // The map channel keeps the newest sample only (a node reads the newest map): one of the
    // three reaches each reader; both instructions do.
    let count = |node: &str, ch: &str| rejected[node]["by_channel"][ch].as_u64().unwrap_or(0);
    assert!(count("planner", "map") >= 1, "{rejected}");
    assert!(count("controller", "map") >= 1, "{rejected}");
    assert_eq!(count("planner", "instruction"), 2, "{rejected}");
}

#[test]
fn commands_from_the_future_not_finite_or_beyond_the_limits_never_move_the_robot() {
    let ns = namespace("bad_commands");
    let episode = &navone_episodes()[0];
    let sim = Process(
        std::process::Command::new(navone_tests::binary("navone-sim"))
            .args([
                "serve",
                "--split",
                "val_unseen",
                "--episode",
                episode,
                "--data",
            ])
            .arg(dataset())
            .env("NAVONE_NAMESPACE", &ns)
            .spawn()
            .unwrap(),
    );
    let bus = Bus::new(&format!("{ns}_foreign")).unwrap();
    let names = Names::new(&ns).unwrap();
    let cmd = bus.sender(&names.velocity()).unwrap();
    let poses = bus.receiver(&names.pose()).unwrap();
    let mut status = navone_ipc::HeartbeatWatch::new(&bus, &names, "sim").unwrap();
    let position = || -> Option<[f64; 3]> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(p) = poses.latest().unwrap() {
                return Some(p.position);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let start = position().expect("the sim publishes its pose");
    let now = now_ns();
    let ahead = |s: f64| now + (s * 1e9) as u64;
    let bad = [
        (0.3, 0.0, u64::MAX, ahead(0.3)), // stamped in the future
        (f64::NAN, 0.0, now, ahead(0.3)), // not finite
        (5.0, 0.0, now, ahead(0.3)),      // beyond the speed limit
        (0.3, 0.0, now, u64::MAX),        // holds for ever
    ];
    for (i, (v, w, stamp_ns, deadline_ns)) in bad.into_iter().enumerate() {
        cmd.send(VelocityMsg {
            stamp_ns,
            seq: i as u64,
            v,
            w,
            deadline_ns,
        })
        .unwrap();
        std::thread::sleep(Duration::from_millis(300));
    }
    let after_bad = position().unwrap();
    let moved = (after_bad[0] - start[0]).hypot(after_bad[2] - start[2]);
    // A good command moves it, for its 0.3 s.
    let now = now_ns();
    cmd.send(VelocityMsg {
        stamp_ns: now,
        seq: 9,
        v: 0.3,
        w: 0.0,
        deadline_ns: now + 300_000_000,
    })
    .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let after_good = position().unwrap();
    status.poll().unwrap();
    let (_, beat) = status.last().expect("a heartbeat");
    drop(sim);
    assert!(moved < 1e-9, "bad commands moved the robot {moved} m");
    let good = (after_good[0] - after_bad[0]).hypot(after_good[2] - after_bad[2]);
    assert!(
        (0.05..0.12).contains(&good),
        "0.3 m/s for 0.3 s moved it {good} m"
    );
    assert_eq!(beat.rejected, 4, "{beat:?}");
}

#[test]
fn a_second_supervisor_on_a_namespace_in_use_is_refused_and_a_dead_ones_lock_taken_over() {
    let _one = one_mission_at_a_time();
    let (tmp, out, launch) = mission("two_supervisors", 0);
    let first = launch.start();
    std::thread::sleep(Duration::from_secs(2));
    let second = Launch::new(
        &launch.namespace,
        &launch.episode,
        &tmp.path().join("second"),
    );
    let o = second.start().wait();
    assert_eq!(o.status.code(), Some(3), "{}", show(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&launch.namespace) && err.contains(&first.pid().to_string()),
        "{err}"
    );
    // The first one dies without a word: the next one takes its lock over.
    drop(first);
    std::thread::sleep(Duration::from_millis(500));
    let third = Launch::new(
        &launch.namespace,
        &launch.episode,
        &out.with_file_name("third"),
    );
    let o = third.start().wait();
    assert!(o.status.success(), "{}", show(&o));
}

/// A tmpfs mounted for a test, unmounted when dropped (however the test ends).
struct Mounted(std::path::PathBuf);

impl Drop for Mounted {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// A bag folder on a tiny full-to-be filesystem: a 96 KiB tmpfs where mounting is allowed,
/// else a folder whose MCAP file is `/dev/full` (every write fails as on a full disk).
fn tiny_filesystem(dir: &std::path::Path) -> (std::path::PathBuf, Option<Mounted>) {
    let mount = dir.join("tiny");
    std::fs::create_dir_all(&mount).unwrap();
    let ok = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=96k", "tmpfs"])
        .arg(&mount)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    match ok {
        true => (mount.join("run"), Some(Mounted(mount))),
        false => {
            let bag = dir.join("full");
            std::fs::create_dir_all(&bag).unwrap();
            std::os::unix::fs::symlink("/dev/full", bag.join("full_0.mcap")).unwrap();
            (bag, None)
        }
    }
}

#[test]
fn a_recording_on_a_full_disk_stops_with_one_error_and_the_mission_goes_on() {
    let _one = one_mission_at_a_time();
    let (tmp, out, mut launch) = mission("full_disk", 1);
    let (record_to, _mounted) = tiny_filesystem(tmp.path());
    launch.extra = format!("record_to: Some({:?}),", record_to.display().to_string());
    let o = launch.start().wait();
    assert!(o.status.success(), "{}", show(&o));
    let r = report(&out);
    assert_eq!(r["result"], "reached", "{}", r["reason"]);
    assert_eq!(r["recording"]["complete"], false, "{}", r["recording"]);
    let error = r["recording"]["error"].as_str().unwrap();
    assert!(error.contains("No space"), "{error}");
    let said = String::from_utf8_lossy(&o.stderr)
        .matches("recording stopped")
        .count();
    assert_eq!(said, 1, "{}", show(&o));
}

#[test]
fn a_node_that_refuses_its_configuration_ends_the_mission_at_once_without_restarts() {
    let _one = one_mission_at_a_time();
    let (tmp, out, launch) = mission("misconfigured", 0);
    // A scene folder that is there but holds no map: the mapper refuses it.
    let empty = tmp.path().join("empty-scene");
    std::fs::create_dir_all(&empty).unwrap();
    let cfg = out.with_extension("ron");
    let text = launch.text().replace(
        r#""--scene", "{scene}""#,
        &format!(r#""--scene", {:?}"#, empty.display().to_string()),
    );
    std::fs::write(&cfg, text).unwrap();
    let started = Instant::now();
    let o = Running::supervisor(&cfg).wait();
    assert_eq!(o.status.code(), Some(78), "{}", show(&o));
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "took {:?}",
        started.elapsed()
    );
    let r = report(&out);
    assert_eq!(r["result"], "aborted");
    let reason = r["reason"].as_str().unwrap();
    assert!(
        reason.contains("mapper refused its configuration") && reason.contains("map.ron"),
        "{reason}"
    );
    assert_eq!(r["restarts"], 0);
}
