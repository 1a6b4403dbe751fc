//! The evaluation harness: runs a planner on every episode of a split and scores the planned
//! path with the paper's metrics (§5.1), with planning time per episode. The report is JSON
//! that scripts can compare episode by episode.

use crate::extract::CostModel;
use crate::planner::{PlanError, PlanRequest, Planner};
use navone_runtime::progress::ProgressBar;
use navone_runtime::{
    DatasetLayout, EpisodeError, EpisodeFile, EpisodeMetrics, MetricsSummary, SceneError,
    TopDownMap,
};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write;
use std::path::PathBuf;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum EvalError {
    #[error(transparent)]
    Episodes(#[from] EpisodeError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("episode {episode}: {source}")]
    Plan { episode: String, source: PlanError },
    #[error("episode {0}: start pose is not valid")]
    BadStart(String),
}

#[derive(Debug, Clone, Serialize)]
pub struct EpisodeResult {
    pub episode_id: String,
    pub scene_id: String,
    /// The instruction's style ([`navone_runtime::Episode::instruction_style`]).
    pub style: String,
    /// The planned path in world coordinates, start first.
    pub path: Vec<[f64; 3]>,
    pub final_point: [f64; 3],
    pub ne: f64,
    pub success: bool,
    pub spl: f64,
    pub tl: f64,
    pub plan_ms: f64,
    pub goal_snapped: bool,
    pub start_snapped: bool,
    pub obstacle_cells_crossed: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub planner: String,
    pub split: String,
    pub cost: CostModel,
    pub episodes: usize,
    pub sr: f64,
    pub spl: f64,
    pub tl: f64,
    pub ne: f64,
    pub plan_ms_median: f64,
    pub plan_ms_p90: f64,
    /// The same scores per instruction style.
    pub by_style: BTreeMap<String, MetricsSummary>,
    /// The same scores per house: a mean over a split hides a house the planner fails in.
    pub by_scene: BTreeMap<String, MetricsSummary>,
    /// The house of the lowest SR (the first of a tie) and that SR.
    pub worst_scene: Option<(String, f64)>,
    /// Over the styles that name only the goal (`goal_*`), when there are any.
    pub goal_only: Option<MetricsSummary>,
}

/// One planner × cost model over one split.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    pub summary: Summary,
    pub episodes: Vec<EpisodeResult>,
}

/// The JSON report: the first run at top level, the others (other cost models) beside it.
#[derive(Debug, Serialize)]
pub struct Report<'a> {
    pub summary: &'a Summary,
    pub episodes: &'a [EpisodeResult],
    pub other_runs: &'a [Run],
}

pub use navone_runtime::metrics::quantile;

