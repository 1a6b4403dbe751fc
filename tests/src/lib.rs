//! Helpers for the end-to-end tests in `tests/tests/`: locating the workspace's built
//! binaries so that a test runs exactly what a user runs, a small dataset and the episodes
//! the shipped checkpoint solves on it, the main job's launch config for one episode, a
//! supervisor run in its own process group (killed with it if an assertion fails), and
//! watches over a loop's channels from the outside.

use navone_runtime::{DatasetLayout, EpisodeFile};
pub use navone_supervisor::watch::{held_after, Watch};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::Instant;

/// Path of a workspace binary built in the same profile as the running test. `cargo test
/// --workspace` builds every binary first (each crate's own tests need it).
pub fn binary(name: &str) -> PathBuf {
    let mut dir = std::env::current_exe().expect("test executable path");
    dir.pop();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is not built; run the tests with `cargo test --workspace --release`",
        path.display()
    );
    path
}

/// The workspace's root folder (configs, models).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs a binary and returns its standard output; panics with its standard error on failure.
pub fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("binary starts");
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// The python of the project's Python environment, which `scripts/python-env.sh` makes on
/// first use (PyPI's packages under pip's hash checking). Once per test binary: two tests
/// that ran the script at once would install the package over each other.
pub fn python() -> String {
    static PY: OnceLock<String> = OnceLock::new();
    PY.get_or_init(|| {
        let out = run_ok(&mut Command::new(workspace().join("scripts/python-env.sh")));
        out.lines()
            .last()
            .expect("the environment's python")
            .to_string()
    })
    .clone()
}

/// Generates a small dataset (seed 5, scale 0.02) into `dir`.
pub fn small_dataset(dir: &Path) {
    run_ok(
        Command::new(binary("navone-sim"))
            .args(["generate", "--seed", "5", "--scale", "0.02", "--out"])
            .arg(dir),
    );
}

/// One small dataset shared by the tests of a test binary.
pub fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        small_dataset(d.path());
        d
    })
    .path()
}

/// The ids of `split`'s episodes.
pub fn episode_ids(data: &Path, split: &str) -> Vec<String> {
    let f = EpisodeFile::read(&DatasetLayout::new(data).episodes_file(split)).unwrap();
    f.episodes
        .iter()
        .map(|e| e.episode_id.to_string())
        .collect()
}

/// An episode of [`dataset`] that the shipped checkpoint solves open-loop.
#[derive(Debug, Clone)]
pub struct Solved {
    pub id: String,
    pub scene_id: String,
    /// Length of the network's path, m.
    pub tl: f64,
}

