//! Closed-loop evaluation: `navone-supervisor CONFIG --episodes SPLIT[:FIRST-LAST] --report
//! batch.json` runs the config's whole process loop once per episode of its dataset and
//! scores what the robot did, not what the planner drew: SR, SPL, NE and TL from the driven
//! path and the point where the robot stopped, beside each mission's result and time.

use crate::config::LaunchConfig;
use crate::mission;
use crate::phases::{self, Explored};
use crate::report::Percentiles;
use anyhow::{bail, Context, Result};
use navone_runtime::atomic_file::write_json;
use navone_runtime::metrics::{EpisodeMetrics, MetricsSummary};
use navone_runtime::progress::ProgressBar;
use navone_runtime::{DatasetLayout, EpisodeFile};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which episodes: a split, and optionally an inclusive range of positions in its file.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub split: String,
    pub range: Option<(usize, usize)>,
}

impl std::str::FromStr for Selection {
    type Err = String;

    /// `val_unseen` or `val_unseen:0-19`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad =
            || format!("--episodes {s:?}: expected SPLIT or SPLIT:FIRST-LAST (val_unseen:0-19)");
        let (split, range) = match s.split_once(':') {
            None => (s, None),
            Some((split, r)) => {
                let (a, b) = r.split_once('-').ok_or_else(bad)?;
                let (a, b): (usize, usize) =
                    (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                if a > b {
                    return Err(bad());
                }
                (split, Some((a, b)))
            }
        };
        if split.is_empty() {
            return Err(bad());
        }
        Ok(Self {
            split: split.to_string(),
            range,
        })
    }
}

/// One episode as the robot drove it.
#[derive(Debug, Serialize)]
pub struct EpisodeRun {
    pub episode_id: String,
    /// The mission's result (`reached`, `failed`, `aborted`) and why.
    pub result: &'static str,
    pub reason: String,
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
    pub duration_s: f64,
    pub plans: usize,
    pub replans: usize,
    pub restarts: usize,
    /// Instruction sent to the first plan, ms.
    pub first_plan_ms: Option<f64>,
    /// The mission's own report.
    pub report: PathBuf,
}

#[derive(Debug, Serialize)]
pub struct Summary {
    #[serde(flatten)]
    pub metrics: MetricsSummary,
    /// Missions that did not end `reached` or `failed` (a node kept dying, a timeout at
    /// start-up): they count as failures in SR.
    pub aborted: usize,
    pub mean_duration_s: f64,
    /// Instruction sent to the first plan over the episodes, ms: one mission's figure is
    /// mostly its start-up's contention, many give the spread.
    pub first_plan_ms: Percentiles,
}

#[derive(Debug, Serialize)]
pub struct BatchReport {
    pub config: PathBuf,
    pub split: String,
    pub summary: Summary,
    pub episodes: Vec<EpisodeRun>,
    /// With a config that explores: each house's exploration and built map.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub houses: Vec<HouseRun>,
}

/// Runs the mission of `cfg` on every selected episode, one after another, each with its
/// own namespace and output folder under the config's `out`, and rewrites the report at
/// `out` after each (a batch cut short keeps every episode it finished).
pub fn run(
    cfg_path: &Path,
    cfg: &LaunchConfig,
    sel: &Selection,
    out: &Path,
) -> Result<BatchReport> {
    let Some(base) = &cfg.episode else {
        bail!(
            "{}: --episodes needs the config's `episode` (its `data` names the dataset)",
            cfg_path.display()
        );
    };
    let layout = DatasetLayout::new(&base.data);
    let file = EpisodeFile::read(&layout.episodes_file(&sel.split))?;
    let n = file.episodes.len();
    let (first, last) = sel.range.unwrap_or((0, n.saturating_sub(1)));
    if last >= n {
        bail!(
            "--episodes {}:{first}-{last}: {} has {n} episodes (positions 0-{})",
            sel.split,
            layout.episodes_file(&sel.split).display(),
            n.saturating_sub(1)
        );
    }
    let chosen = &file.episodes[first..=last];
    let bar = navone_runtime::progress::bar(chosen.len() as u64, "episodes");
    let mut runs = Vec::with_capacity(chosen.len());
    let mut houses = Houses::new(cfg_path, cfg);
    for (i, e) in chosen.iter().enumerate() {
        let id = e.episode_id.to_string();
        let mut one = cfg.clone();
        one.namespace = format!("{}_b{i}", cfg.namespace);
        one.out = cfg.out.join(format!("{}_{id}", sel.split));
        if let Some(ep) = one.episode.as_mut() {
            ep.split = sel.split.clone();
            ep.id = id.clone();
        }
        let run = run_episode(cfg_path, cfg, one, e, &mut houses, &bar)
            .with_context(|| format!("episode {id} of {}", sel.split))?;
        runs.push(run);
        let sr = runs.iter().filter(|r| r.metrics.success).count() as f64 / runs.len() as f64;
        bar.set_message(format!("SR {:.1}", 100.0 * sr));
        bar.inc(1);
        let so_far = BatchReport::of(cfg_path, &sel.split, runs, houses.done);
        write_json(out, &so_far).with_context(|| format!("cannot write {}", out.display()))?;
        (runs, houses.done) = (so_far.episodes, so_far.houses);
    }
    bar.finish_and_clear();
    Ok(BatchReport::of(cfg_path, &sel.split, runs, houses.done))
}

