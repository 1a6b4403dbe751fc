//! The launch config (`configs/sim.ron`, `replay.ron`, `robot.ron`): one file says which nodes
//! run, how they are started and restarted, what the mission is, and which conditions ask
//! for a replan of which kind. Strings in a node's command, arguments and environment may
//! name `{bin}` (the folder of the supervisor's own executable, where cargo put the other
//! binaries), `{data}`, `{split}`, `{episode}` and `{scene}` (from the mission's episode) and
//! `{out}` (the run's output folder).

use navone_ipc::NodeRole;
use navone_runtime::body::{Body, BodyError, BODY_ENV};
use navone_runtime::ron_file::{read_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    Ron(#[from] RonFileError),
    #[error(transparent)]
    Body(#[from] BodyError),
    #[error("{path}: {problem}")]
    Invalid { path: PathBuf, problem: String },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Restart {
    Never,
    OnFailure,
    Always,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeConfig {
    /// Also the name its heartbeat service goes by.
    pub name: String,
    pub command: String,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default = "default_restart")]
    pub restart: Restart,
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Wait before a restart, s; doubles with every further restart.
    #[serde(default = "default_backoff")]
    pub backoff_s: f64,
    /// When this node exits on its own with success (a replay that ran out), the mission ends.
    #[serde(default)]
    pub ends_mission: bool,
    /// Runs the node under `SCHED_FIFO` at this priority (1–99; `navone_runtime::realtime`):
    /// for the nodes on the control path, whose wake-ups must not wait behind other work.
    /// Checked before anything starts.
    #[serde(default)]
    pub realtime_priority: Option<u8>,
    /// Refuse the launch when the kernel will not grant `realtime_priority`; without it, the
    /// node runs under normal scheduling after a one-line warning.
    #[serde(default)]
    pub realtime_required: bool,
}

impl NodeConfig {
    /// Expands the variables in the command, arguments and environment and finds the
    /// executable; the problem, in words, when a variable is not set or there is no such
    /// executable.
    pub fn resolve(&mut self, vars: &Vars) -> Result<(), String> {
        self.command = vars.expand(&self.command);
        for a in &mut self.args {
            *a = vars.expand(a);
        }
        for v in self.env.values_mut() {
            *v = vars.expand(v);
        }
        if let Some(left) = std::iter::once(&self.command)
            .chain(&self.args)
            .chain(self.env.values())
            .find(|s| s.contains('{') && s.contains('}'))
        {
            return Err(format!(
                "{left:?} names a variable that is not set (known: bin, out; data, split, episode and scene with an episode; scene with `scene` or --scene)"
            ));
        }
        for w in self.args.windows(2) {
            if PATH_FLAGS.contains(&w[0].as_str()) && !Path::new(&w[1]).exists() {
                return Err(format!("{} {}: no such file or folder", w[0], w[1]));
            }
        }
        let path = resolve_command(&self.command).ok_or_else(|| {
            format!(
                "command {:?} is not an executable file (build the workspace with `cargo build --release`, or fix the path)",
                self.command
            )
        })?;
        self.command = path.display().to_string();
        if let Some(p) = self.realtime_priority {
            use navone_runtime::realtime::{check, RealtimeError};
            match check(p) {
                Ok(()) => {}
                Err(e @ RealtimeError::NotPermitted { .. }) if !self.realtime_required => {
                    tracing::warn!("node {}: {e}; it runs under normal scheduling", self.name);
                    self.realtime_priority = None;
                }
                Err(e) => return Err(format!("realtime_priority: {e}")),
            }
        }
        Ok(())
    }
}

/// Node arguments whose value names a file or folder that must exist before launch.
const PATH_FLAGS: [&str; 6] = [
    "--scene",
    "--config",
    "--checkpoint",
    "--data",
    "--replay",
    "--seq",
];

fn default_restart() -> Restart {
    Restart::OnFailure
}
fn default_max_restarts() -> u32 {
    3
}
fn default_backoff() -> f64 {
    0.5
}

/// The episode a mission runs: its instruction, and its goal for the result.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeRef {
    pub data: PathBuf,
    pub split: String,
    pub id: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplanKind {
    /// A* again from the current pose on the cached prediction.
    Reextract,
    /// The network again.
    Network,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Trigger {
    /// The robot has been more than `max_m` from the plan for `dwell_s`.
    CrossTrack { max_m: f64, dwell_s: f64 },
    /// Progress along the plan grew by less than `min_m` in `window_s` while following.
    NoProgress { window_s: f64, min_m: f64 },
    /// The controller says `blocked`.
    Blocked,
    /// The mapper published a new map.
    MapUpdate,
    /// Every `s` seconds.
    Period { s: f64 },
    /// The controller reached an exploration target (and looked around there): the
    /// explorer's next target. An explore mission needs this rule.
    Arrived,
}

impl Trigger {
    pub fn name(&self) -> &'static str {
        match self {
            Trigger::CrossTrack { .. } => "cross_track",
            Trigger::NoProgress { .. } => "no_progress",
            Trigger::Blocked => "blocked",
            Trigger::MapUpdate => "map_update",
            Trigger::Period { .. } => "periodic",
            Trigger::Arrived => "arrived",
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplanRule {
    pub trigger: Trigger,
    pub kind: ReplanKind,
    /// Least time between two replans this rule asks for, s.
    #[serde(default = "default_cooldown")]
    pub cooldown_s: f64,
}

fn default_cooldown() -> f64 {
    2.0
}

/// What a mission is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Follow the instruction to the goal: the mission ends when the controller reaches the
    /// plan's goal (scored against the episode's goal where there is one).
    #[default]
    Navigate,
    /// Explore with the frontier planner: the mission ends when the planner says the house
    /// is explored (an `explored` plan); an arrival asks for the next target.
    Explore,
}

/// One phase of a mission in phases: its own nodes and replan rules, run after the one
/// before it has ended well (explored, or reached).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseConfig {
    /// Also the folder of its outputs under the run's `out`.
    pub name: String,
    #[serde(default)]
    pub task: Task,
    pub nodes: Vec<NodeConfig>,
    #[serde(default)]
    pub replan: Vec<ReplanRule>,
    /// The phase fails after this long, s; the config's `mission_timeout_s` when not given.
    #[serde(default)]
    pub timeout_s: Option<f64>,
    /// This phase's instruction (`--instruction` and the episode's go to navigate phases).
    #[serde(default)]
    pub instruction: Option<String>,
    /// An explore phase: exploration ends after this long even with frontiers left, and
    /// the mission goes on with the map so far (the report says how much it covers), s.
    #[serde(default)]
    pub budget_s: Option<f64>,
    /// An explore phase that builds the map a prior one replaces: skipped when the launch
    /// has a scene (`scene`, `--scene`); when it runs, the later phases' `{scene}` is the
    /// map its mapper saved to `{out}/map`.
    #[serde(default)]
    pub unless_scene: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchConfig {
    /// Every channel of this loop lives under it.
    pub namespace: String,
    /// The nodes of a mission in one phase (leave empty with `phases`).
    #[serde(default)]
    pub nodes: Vec<NodeConfig>,
    #[serde(default)]
    pub task: Task,
    /// A mission in phases, run in order in one supervisor run (e.g. explore, then
    /// navigate on the map the robot built). In their node strings `{out}` is the run's
    /// folder; each phase writes its own outputs to `out/NAME`.
    #[serde(default)]
    pub phases: Vec<PhaseConfig>,
    /// An explore mission's time budget ([`PhaseConfig::budget_s`]), s.
    #[serde(default)]
    pub explore_budget_s: Option<f64>,
    #[serde(default)]
    pub episode: Option<EpisodeRef>,
    /// A prior map without an episode (a scene folder as `navone-mapper` writes it): what
    /// `{scene}` stands for in the node strings (`--scene` overrides it).
    #[serde(default)]
    pub scene: Option<PathBuf>,
    /// The instruction; the episode's when not given (`--instruction` overrides both).
    #[serde(default)]
    pub instruction: Option<String>,
    /// Output folder: report, picture, recording, node logs.
    pub out: PathBuf,
    #[serde(default = "default_true")]
    pub record: bool,
    /// The rosbag2 folder the recording goes to; `out/run` when not given.
    #[serde(default)]
    pub record_to: Option<PathBuf>,
    /// Whether the recording holds the camera's frames (colour, depth, labels), when a node
    /// publishes them: about 1.8 MiB a frame at 640×480 before compression.
    #[serde(default = "default_true")]
    pub record_camera: bool,
    /// The mission fails after this long, s.
    pub mission_timeout_s: f64,
    /// Every node must say `ready` within this, s.
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout_s: f64,
    /// A running node whose heartbeat stops this long is killed and restarted, s (the robot
    /// holds still as soon as a heartbeat is 0.3 s late).
    #[serde(default = "default_heartbeat_timeout")]
    pub heartbeat_timeout_s: f64,
    /// A node whose worker has been busy on one job this long (a plan that never comes back)
    /// is hung: it is killed and restarted, s.
    #[serde(default = "default_plan_timeout")]
    pub plan_timeout_s: f64,
    /// The robot's body file (footprint radius, command limits; `configs/body.ron`), which
    /// every node is handed in `NAVONE_BODY`; without it, `NAVONE_BODY`'s or the defaults.
    /// The supervisor's collision count of the driven path uses its radius.
    #[serde(default)]
    pub body: Option<PathBuf>,
    /// The body `body` names, read by [`LaunchConfig::load`].
    #[serde(skip)]
    pub robot: Body,
    #[serde(default)]
    pub replan: Vec<ReplanRule>,
    /// After the result, keep the loop running this long and report each node's CPU use
    /// while nothing changes, s (0: stop at once).
    #[serde(default)]
    pub idle_check_s: f64,
    /// Serve instruction after instruction: after each result the robot holds and the loop
    /// waits for the next instruction (from a client: the ROS 2 bridge's
    /// `/navone/instruction`, the Python client), until SIGINT or SIGTERM. The launch may
    /// start without an instruction; a new one while driving replaces the mission.
    #[serde(default)]
    pub serve: bool,
}

fn default_true() -> bool {
    true
}
fn default_ready_timeout() -> f64 {
    120.0
}
fn default_heartbeat_timeout() -> f64 {
    2.0
}
fn default_plan_timeout() -> f64 {
    15.0
}
impl LaunchConfig {
    /// Where the recording goes.
    pub fn recording_path(&self) -> PathBuf {
        self.record_to
            .clone()
            .unwrap_or_else(|| self.out.join("run"))
    }

    /// Reads and checks a config. Unknown fields are refused with file, line and column.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: LaunchConfig = read_ron(path)?;
        cfg.check(path)?;
        cfg.load_body()?;
        Ok(cfg)
    }

    /// Reads the body file and hands its path to every node (a node's own `NAVONE_BODY`
    /// stays); without `body`, the one `NAVONE_BODY` names, which the nodes inherit.
    fn load_body(&mut self) -> Result<(), ConfigError> {
        let env = std::env::var_os(BODY_ENV).map(PathBuf::from);
        let Some(path) = self.body.clone().or(env) else {
            return Ok(());
        };
        self.robot = Body::load(&path)?;
        let absolute = std::path::absolute(&path).unwrap_or(path);
        let phases = self.phases.iter_mut().flat_map(|p| &mut p.nodes);
        for n in self.nodes.iter_mut().chain(phases) {
            n.env
                .entry(BODY_ENV.to_string())
                .or_insert_with(|| absolute.display().to_string());
        }
        Ok(())
    }

    fn check(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |problem: String| ConfigError::Invalid {
            path: path.into(),
            problem,
        };
        navone_ipc::Names::new(&self.namespace).map_err(|e| bad(format!("namespace: {e}")))?;
        let serves_navigation = match self.phases.split_last() {
            None => self.task == Task::Navigate,
            Some((last, before)) => {
                last.task == Task::Navigate && before.iter().all(|p| p.task == Task::Explore)
            }
        };
        if self.serve && !serves_navigation {
            return Err(bad(
                "serve: a serving launch runs navigate missions (in phases: the last phase \
                 navigates and serves, the phases before it explore)"
                    .into(),
            ));
        }
        if self.phases.is_empty() {
            check_nodes(&self.nodes, "nodes").map_err(bad)?;
            check_rules(&self.replan, self.task, "replan").map_err(bad)?;
        } else if !self.nodes.is_empty() || !self.replan.is_empty() {
            return Err(bad(
                "phases: give the nodes and replan rules in each phase, not beside them".into(),
            ));
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, p) in self.phases.iter().enumerate() {
            let at = format!("phases[{i}]");
            let plain = !p.name.is_empty()
                && p.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !plain || !names.insert(p.name.as_str()) {
                return Err(bad(format!(
                    "{at}.name {:?}: expected a unique folder name (letters, digits, _ and -)",
                    p.name
                )));
            }
            check_nodes(&p.nodes, &format!("{at}.nodes")).map_err(bad)?;
            check_rules(&p.replan, p.task, &format!("{at}.replan")).map_err(bad)?;
            for (field, v) in [("timeout_s", p.timeout_s), ("budget_s", p.budget_s)] {
                if v.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
                    return Err(bad(format!("{at}.{field}: expected a positive number")));
                }
            }
            if p.budget_s.is_some() && p.task != Task::Explore {
                return Err(bad(format!(
                    "{at}.budget_s: only an explore phase has a budget"
                )));
            }
            if p.unless_scene && p.task != Task::Explore {
                return Err(bad(format!(
                    "{at}.unless_scene: only an explore phase builds the map a scene replaces"
                )));
            }
        }
        for (what, v) in [
            ("mission_timeout_s", self.mission_timeout_s),
            ("ready_timeout_s", self.ready_timeout_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
            ("plan_timeout_s", self.plan_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!("{what} is {v}; expected a positive number")));
            }
        }
        Ok(())
    }

    /// Phase `i` as a mission of its own: its nodes, rules, task, timeout and instruction,
    /// its outputs in `out/NAME`, and `{out}` in its node strings the run's folder. Of a
    /// serving launch, the last phase serves.
    pub fn phase(&self, i: usize) -> LaunchConfig {
        let p = &self.phases[i];
        let run_out = Vars(BTreeMap::from([("out", self.out.display().to_string())]));
        let mut nodes = p.nodes.clone();
        for n in &mut nodes {
            for s in std::iter::once(&mut n.command)
                .chain(&mut n.args)
                .chain(n.env.values_mut())
            {
                *s = run_out.expand(s);
            }
        }
        LaunchConfig {
            nodes,
            task: p.task,
            phases: vec![],
            instruction: p.instruction.clone().or_else(|| self.instruction.clone()),
            out: self.out.join(&p.name),
            record_to: self.record_to.as_ref().map(|r| r.join(&p.name)),
            mission_timeout_s: p.timeout_s.unwrap_or(self.mission_timeout_s),
            replan: p.replan.clone(),
            explore_budget_s: p.budget_s,
            serve: self.serve && i + 1 == self.phases.len(),
            ..self.clone()
        }
    }
}

/// The problem with a mission's nodes, in words.
fn check_nodes(nodes: &[NodeConfig], at: &str) -> Result<(), String> {
    if nodes.is_empty() {
        return Err(format!("{at}: expected at least one node"));
    }
    let mut seen = std::collections::BTreeSet::new();
    for (i, n) in nodes.iter().enumerate() {
        if !seen.insert(n.name.as_str()) {
            return Err(format!("{at}: the name {:?} is used twice", n.name));
        }
        if let Some(role) = NodeRole::of_command(&n.command) {
            if role.name != n.name {
                return Err(format!(
                    "{at}[{i}].name is {:?}, but {} announces itself as {:?} (its heartbeat would never be heard under {:?})",
                    n.name, role.binary, role.name, n.name
                ));
            }
        }
        if !(n.backoff_s.is_finite() && n.backoff_s >= 0.0) {
            return Err(format!(
                "node {}: backoff_s {} must be ≥ 0",
                n.name, n.backoff_s
            ));
        }
    }
    Ok(())
}

/// The problem with a mission's replan rules, in words.
fn check_rules(rules: &[ReplanRule], task: Task, at: &str) -> Result<(), String> {
    for r in rules {
        let ok = match r.trigger {
            Trigger::CrossTrack { max_m, dwell_s } => max_m > 0.0 && dwell_s >= 0.0,
            Trigger::NoProgress { window_s, min_m } => window_s > 0.0 && min_m > 0.0,
            Trigger::Period { s } => s > 0.0,
            Trigger::Blocked | Trigger::MapUpdate | Trigger::Arrived => true,
        };
        if !ok || r.cooldown_s < 0.0 {
            return Err(format!(
                "{at}: {:?} has a non-positive parameter",
                r.trigger
            ));
        }
    }
    let arrived = rules.iter().any(|r| r.trigger == Trigger::Arrived);
    match (task, arrived) {
        (Task::Explore, false) => Err(format!(
            "{at}: an explore mission needs (trigger: Arrived, kind: network): the explorer's next target is asked for on arrival"
        )),
        (Task::Navigate, true) => Err(format!(
            "{at}: Arrived is a rule of explore missions (a navigate mission ends on arrival)"
        )),
        _ => Ok(()),
    }
}

/// What `{…}` in node strings stands for.
#[derive(Debug, Clone, Default)]
pub struct Vars(pub BTreeMap<&'static str, String>);

impl Vars {
    pub fn expand(&self, s: &str) -> String {
        let mut out = s.to_string();
        for (k, v) in &self.0 {
            out = out.replace(&format!("{{{k}}}"), v);
        }
        out
    }
}

/// The executable a command names: a path (relative to the working folder) or a name on
/// `PATH`; `None` when there is no such executable file.
pub fn resolve_command(command: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let executable = |p: &Path| {
        std::fs::metadata(p)
            .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
            .unwrap_or(false)
    };
    if command.contains('/') {
        let p = PathBuf::from(command);
        return executable(&p).then_some(p);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(command))
            .find(|p| executable(p))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped launch `configs/NAME`, its body file named from anywhere (the tests
    /// run in the crate's folder, the launches from the workspace's).
    fn shipped(name: &str) -> (LaunchConfig, PathBuf) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let body = root.join("configs/body.ron");
        let text = std::fs::read_to_string(root.join("configs").join(name))
            .unwrap()
            .replace("\"configs/body.ron\"", &format!("{body:?}"));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        (LaunchConfig::load(&p).unwrap(), body)
    }

    /// Every node of every shipped launch, in every phase, is handed the one body file.
    #[test]
    fn every_node_of_a_launch_reads_its_body() {
        for name in ["sim.ron", "explore.ron", "robot.ron", "replay.ron"] {
            let (cfg, body) = shipped(name);
            assert_eq!(cfg.robot, Body::default(), "{name}");
            let phases = (0..cfg.phases.len()).map(|i| cfg.phase(i));
            let nodes: Vec<NodeConfig> = phases
                .flat_map(|p| p.nodes)
                .chain(cfg.nodes.clone())
                .collect();
            assert!(!nodes.is_empty());
            for n in nodes {
                let given = n.env.get(BODY_ENV).map(PathBuf::from);
                assert_eq!(given.as_deref(), Some(body.as_path()), "{name}: {}", n.name);
            }
        }
    }

    #[test]
    fn the_robot_launch_serves_on_the_scene_it_is_given_or_explores_first() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/robot.ron");
        let (mut cfg, _) = shipped("robot.ron");
        assert!(cfg.serve && cfg.instruction.is_none() && cfg.episode.is_none());
        let names =
            |p: &LaunchConfig| -> Vec<String> { p.nodes.iter().map(|n| n.name.clone()).collect() };
        let (explore, navigate) = (cfg.phase(0), cfg.phase(1));
        for p in [&explore, &navigate] {
            assert_eq!(names(p), ["mapper", "planner", "controller", "ros2"]);
        }
        // Exploring: the live mapper on the camera the bridge reads, saving the map; then
        // the navigate phase serves on `{scene}`.
        assert!(!explore.serve && navigate.serve);
        assert_eq!(explore.task, Task::Explore);
        let args = |p: &LaunchConfig, i: usize| p.nodes[i].args.join(" ");
        assert!(
            args(&explore, 0).contains("--frames")
                && args(&explore, 0).contains("--save out/robot/map")
        );
        assert!(
            args(&explore, 3).ends_with("--camera"),
            "{}",
            args(&explore, 3)
        );
        assert!(args(&navigate, 0).contains("--scene {scene}"));
        // Without a scene both run, the second on the map the first built; with one, only
        // the second, on it.
        let run = crate::phases::schedule(&cfg, 0..2);
        assert_eq!(run, [(0, None), (1, Some(PathBuf::from("out/robot/map")))]);
        cfg.scene = Some("maps/lab".into());
        let run = crate::phases::schedule(&cfg, 0..2);
        assert_eq!(run, [(1, Some(PathBuf::from("maps/lab")))]);
        // A serving launch serves navigation: a last phase that explores is refused.
        let text = std::fs::read_to_string(&path).unwrap().replacen(
            "name: \"navigate\",",
            "name: \"navigate\", task: explore,",
            1,
        );
        let bad = tempfile::tempdir().unwrap();
        let p = bad.path().join("serve.ron");
        std::fs::write(&p, text).unwrap();
        let e = LaunchConfig::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("serve") && e.contains("last phase navigates"),
            "{e}"
        );
    }

    #[test]
    fn unknown_field_names_file_line_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.ron");
        std::fs::write(
            &p,
            "(\n  namespace: \"t\",\n  out: \"o\",\n  mission_timeout_s: 10.0,\n  instruction: Some(\"go\"),\n  nodes: [(name: \"sim\", command: \"x\", restrat: never)],\n)\n",
        )
        .unwrap();
        let msg = LaunchConfig::load(&p).unwrap_err().to_string();
        assert!(msg.contains("bad.ron:6:"), "{msg}");
        assert!(msg.contains("restrat"), "{msg}");
    }

    #[test]
    fn duplicate_names_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ron");
        std::fs::write(
            &p,
            "(namespace: \"t\", out: \"o\", mission_timeout_s: 10.0, instruction: Some(\"go\"), nodes: [(name: \"a\", command: \"x\"), (name: \"a\", command: \"y\")])",
        )
        .unwrap();
        assert!(LaunchConfig::load(&p)
            .unwrap_err()
            .to_string()
            .contains("used twice"));
    }

    #[test]
    fn a_node_named_otherwise_than_its_binary_announces_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ron");
        std::fs::write(
            &p,
            "(namespace: \"t\", out: \"o\", mission_timeout_s: 10.0, nodes: [(name: \"mapper\", command: \"{bin}/navone-mapper\"), (name: \"planr\", command: \"{bin}/navone-planner\"), (name: \"driver\", command: \"/opt/robot/driver\")])",
        )
        .unwrap();
        let msg = LaunchConfig::load(&p).unwrap_err().to_string();
        assert!(
            msg.contains("nodes[1].name") && msg.contains("\"planner\""),
            "{msg}"
        );
        let fixed = std::fs::read_to_string(&p)
            .unwrap()
            .replace("planr", "planner");
        std::fs::write(&p, fixed).unwrap();
        LaunchConfig::load(&p).expect("a binary the runtime does not know may have any name");
    }

    #[test]
    fn phases_are_checked_and_each_runs_as_a_mission_of_its_own() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ron");
        let explore = r#"(name: "explore", task: explore, budget_s: Some(60.0),
            nodes: [(name: "mapper", command: "x", args: ["serve", "--save", "{out}/map"])],
            replan: [(trigger: Arrived, kind: network, cooldown_s: 0.0)])"#;
        let navigate = r#"(name: "navigate", nodes: [(name: "mapper", command: "x", args: ["--scene", "{out}/map"])])"#;
        let write = |phases: &str, extra: &str| {
            std::fs::write(
                &p,
                format!("(namespace: \"t\", out: \"runs/a\", mission_timeout_s: 10.0, {extra} phases: [{phases}])"),
            )
            .unwrap();
            LaunchConfig::load(&p)
        };
        let cfg = write(&format!("{explore}, {navigate}"), "").unwrap();
        let (e, n) = (cfg.phase(0), cfg.phase(1));
        assert_eq!((e.task, n.task), (Task::Explore, Task::Navigate));
        assert_eq!(e.out, Path::new("runs/a/explore"));
        assert_eq!(e.nodes[0].args, ["serve", "--save", "runs/a/map"]);
        assert_eq!(n.nodes[0].args, ["--scene", "runs/a/map"]);
        assert_eq!((e.explore_budget_s, n.explore_budget_s), (Some(60.0), None));
        // Refused: an explore phase that never asks for its next target, a budget on a
        // navigate phase, nodes beside the phases, a name that is no folder name.
        let refusals = [
            (
                explore.replace("Arrived", "Blocked"),
                "",
                "needs (trigger: Arrived",
            ),
            (
                navigate.replace("nodes:", "budget_s: Some(5.0), nodes:"),
                "",
                "only an explore phase",
            ),
            (
                explore.to_string(),
                r#"nodes: [(name: "a", command: "x")],"#,
                "in each phase",
            ),
            (
                explore.replace("\"explore\"", "\"../x\""),
                "",
                "folder name",
            ),
        ];
        for (phases, extra, says) in refusals {
            let msg = write(&phases, extra).unwrap_err().to_string();
            assert!(msg.contains(says), "{msg}");
        }
    }

    #[test]
    fn variables_expand_and_commands_resolve() {
        let mut v = Vars::default();
        v.0.insert("bin", "/opt/navone".into());
        assert_eq!(v.expand("{bin}/navone-sim"), "/opt/navone/navone-sim");
        assert!(resolve_command("sh").is_some());
        assert!(resolve_command("./no/such/binary").is_none());
    }
}
