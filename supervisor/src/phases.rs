//! A mission in phases (`phases` in the launch config, e.g. `configs/explore.ron`): each
//! phase runs as a mission of its own, in order, on the config's namespace, until one does
//! not end well (an explore phase ends well when the planner says the house is explored, a
//! navigate phase when the robot reaches the goal). After an explore phase the map the robot
//! built, which its mapper saves to `{out}/map`, is scored against the true house of the
//! episode, and the exploration against the free area the robot could reach. The run's
//! `report.json` is the last phase's report with every phase's summary, the exploration and
//! the map beside it. An instruction a client sends while the robot explores is held and
//! becomes the next navigate phase's. Of a serving launch (`configs/robot.ron`) the last
//! phase, which navigates, serves; a phase marked `unless_scene` builds the map and is
//! skipped when the launch is given one ([`schedule`]).

use crate::config::{LaunchConfig, Task};
use crate::mission::{self, Outcome};
use crate::report::{Exploration, MapQuality, PhaseSummary, RunReport};
use anyhow::{Context, Result};
use navone_ipc::messages::PlanKind;
use navone_mapper::score::{coverage_of, disagreement, reachable_free, score};
use navone_runtime::atomic_file::{write_json, write_png};
use navone_runtime::{DatasetLayout, TopDownMap};
use std::path::{Path, PathBuf};

/// Where an explore phase's mapper saves the map it built, under the run's folder.
pub const BUILT_MAP: &str = "map";

/// Where the built map disagrees with the true house, an image under the run's folder.
pub const MAP_VS_HOUSE: &str = "map_vs_house.png";

/// Runs every phase of `cfg` in order; `instruction` goes to the navigate phases.
pub fn run(cfg_path: &Path, cfg: &LaunchConfig, instruction: Option<String>) -> Result<Outcome> {
    run_phases(
        cfg_path,
        cfg,
        0..cfg.phases.len(),
        instruction,
        Explored::default(),
    )
}

/// What explore phases found: each phase's summary, the exploration and the built map
/// (from phases run in another call, as a batch explores a house once for all its
/// episodes).
#[derive(Debug, Clone, Default)]
pub struct Explored {
    pub phases: Vec<PhaseSummary>,
    pub exploration: Option<Exploration>,
    pub map: Option<MapQuality>,
}

impl Explored {
    /// What the report of a run that explored says.
    pub fn of(report: &RunReport) -> Self {
        Self {
            phases: report.phases.clone(),
            exploration: report.exploration.clone(),
            map: report.map.clone(),
        }
    }
}

/// The index after the last explore phase of `cfg` (0 when it does not explore).
pub fn explore_phases(cfg: &LaunchConfig) -> usize {
    cfg.phases
        .iter()
        .rposition(|p| p.task == Task::Explore)
        .map_or(0, |i| i + 1)
}

/// Runs phases `range` of `cfg` in order after what `before` found; the run's report (the
/// last phase's, with every phase's summary, the exploration and the map) goes to the
/// run's folder.
pub fn run_phases(
    cfg_path: &Path,
    cfg: &LaunchConfig,
    range: std::ops::Range<usize>,
    instruction: Option<String>,
    before: Explored,
) -> Result<Outcome> {
    let Explored {
        phases: mut summaries,
        mut exploration,
        mut map,
    } = before;
    let mut last: Option<Outcome> = None;
    for (i, scene) in schedule(cfg, range) {
        let mut phase = cfg.phase(i);
        phase.scene = scene;
        let (name, task) = (cfg.phases[i].name.clone(), phase.task);
        tracing::info!("phase {} of {}: {name}", i + 1, cfg.phases.len());
        let asked = (task == Task::Navigate)
            .then(|| instruction.clone())
            .flatten();
        let held = last.as_ref().and_then(|o| o.held);
        let outcome = mission::run_after(cfg_path, phase, asked, held)?;
        summaries.push(summary(&name, task, &outcome));
        let ended_well = match task {
            Task::Explore => outcome.report.result == "explored",
            Task::Navigate => outcome.report.result == "reached",
        };
        if task == Task::Explore {
            // An exploration cut short is scored too, where its mapper left a map.
            match score_exploration(cfg, &outcome.report) {
                Ok((e, m)) => (exploration, map) = (Some(e), m),
                Err(e) if ended_well => return Err(e),
                Err(e) => tracing::warn!("the exploration is not scored: {e:#}"),
            }
        }
        last = Some(outcome);
        if !ended_well {
            break;
        }
    }
    let mut outcome = last.context("a mission in phases has at least one phase")?;
    outcome.report.phases = summaries;
    outcome.report.exploration = exploration;
    outcome.report.map = map;
    outcome.report_path = cfg.out.join("report.json");
    write_json(&outcome.report_path, &outcome.report)
        .with_context(|| format!("cannot write {}", outcome.report_path.display()))?;
    Ok(outcome)
}