/// Runs episode `e` with its config `one` (after its house's exploration, when the config
/// explores) and scores the driven path.
fn run_episode(
    cfg_path: &Path,
    cfg: &LaunchConfig,
    one: LaunchConfig,
    e: &navone_runtime::Episode,
    houses: &mut Houses,
    bar: &ProgressBar,
) -> Result<EpisodeRun> {
    let score = |driven: &[[f64; 2]]| {
        let mut path: Vec<[f64; 3]> = driven.iter().map(|p| [p[0], 0.0, p[1]]).collect();
        if path.is_empty() {
            path.push(e.start_position);
        }
        EpisodeMetrics::score(&path, e.goal_position(), e.info.geodesic_distance)
    };
    let episode_id = e.episode_id.to_string();
    let outcome = match houses.explored(&one, &e.scene_id, bar)? {
        HouseMap::Unexplored { reason, report } => {
            return Ok(EpisodeRun {
                episode_id,
                result: "aborted",
                reason: format!("its house was not explored: {reason}"),
                metrics: score(&[]),
                duration_s: 0.0,
                plans: 0,
                replans: 0,
                restarts: 0,
                first_plan_ms: None,
                report,
            })
        }
        HouseMap::Explored(found) => {
            let n = cfg.phases.len();
            phases::run_phases(cfg_path, &one, houses.split..n, None, found)?
        }
        HouseMap::NotExploring => mission::run(cfg_path, one, None)?,
    };
    let r = &outcome.report;
    Ok(EpisodeRun {
        episode_id,
        result: r.result,
        reason: r.reason.clone(),
        metrics: score(&r.driven_path),
        duration_s: r.duration_s,
        plans: r.plans.len(),
        replans: r.replans.len(),
        restarts: r.restarts,
        first_plan_ms: r.latencies.first_plan_ms,
        report: outcome.report_path.clone(),
    })
}

/// A house as the batch explored it, once for all its episodes.
#[derive(Debug, Clone, Serialize)]
pub struct HouseRun {
    pub scene_id: String,
    /// The episode whose start the exploration began at.
    pub explored_from: String,
    /// `explored`, or why the exploration did not end well (its episodes then fail).
    pub result: &'static str,
    pub reason: String,
    pub exploration: Option<crate::report::Exploration>,
    /// The built map's score against the true house.
    pub map: Option<crate::report::MapQuality>,
    /// The built map, which every episode of the house navigates on.
    pub map_dir: PathBuf,
    pub report: PathBuf,
}

/// With a config that explores: each house's exploration, run the first time one of its
/// episodes comes.
struct Houses<'a> {
    cfg_path: &'a Path,
    cfg: &'a LaunchConfig,
    /// The phases up to here explore; the rest navigate.
    split: usize,
    explored: BTreeMap<String, HouseMap>,
    done: Vec<HouseRun>,
}

impl<'a> Houses<'a> {
    fn new(cfg_path: &'a Path, cfg: &'a LaunchConfig) -> Self {
        Self {
            cfg_path,
            cfg,
            split: phases::explore_phases(cfg),
            explored: BTreeMap::new(),
            done: Vec::new(),
        }
    }

