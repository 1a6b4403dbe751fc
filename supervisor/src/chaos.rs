//! `navone-supervisor chaos CONFIG --missions N`: runs the mission of a launch config N
//! times, each in a namespace of its own under a supervisor process of its own, and injects
//! faults at random moments after the robot starts moving: SIGKILL or SIGSTOP of a node,
//! malformed samples from a foreign publisher (a map whose size wraps, a non-UTF-8
//! instruction, a NaN command), a push off the path, and now and then SIGKILL of the
//! supervisor itself. From outside (the commands the robot was given) and from each run's
//! report it measures what the robot and the runtime did, and prints the table.

use crate::config::LaunchConfig;
use crate::watch::{held_after, Watch};
use anyhow::{Context, Result};
use navone_ipc::messages::{now_ns, InstructionMsg, MapHeader, VelocityMsg};
use navone_ipc::{Bus, Names};
use navone_runtime::clock::wall_ns;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const NODES: [&str; 4] = ["mapper", "sim", "planner", "controller"];

#[derive(clap::Args)]
pub struct ChaosArgs {
    /// Launch config whose mission is run (configs/sim.ron).
    pub config: PathBuf,
    /// Missions to run.
    #[arg(long, default_value_t = 20)]
    pub missions: usize,
    /// Seed of the fault draws (the same seed, the same faults at the same moments).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder for the missions' outputs and configs.
    #[arg(long, default_value = "out/chaos")]
    pub out: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    Kill(&'static str),
    Stop(&'static str),
    BadSamples,
    Push,
    KillSupervisor,
}

impl Fault {
    fn name(self) -> String {
        match self {
            Fault::Kill(n) => format!("kill {n}"),
            Fault::Stop(n) => format!("stop {n}"),
            Fault::BadSamples => "bad samples".into(),
            Fault::Push => "push".into(),
            Fault::KillSupervisor => "kill supervisor".into(),
        }
    }
}

/// One or two faults at 2–12 s after the robot starts moving; one mission in ten ends with
/// the supervisor killed.
fn draw(rng: &mut ChaCha8Rng) -> Vec<(f64, Fault)> {
    let mut plan: Vec<(f64, Fault)> = (0..rng.random_range(1..=2))
        .map(|_| {
            let fault = match rng.random_range(0..8) {
                k @ 0..4 => Fault::Kill(NODES[k]),
                4 => Fault::Stop("planner"),
                5 => Fault::Stop("controller"),
                6 => Fault::BadSamples,
                _ => Fault::Push,
            };
            (rng.random_range(2.0..12.0), fault)
        })
        .collect();
    plan.sort_by(|a, b| a.0.total_cmp(&b.0));
    if rng.random_bool(0.1) {
        let last = plan.last().map_or(2.0, |p| p.0);
        plan.push((last + rng.random_range(1.0..4.0), Fault::KillSupervisor));
    }
    plan
}

/// What one mission gave.
#[derive(Debug, Default)]
struct Outcome {
    faults: Vec<String>,
    result: String,
    /// Held still after each kill or stop, s (from the commands).
    held_s: Vec<f64>,
    max_speed_while_down: f64,
    max_turn_while_down: f64,
    crashes: usize,
    recording_lost_s: Option<f64>,
    nodes_left: usize,
}

/// A supervisor process in its own group, killed with it when dropped.
struct Supervisor(Child);

impl Drop for Supervisor {
    fn drop(&mut self) {
        // SAFETY: signalling the process group this supervisor leads.
        unsafe { libc::kill(-(self.0.id() as i32), libc::SIGKILL) };
        let _ = self.0.wait();
    }
}

pub fn run(args: &ChaosArgs) -> Result<String> {
    let base = LaunchConfig::load(&args.config)?;
    // Two runs in one folder would write each other's recordings.
    if std::fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some()) {
        anyhow::bail!(
            "{} is not empty (another chaos run?); give another --out",
            args.out.display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut outcomes = Vec::new();
    for k in 0..args.missions {
        let plan = draw(&mut rng);
        let o = mission(&base, &args.out, k, &plan)?;
        eprintln!("mission {k}: {} → {}", o.faults.join(", "), o.result);
        outcomes.push(o);
    }
    Ok(table(&outcomes))
}

/// The config of mission `k`: its namespace, its folder, and any pushes.
fn mission_config(
    base: &LaunchConfig,
    out: &Path,
    k: usize,
    plan: &[(f64, Fault)],
) -> LaunchConfig {
    let mut cfg = base.clone();
    cfg.namespace = format!("chaos{k}_{}", std::process::id());
    cfg.out = out.join(format!("mission_{k:02}"));
    if let Some(sim) = cfg.nodes.iter_mut().find(|n| n.name == "sim") {
        for (at, _) in plan.iter().filter(|(_, f)| *f == Fault::Push) {
            sim.args.extend(["--push".into(), format!("{at:.2},0.6")]);
        }
    }
    cfg
}

fn mission(base: &LaunchConfig, out: &Path, k: usize, plan: &[(f64, Fault)]) -> Result<Outcome> {
    use std::os::unix::process::CommandExt;
    let cfg = mission_config(base, out, k, plan);
    let path = out.join(format!("mission_{k:02}.ron"));
    navone_runtime::ron_file::write_ron(&path, &cfg)?;
    let watch = Watch::start(&cfg.namespace, &NODES)?;
    let exe = std::env::current_exe().context("cannot find the supervisor's executable")?;
    let child = Command::new(exe)
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(
            out.join(format!("mission_{k:02}.log")),
        )?)
        .process_group(0)
        .spawn()?;
    let supervisor = Supervisor(child);
    let mut o = Outcome {
        faults: plan
            .iter()
            .map(|(at, f)| format!("{} at {at:.1} s", f.name()))
            .collect(),
        ..Default::default()
    };
    if !watch.wait_moving(Duration::ZERO, Duration::from_secs(120)) {
        o.result = "never moved".into();
        return Ok(o);
    }
    let moving = Instant::now();
    let mut faulted = Vec::new();
    let mut killed_at = None;
    for &(at, fault) in plan {
        let when = moving + Duration::from_secs_f64(at);
        std::thread::sleep(when.saturating_duration_since(Instant::now()));
        match fault {
            Fault::Kill(n) | Fault::Stop(n) => {
                let sig = if matches!(fault, Fault::Kill(_)) {
                    libc::SIGKILL
                } else {
                    libc::SIGSTOP
                };
                if let Some(pid) = watch.pid(n, Duration::from_secs(5)) {
                    // SAFETY: kill(2) on a node's pid from its heartbeat.
                    unsafe { libc::kill(pid as i32, sig) };
                    faulted.push((Instant::now(), n));
                }
            }
            Fault::BadSamples => bad_samples(&cfg.namespace)?,
            Fault::Push => {}
            Fault::KillSupervisor => {
                let pids: Vec<u32> = NODES
                    .iter()
                    .filter_map(|n| watch.pid(n, Duration::from_millis(100)))
                    .collect();
                // SAFETY: kill(2) on the supervisor this bench started.
                unsafe { libc::kill(supervisor.0.id() as i32, libc::SIGKILL) };
                killed_at = Some((Instant::now(), wall_ns(), pids));
                break;
            }
        }
    }
    wait_end(supervisor, &cfg, killed_at.is_some());
    let commands = watch.commands();
    o.held_s = faulted
        .iter()
        .map(|(t, _)| held_after(&commands, *t).as_secs_f64())
        .collect();
    match killed_at {
        Some((at, wall, pids)) => {
            o.held_s.push(held_after(&commands, at).as_secs_f64());
            supervisor_killed(&mut o, &cfg, wall, &pids);
        }
        None => from_report(&mut o, &cfg, &faulted),
    }
    Ok(o)
}

/// Waits for the mission's end, or a second after the supervisor was killed (a bench, not a
/// control loop: it polls).
fn wait_end(mut supervisor: Supervisor, cfg: &LaunchConfig, killed: bool) {
    let limit = Instant::now() + Duration::from_secs_f64(cfg.mission_timeout_s + 60.0);
    if killed {
        std::thread::sleep(Duration::from_secs(1));
        return;
    }
    while supervisor.0.try_wait().ok().flatten().is_none() && Instant::now() < limit {
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// After a supervisor kill: the nodes left a second later, and how much of the recording
/// before the kill a streaming reader cannot read.
fn supervisor_killed(o: &mut Outcome, cfg: &LaunchConfig, wall: u64, pids: &[u32]) {
    o.result = "supervisor killed".into();
    o.nodes_left = pids.iter().filter(|&&p| alive(p)).count();
    let newest = std::fs::read(cfg.recording_path()).ok().and_then(|bytes| {
        mcap::MessageStream::new(&bytes)
            .ok()?
            .map_while(|m| m.ok())
            .map(|m| m.log_time)
            .max()
    });
    o.recording_lost_s =
        Some(newest.map_or(f64::INFINITY, |t| wall.saturating_sub(t) as f64 * 1e-9));
}

fn from_report(o: &mut Outcome, cfg: &LaunchConfig, faulted: &[(Instant, &str)]) {
    let Ok(text) = std::fs::read_to_string(cfg.out.join("report.json")) else {
        o.result = "no report".into();
        return;
    };
    let r: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    o.result = r["result"].as_str().unwrap_or("?").to_string();
    for x in r["outages"].as_array().into_iter().flatten() {
        o.max_speed_while_down = o
            .max_speed_while_down
            .max(x["max_speed_while_down"].as_f64().unwrap_or(0.0));
        o.max_turn_while_down = o
            .max_turn_while_down
            .max(x["max_turn_while_down"].as_f64().unwrap_or(0.0));
        let node = x["node"].as_str().unwrap_or("");
        let caused = faulted.iter().any(|(_, n)| *n == node);
        let cause = x["cause"].as_str().unwrap_or("");
        if !caused || cause.contains("exit status") {
            o.crashes += 1;
        }
    }
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rsplit(')')
            .next()
            .is_some_and(|r| !r.trim_start().starts_with('Z'))
    })
}

/// A map header whose size wraps, a non-UTF-8 instruction and a NaN command, from a
/// publisher of its own.
fn bad_samples(namespace: &str) -> Result<()> {
    let bus = Bus::new(&format!("{namespace}_chaos"))?;
    let names = Names::new(namespace)?;
    let header = MapHeader {
        stamp_ns: now_ns(),
        seq: 1 << 40,
        meters_per_pixel: 0.05,
        width: 1 << 31,
        height: 1 << 31,
        ..Default::default()
    };
    bus.map_sender(&names.map(), 64)?
        .send_with(header, 16, |b| b.fill(0))?;
    let mut text = InstructionMsg::new(7, "go")?;
    text.text[0] = 0xff;
    bus.sender(&names.instruction())?.send(text)?;
    let now = now_ns();
    bus.sender(&names.velocity())?.send(VelocityMsg {
        stamp_ns: now,
        seq: u64::MAX,
        v: f64::NAN,
        w: 0.0,
        deadline_ns: now + 300_000_000,
    })?;
    // Kept alive a moment so the receivers take the samples.
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn table(outcomes: &[Outcome]) -> String {
    let mut s = String::new();
    let faults: usize = outcomes.iter().map(|o| o.faults.len()).sum();
    let killed: Vec<&Outcome> = outcomes
        .iter()
        .filter(|o| o.recording_lost_s.is_some())
        .collect();
    let judged: Vec<&Outcome> = outcomes
        .iter()
        .filter(|o| o.recording_lost_s.is_none())
        .collect();
    let reached = judged.iter().filter(|o| o.result == "reached").count();
    let held: Vec<f64> = outcomes.iter().flat_map(|o| o.held_s.clone()).collect();
    let _ = writeln!(s, "{:<4} {:<60} {:>18}", "#", "faults", "result");
    for (k, o) in outcomes.iter().enumerate() {
        let _ = writeln!(s, "{k:<4} {:<60} {:>18}", o.faults.join(", "), o.result);
    }
    let _ = writeln!(s, "missions: {}, faults: {faults}", outcomes.len());
    let _ = writeln!(
        s,
        "reached: {reached} of {} (missions whose supervisor was killed: {})",
        judged.len(),
        killed.len()
    );
    let _ = writeln!(
        s,
        "time to the robot held still after a kill or stop: p50 {:.3} s, p99 {:.3} s, max {:.3} s ({} faults)",
        quantile(&held, 0.5),
        quantile(&held, 0.99),
        quantile(&held, 1.0),
        held.len()
    );
    let speed = outcomes
        .iter()
        .map(|o| o.max_speed_while_down)
        .fold(0.0, f64::max);
    let turn = outcomes
        .iter()
        .map(|o| o.max_turn_while_down)
        .fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "largest speed commanded while a node was down: {speed:.3} m/s, {turn:.3} rad/s"
    );
    let crashes: usize = outcomes.iter().map(|o| o.crashes).sum();
    let _ = writeln!(s, "crashes: {crashes}");
    let lost = killed
        .iter()
        .filter_map(|o| o.recording_lost_s)
        .fold(0.0, f64::max);
    let left: usize = killed.iter().map(|o| o.nodes_left).sum();
    let _ = writeln!(
        s,
        "supervisor killed: nodes left after 1 s: {left}; recording lost: at most {lost:.2} s"
    );
    s
}
