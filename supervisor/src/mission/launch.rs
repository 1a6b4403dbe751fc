//! From a launch config to a running mission: the episode it names, the variables of the
//! node strings, the instruction, the supervisor's own node, and the nodes' processes.

use super::{Mission, Phase, Requests};
use crate::config::{LaunchConfig, Vars};
use crate::procs::Proc;
use crate::record::Recorder;
use crate::report::RunReport;
use anyhow::{Context, Result};
use navone_ipc::bus::remove_dead_nodes;
use navone_ipc::messages::{now_ns, InstructionMsg};
use navone_ipc::{HeartbeatWatch, Names, NodeHarness, NodeRole};
use navone_runtime::episode::Episode;
use navone_runtime::DatasetLayout;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A config whose node strings are expanded and whose instruction is known.
pub(super) struct Prepared {
    pub cfg: LaunchConfig,
    pub episode: Option<Episode>,
    pub instruction: String,
}

/// Resolves what the config leaves open: the episode, `{…}` in the node strings, the
/// executables and the instruction (`--instruction`, then the config's, then the episode's).
pub(super) fn prepare(
    cfg_path: &Path,
    mut cfg: LaunchConfig,
    instruction: Option<String>,
) -> Result<Prepared> {
    let episode: Option<(Episode, PathBuf)> = match &cfg.episode {
        Some(e) => {
            let layout = DatasetLayout::new(&e.data);
            let ep = layout.episode(&e.split, &e.id)?;
            let scene = layout.scene_dir(&ep.scene_id);
            Some((ep, scene))
        }
        None => None,
    };
    let vars = variables(&cfg, episode.as_ref().map(|(_, s)| s.as_path()))?;
    for n in &mut cfg.nodes {
        n.resolve(&vars).map_err(|problem| {
            anyhow::anyhow!("{}: node {}: {problem}", cfg_path.display(), n.name)
        })?;
    }
    let instruction = instruction
        .or_else(|| cfg.instruction.clone())
        .or_else(|| {
            episode
                .as_ref()
                .map(|(e, _)| e.instruction.instruction_text.clone())
        })
        // A serving launch may wait for its first instruction.
        .or_else(|| cfg.serve.then(String::new))
        .with_context(|| {
            format!(
                "{}: no instruction: give --instruction, or `instruction` or `episode` in the config (or `serve: true` to wait for one)",
                cfg_path.display()
            )
        })?;
    InstructionMsg::new(1, &instruction)?;
    Ok(Prepared {
        cfg,
        episode: episode.map(|(e, _)| e),
        instruction,
    })
}

/// What `{bin}`, `{out}` and, with an episode, `{data}`, `{split}` and `{episode}` stand
/// for; `{scene}` is the config's `scene` (`--scene`, or the map an explore phase built),
/// else the episode's house.
fn variables(cfg: &LaunchConfig, scene: Option<&Path>) -> Result<Vars> {
    let mut vars = Vars::default();
    let exe = std::env::current_exe().context("cannot find the supervisor's executable")?;
    let bin = exe.parent().unwrap_or(Path::new("."));
    vars.0.insert("bin", bin.display().to_string());
    vars.0.insert("out", cfg.out.display().to_string());
    if let Some(e) = &cfg.episode {
        vars.0.insert("data", e.data.display().to_string());
        vars.0.insert("split", e.split.clone());
        vars.0.insert("episode", e.id.clone());
    }
    if let Some(scene) = cfg.scene.as_deref().or(scene) {
        vars.0.insert("scene", scene.display().to_string());
    }
    Ok(vars)
}

/// The supervisor's own node on the config's namespace, after the resources of dead
/// iceoryx2 nodes (killed processes) are cleaned up.
pub(super) fn join(cfg: &LaunchConfig) -> Result<NodeHarness> {
    let cleaned = remove_dead_nodes();
    if cleaned > 0 {
        tracing::info!("removed the resources of {cleaned} dead iceoryx2 nodes");
    }
    Ok(NodeHarness::join(
        NodeRole::SUPERVISOR,
        Names::new(&cfg.namespace)?,
    )?)
}

impl Mission {
    /// Opens the recording and starts every node.
    pub(super) fn launch(node: &NodeHarness, p: Prepared) -> Result<Self> {
        let cfg = p.cfg;
        let logs = cfg.out.join("logs");
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("cannot create {}", logs.display()))?;
        let (bus, names) = (node.bus(), node.names());
        let watches = cfg
            .nodes
            .iter()
            .map(|n| HeartbeatWatch::new(bus, names, &n.name))
            .collect::<Result<Vec<_>, _>>()?;
        let recorder = match cfg.record {
            true => Some(Recorder::create(&cfg.recording_path(), cfg.record_camera)?),
            false => None,
        };
        let mut procs: Vec<Proc> = cfg
            .nodes
            .iter()
            .map(|n| Proc::new(n.clone(), &logs))
            .collect();
        for proc in &mut procs {
            proc.spawn(&cfg.namespace, &[]).with_context(|| {
                format!("cannot start node {} ({})", proc.cfg.name, proc.cfg.command)
            })?;
        }
        let now = Instant::now();
        Ok(Self {
            report: RunReport::new(&cfg, &p.instruction),
            procs,
            watches,
            instruction_tx: node.keep_latest(bus.sender(&names.instruction())?),
            replan_tx: bus.sender(&names.replan())?,
            mission_tx: node.keep_latest(bus.sender(&names.mission())?),
            served: Default::default(),
            recorder,
            phase: Phase::Starting,
            launched: now,
            startup_said: 0,
            started: now,
            instruction: p.instruction,
            instruction_id: now_ns(),
            instruction_goal: None,
            instruction_sent: None,
            goal: p
                .episode
                .as_ref()
                .filter(|_| cfg.task == crate::config::Task::Navigate)
                .map(|e| e.goal_position()),
            map: None,
            map_seq_planned: 0,
            pose: None,
            status: None,
            plan: None,
            rules: super::rules::Rules::new(cfg.replan.clone(), now),
            requests: Requests {
                next_id: 1,
                ..Requests::default()
            },
            result: None,
            config_problem: false,
            pose_ages: vec![],
            cpu: Default::default(),
            down: vec![None; cfg.nodes.len()],
            held: None,
            last_cmd: None,
            snapshot_at: now,
            flushed_at: now,
            cfg,
        })
    }
}