/// Runs `planner` on the first `limit` episodes (all by default) of `split`, each on its
/// house's scene folder: the dataset's, or with `maps` the folder that path names once its
/// `{scene}` is replaced by the house's id (maps a robot built).
pub fn evaluate(
    planner: &mut dyn Planner,
    data: &DatasetLayout,
    maps: Option<&str>,
    split: &str,
    cost: CostModel,
    limit: Option<usize>,
    progress: bool,
) -> Result<Run, EvalError> {
    let file = EpisodeFile::read(&data.episodes_file(split))?;
    let episodes: Vec<_> = file
        .episodes
        .iter()
        .take(limit.unwrap_or(usize::MAX))
        .collect();
    let bar = if progress {
        navone_runtime::progress::bar(episodes.len() as u64, "episodes")
    } else {
        ProgressBar::hidden()
    };
    bar.set_message(format!("{} ({}) on {split}", planner.name(), cost.name()));
    let mut loaded: HashMap<String, TopDownMap> = HashMap::new();
    let mut results = Vec::with_capacity(episodes.len());
    let mut metrics = Vec::with_capacity(episodes.len());
    for ep in episodes {
        let id = ep.episode_id.to_string();
        if !loaded.contains_key(&ep.scene_id) {
            loaded.insert(
                ep.scene_id.clone(),
                TopDownMap::load(&match maps {
                    Some(template) => PathBuf::from(template.replace("{scene}", &ep.scene_id)),
                    None => data.scene_dir(&ep.scene_id),
                })?,
            );
        }
        let map = &loaded[&ep.scene_id];
        let start = ep
            .start_pose()
            .ok_or_else(|| EvalError::BadStart(id.clone()))?;
        let req = PlanRequest {
            map,
            map_seq: None,
            start,
            instruction: &ep.instruction.instruction_text,
            episode: Some(ep),
        };
        let t0 = Instant::now();
        let plan = planner.plan(&req, cost).map_err(|source| EvalError::Plan {
            episode: id.clone(),
            source,
        })?;
        let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        let m = EpisodeMetrics::score(
            &plan.waypoints,
            ep.goal_position(),
            ep.info.geodesic_distance,
        );
        metrics.push(m);
        results.push(EpisodeResult {
            episode_id: id,
            scene_id: ep.scene_id.clone(),
            style: ep.instruction_style().to_string(),
            final_point: *plan.waypoints.last().expect("a plan has its start"),
            path: plan.waypoints,
            ne: m.navigation_error,
            success: m.success,
            spl: m.spl,
            tl: m.trajectory_length,
            plan_ms,
            goal_snapped: plan.extraction.goal_snapped,
            start_snapped: plan.extraction.start_snapped,
            obstacle_cells_crossed: plan.extraction.obstacle_cells_crossed,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let agg = MetricsSummary::aggregate(&metrics);
    let by_style = grouped(&results, &metrics, |r| &r.style);
    let by_scene = grouped(&results, &metrics, |r| &r.scene_id);
    let goal: Vec<&EpisodeMetrics> = results
        .iter()
        .zip(&metrics)
        .filter(|(r, _)| r.style.starts_with("goal_"))
        .map(|(_, m)| m)
        .collect();
    let goal_only = (!goal.is_empty()).then(|| MetricsSummary::aggregate(goal));
    let worst_scene = by_scene
        .iter()
        .min_by(|a, b| a.1.sr.total_cmp(&b.1.sr))
        .map(|(s, m)| (s.clone(), m.sr));
    let times: Vec<f64> = results.iter().map(|r| r.plan_ms).collect();
    Ok(Run {
        summary: Summary {
            planner: planner.name().to_owned(),
            split: split.to_owned(),
            cost,
            episodes: agg.episodes,
            sr: agg.sr,
            spl: agg.spl,
            tl: agg.tl,
            ne: agg.ne,
            plan_ms_median: quantile(&times, 0.5),
            plan_ms_p90: quantile(&times, 0.9),
            by_style,
            by_scene,
            worst_scene,
            goal_only,
        },
        episodes: results,
    })
}

/// The scores of the episodes whose `key` is each value.
fn grouped(
    results: &[EpisodeResult],
    metrics: &[EpisodeMetrics],
    key: impl Fn(&EpisodeResult) -> &String,
) -> BTreeMap<String, MetricsSummary> {
    let mut groups: BTreeMap<String, Vec<EpisodeMetrics>> = BTreeMap::new();
    for (r, m) in results.iter().zip(metrics) {
        groups.entry(key(r).clone()).or_default().push(*m);
    }
    groups
        .into_iter()
        .map(|(k, m)| (k, MetricsSummary::aggregate(&m)))
        .collect()
}

/// The results table in the layout of the paper's tables (TL and NE in metres, SR and SPL in
/// percent), with planning time.
pub fn table(summaries: &[&Summary]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<10} {:<11} {:<10} {:>8} {:>7} {:>7} {:>7} {:>7} {:>13} {:>10}",
        "Planner", "Split", "Cost", "Episodes", "TL", "NE", "SR", "SPL", "plan ms (med)", "(p90)"
    );
    for m in summaries {
        let _ = writeln!(
            s,
            "{:<10} {:<11} {:<10} {:>8} {:>7.2} {:>7.2} {:>7.1} {:>7.1} {:>13.2} {:>10.2}",
            m.planner,
            m.split,
            m.cost.name(),
            m.episodes,
            m.tl,
            m.ne,
            100.0 * m.sr,
            100.0 * m.spl,
            m.plan_ms_median,
            m.plan_ms_p90
        );
    }
    s
}

/// The first summary's scores per instruction style, when its split has more than one.
pub fn styles_table(m: &Summary) -> String {
    if m.by_style.len() < 2 {
        return String::new();
    }
    let goal = m.goal_only.as_ref().map(|g| ("goal (all shapes)", g));
    let rows = m.by_style.iter().map(|(s, g)| (s.as_str(), g)).chain(goal);
    group_table("Style", rows)
}

/// The first summary's scores per house, and the worst house, when there is more than one.
pub fn scenes_table(m: &Summary) -> String {
    if m.by_scene.len() < 2 {
        return String::new();
    }
    let mut s = group_table("House", m.by_scene.iter().map(|(h, g)| (h.as_str(), g)));
    if let Some((house, sr)) = &m.worst_scene {
        let _ = writeln!(s, "worst house: {house}, SR {:.1}", 100.0 * sr);
    }
    s
}

/// One row of scores per group.
fn group_table<'a>(
    what: &str,
    rows: impl Iterator<Item = (&'a str, &'a MetricsSummary)>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{what:<16} {:>8} {:>7} {:>7} {:>7} {:>7}",
        "Episodes", "TL", "NE", "SR", "SPL"
    );
    for (name, g) in rows {
        let _ = writeln!(
            s,
            "{name:<16} {:>8} {:>7.2} {:>7.2} {:>7.1} {:>7.1}",
            g.episodes,
            g.tl,
            g.ne,
            100.0 * g.sr,
            100.0 * g.spl
        );
    }
    s
}