/// The episodes of `split` of [`dataset`] that the shipped checkpoint solves open-loop (its
/// plan ends within the success radius) along a route of at least 2 m, shortest first.
pub fn solved_episodes(split: &str) -> Vec<Solved> {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("eval.json");
    run_ok(
        Command::new(binary("navone-planner"))
            .current_dir(workspace())
            .args(["eval", "--planner", "navone", "--cost", "paper"])
            .args(["--split", split, "--data"])
            .arg(dataset())
            .arg("--out")
            .arg(&report),
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let mut ok: Vec<Solved> = r["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["success"] == true && e["tl"].as_f64().unwrap() >= 2.0)
        .map(|e| Solved {
            id: e["episode_id"].as_str().unwrap().to_string(),
            scene_id: e["scene_id"].as_str().unwrap().to_string(),
            tl: e["tl"].as_f64().unwrap(),
        })
        .collect();
    ok.sort_by(|a, b| a.tl.total_cmp(&b.tl));
    ok
}

/// `val_unseen` episodes of [`dataset`] that the shipped checkpoint solves open-loop,
/// shortest route first: the missions of the fault tests run the main job's own planner and
/// need goals it reaches.
pub fn navone_episodes() -> &'static [String] {
    static IDS: OnceLock<Vec<String>> = OnceLock::new();
    IDS.get_or_init(|| {
        let ok = solved_episodes("val_unseen");
        assert!(
            ok.len() >= 4,
            "the shipped checkpoint solves only {ok:?} of the test dataset"
        );
        ok.into_iter().map(|s| s.id).collect()
    })
}

/// A namespace of its own for one test (two test runs on a machine never meet).
pub fn namespace(test: &str) -> String {
    format!("{test}_{}", std::process::id())
}

/// Missions share two cores with their four nodes: one at a time per test binary keeps the
/// timings a mission is judged by those of an unloaded loop.
pub fn one_mission_at_a_time() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The planner a mission runs.
#[derive(Clone, Copy, PartialEq)]
pub enum PlannerUse {
    /// The main job's: NavOne with the shipped checkpoint.
    NavOne,
    /// The oracle, where a test needs a known plan.
    Oracle,
}

/// The main job's launch config (`configs/sim.ron`) for one episode of [`dataset`], with a
/// test's namespace and output folder, extra `sim serve` arguments, replan rules and
/// top-level fields.
pub struct Launch {
    pub namespace: String,
    pub episode: String,
    pub out: PathBuf,
    pub planner: PlannerUse,
    pub sim_args: Vec<String>,
    pub replan: String,
    pub extra: String,
    pub planner_backoff_s: f64,
}

impl Launch {
    pub fn new(namespace: &str, episode: &str, out: &Path) -> Self {
        Self {
            namespace: namespace.into(),
            episode: episode.into(),
            out: out.into(),
            planner: PlannerUse::NavOne,
            sim_args: vec![],
            replan: String::new(),
            extra: String::new(),
            planner_backoff_s: 0.5,
        }
    }

    pub fn text(&self) -> String {
        let root = workspace();
        let planner = match self.planner {
            PlannerUse::NavOne => format!(
                r#""serve", "--planner", "navone", "--checkpoint", "{}""#,
                root.join("models/navone-tiny.safetensors").display()
            ),
            PlannerUse::Oracle => r#""serve", "--planner", "oracle", "--data", "{data}", "--split", "{split}", "--episode", "{episode}""#.into(),
        };
        let sim_args: String = self.sim_args.iter().map(|a| format!(", {a:?}")).collect();
        format!(
            r#"(
    namespace: "{ns}",
    episode: Some((data: "{data}", split: "val_unseen", id: "{episode}")),
    out: "{out}",
    mission_timeout_s: 150.0,
    ready_timeout_s: 60.0,
    {extra}
    nodes: [
        (name: "mapper", command: "{{bin}}/navone-mapper", args: ["serve", "--scene", "{{scene}}"]),
        (name: "sim", command: "{{bin}}/navone-sim",
         args: ["serve", "--data", "{{data}}", "--split", "{{split}}", "--episode", "{{episode}}"{sim_args}]),
        (name: "planner", command: "{{bin}}/navone-planner", args: [{planner}],
         env: {{"RAYON_NUM_THREADS": "2"}}, max_restarts: 3, backoff_s: {backoff}),
        (name: "controller", command: "{{bin}}/navone-controller", args: ["serve", "--config", "{controller}"]),
    ],
    replan: [{replan}],
)"#,
            ns = self.namespace,
            data = dataset().display(),
            episode = self.episode,
            out = self.out.display(),
            extra = self.extra,
            backoff = self.planner_backoff_s,
            replan = self.replan,
            controller = root.join("configs/controller.ron").display(),
        )
    }

    /// Writes the config beside the output folder and starts a supervisor on it.
    pub fn start(&self) -> Running {
        let cfg = self.out.with_extension("ron");
        std::fs::write(&cfg, self.text()).unwrap();
        Running::supervisor(&cfg)
    }
}

/// A supervisor running in its own process group; the group is killed when this is dropped
/// before the supervisor ended (an assertion failed), so no node outlives a test.
pub struct Running {
    child: Option<Child>,
    pub started: Instant,
}

impl Running {
    pub fn supervisor(cfg: &Path) -> Self {
        use std::os::unix::process::CommandExt;
        let child = Command::new(binary("navone-supervisor"))
            .arg(cfg)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("the supervisor starts");
        Self {
            child: Some(child),
            started: Instant::now(),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Waits for the supervisor to end and returns what it printed.
    pub fn wait(mut self) -> Output {
        self.child.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(c) = &self.child {
            // SAFETY: signalling the process group the supervisor leads.
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
        }
    }
}

/// A process a test started on its own (a node without a supervisor), killed when dropped.
pub struct Process(pub Child);

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// What a supervisor printed, for assertion messages.
pub fn show(out: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// The run report a mission left in `out`.
pub fn report(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("report.json")).expect("report written");
    serde_json::from_str(&text).unwrap()
}

/// Sends a signal to a process.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a pid the test found in a heartbeat.
    assert_eq!(unsafe { libc::kill(pid as i32, sig) }, 0, "kill {pid}");
}

/// Whether a process is alive (a zombie left for its reaper counts as gone).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| !rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// The mission report of an episode of a batch report (`navone-supervisor --episodes`),
/// after checking that the episode is scored where the robot stopped: its navigation error
/// is the mission's own final distance to the goal.
pub fn mission_of_batch_episode(e: &serde_json::Value) -> serde_json::Value {
    let path = e["report"].as_str().expect("an episode names its report");
    let mission: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let (ne, stopped) = (
        e["navigation_error"].as_f64().unwrap(),
        mission["goal_distance_m"].as_f64().unwrap(),
    );
    assert!(
        (ne - stopped).abs() < 0.05,
        "NE {ne} vs the mission's {stopped}"
    );
    mission
}