    /// For the episode of `one` in house `scene`: what the house's exploration found (run
    /// the first time), with its map copied into `one`'s folder, where the navigate phases
    /// read it (`{out}/map`).
    fn explored(&mut self, one: &LaunchConfig, scene: &str, bar: &ProgressBar) -> Result<HouseMap> {
        if self.split == 0 {
            return Ok(HouseMap::NotExploring);
        }
        if !self.explored.contains_key(scene) {
            bar.set_message(format!("exploring {scene}"));
            let found = self.explore(one, scene)?;
            self.explored.insert(scene.to_string(), found);
        }
        let found = self.explored[scene].clone();
        if let HouseMap::Explored(_) = found {
            let from = self.house_out(scene).join(phases::BUILT_MAP);
            copy_dir(&from, &one.out.join(phases::BUILT_MAP))?;
        }
        Ok(found)
    }

    fn house_out(&self, scene: &str) -> PathBuf {
        self.cfg.out.join(format!("explore_{scene}"))
    }

    /// Runs the explore phases of `one`'s config from `one`'s episode, in the house's own
    /// folder.
    fn explore(&mut self, one: &LaunchConfig, scene: &str) -> Result<HouseMap> {
        let mut house = one.clone();
        house.out = self.house_out(scene);
        house.namespace = format!("{}_x", one.namespace);
        let o = phases::run_phases(
            self.cfg_path,
            &house,
            0..self.split,
            None,
            Explored::default(),
        )
        .with_context(|| format!("exploring {scene}"))?;
        let r = &o.report;
        let explored = r.phases.iter().all(|p| p.result == "explored");
        self.done.push(HouseRun {
            scene_id: scene.to_string(),
            explored_from: one.episode.as_ref().map_or(String::new(), |e| e.id.clone()),
            result: if explored { "explored" } else { r.result },
            reason: r.reason.clone(),
            exploration: r.exploration.clone(),
            map: r.map.clone(),
            map_dir: house.out.join(phases::BUILT_MAP),
            report: o.report_path.clone(),
        });
        Ok(match explored {
            true => HouseMap::Explored(Explored::of(r)),
            false => HouseMap::Unexplored {
                reason: format!("{}: {}", r.result, r.reason),
                report: o.report_path.clone(),
            },
        })
    }
}

/// What a house's exploration left for its episodes.
#[derive(Debug, Clone)]
enum HouseMap {
    /// The config does not explore: each episode runs the whole mission.
    NotExploring,
    Explored(Explored),
    /// The exploration did not end well: no map to navigate on.
    Unexplored {
        reason: String,
        report: PathBuf,
    },
}

/// Copies the files of folder `from` into `to` (created), each atomically.
fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
    for entry in
        std::fs::read_dir(from).with_context(|| format!("cannot read {}", from.display()))?
    {
        let path = entry?.path();
        if path.is_file() {
            let bytes =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            let dest = to.join(path.file_name().expect("a file has a name"));
            navone_runtime::atomic_file::write_atomic(&dest, &bytes)
                .with_context(|| format!("cannot write {}", dest.display()))?;
        }
    }
    Ok(())
}

impl BatchReport {
    fn of(config: &Path, split: &str, runs: Vec<EpisodeRun>, houses: Vec<HouseRun>) -> Self {
        Self {
            config: config.to_path_buf(),
            split: split.to_string(),
            summary: Summary {
                metrics: MetricsSummary::aggregate(runs.iter().map(|r| &r.metrics)),
                aborted: runs.iter().filter(|r| r.result == "aborted").count(),
                mean_duration_s: runs.iter().map(|r| r.duration_s).sum::<f64>()
                    / runs.len().max(1) as f64,
                first_plan_ms: Percentiles::of(
                    runs.iter().filter_map(|r| r.first_plan_ms).collect(),
                ),
            },
            episodes: runs,
            houses,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections_parse_and_bad_ones_are_named() {
        let s: Selection = "val_unseen:3-7".parse().unwrap();
        assert_eq!((s.split.as_str(), s.range), ("val_unseen", Some((3, 7))));
        assert_eq!("train".parse::<Selection>().unwrap().range, None);
        for bad in ["val_unseen:7-3", "val_unseen:a-3", "val_unseen:3", ":1-2"] {
            let e = bad.parse::<Selection>().unwrap_err();
            assert!(e.contains(bad) && e.contains("SPLIT:FIRST-LAST"), "{e}");
        }
    }
}