/// The phases of `range` that run, each with its `{scene}`: a phase that builds the map a
/// prior one replaces (`unless_scene`) is skipped when the launch has a scene; once it has
/// run, the phases after it plan on the map it built.
pub fn schedule(
    cfg: &LaunchConfig,
    range: std::ops::Range<usize>,
) -> Vec<(usize, Option<PathBuf>)> {
    let mut scene = cfg.scene.clone();
    let mut run = Vec::new();
    for i in range {
        let p = &cfg.phases[i];
        if p.unless_scene && cfg.scene.is_some() {
            tracing::info!(
                "phase {} of {}: {} skipped (the launch has a map)",
                i + 1,
                cfg.phases.len(),
                p.name
            );
            continue;
        }
        run.push((i, scene.clone()));
        if p.unless_scene {
            scene.get_or_insert_with(|| cfg.out.join(BUILT_MAP));
        }
    }
    run
}

fn summary(name: &str, task: Task, o: &Outcome) -> PhaseSummary {
    PhaseSummary {
        name: name.to_string(),
        task,
        result: o.report.result,
        reason: o.report.reason.clone(),
        duration_s: o.report.duration_s,
        driven_length_m: o.report.driven_length_m,
        report: o.report_path.display().to_string(),
    }
}

/// The exploration's figures and the built map's score; without an episode (a real robot,
/// no true house) only what the robot did.
fn score_exploration(
    cfg: &LaunchConfig,
    report: &RunReport,
) -> Result<(Exploration, Option<MapQuality>)> {
    let mut e = Exploration {
        duration_s: report.duration_s,
        path_length_m: report.driven_length_m,
        targets: report.plans_of(PlanKind::EXPLORE),
        coverage: None,
        reachable_free_m2: None,
    };
    let Some(ep) = &cfg.episode else {
        return Ok((e, None));
    };
    let built_dir: PathBuf = cfg.out.join(BUILT_MAP);
    let built = TopDownMap::load(&built_dir).with_context(|| {
        format!(
            "the explore phase's mapper left no map in {} (give it --save {{out}}/{BUILT_MAP})",
            built_dir.display()
        )
    })?;
    let layout = DatasetLayout::new(&ep.data);
    let episode = layout.episode(&ep.split, &ep.id)?;
    let truth = TopDownMap::load(&layout.scene_dir(&episode.scene_id))?;
    let start = (episode.start_position[0], episode.start_position[2]);
    let area = reachable_free(&truth, start, cfg.robot.radius_m);
    let cell = truth.meta.meters_per_pixel.powi(2);
    e.reachable_free_m2 = Some(area.iter().filter(|&&a| a).count() as f64 * cell);
    e.coverage = Some(coverage_of(&built, &truth, &area));
    let s = score(&built, &truth);
    let diff = disagreement(&built, &truth);
    let diff_path = cfg.out.join(MAP_VS_HOUSE);
    write_png(&diff_path, &diff.image)
        .with_context(|| format!("writing {}", diff_path.display()))?;
    let quality = MapQuality {
        path: built_dir.display().to_string(),
        free_iou: s.free_iou,
        semantic_accuracy: s.semantic_accuracy,
        coverage: s.coverage,
        alignment_cells: s.alignment_cells,
        mistakes: diff.areas,
        disagreement: diff_path.display().to_string(),
    };
    Ok((e, Some(quality)))
}
