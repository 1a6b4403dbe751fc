//! Closed-loop evaluation: `navone-supervisor CONFIG --episodes SPLIT[:FIRST-LAST] --report
//! batch.json` runs the config's whole process loop once per episode of its dataset and
//! scores what the robot did, not what the planner drew: SR, SPL, NE and TL from the driven
//! path and the point where the robot stopped, beside each mission's result and time.

use crate::config::LaunchConfig;
use crate::mission;
use anyhow::{bail, Context, Result};
use navone_runtime::atomic_file::write_json;
use navone_runtime::metrics::{EpisodeMetrics, MetricsSummary};
use navone_runtime::{DatasetLayout, EpisodeFile};
use serde::Serialize;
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
}

#[derive(Debug, Serialize)]
pub struct BatchReport {
    pub config: PathBuf,
    pub split: String,
    pub summary: Summary,
    pub episodes: Vec<EpisodeRun>,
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
    for (i, e) in chosen.iter().enumerate() {
        let id = e.episode_id.to_string();
        let mut one = cfg.clone();
        one.namespace = format!("{}_b{i}", cfg.namespace);
        one.out = cfg.out.join(format!("{}_{id}", sel.split));
        if let Some(ep) = one.episode.as_mut() {
            ep.split = sel.split.clone();
            ep.id = id.clone();
        }
        let outcome = mission::run(cfg_path, one, None)
            .with_context(|| format!("episode {id} of {}", sel.split))?;
        let r = &outcome.report;
        let mut path: Vec<[f64; 3]> = r.driven_path.iter().map(|p| [p[0], 0.0, p[1]]).collect();
        if path.is_empty() {
            path.push(e.start_position);
        }
        let metrics = EpisodeMetrics::score(&path, e.goal_position(), e.info.geodesic_distance);
        runs.push(EpisodeRun {
            episode_id: id,
            result: r.result,
            reason: r.reason.clone(),
            metrics,
            duration_s: r.duration_s,
            plans: r.plans.len(),
            replans: r.replans.len(),
            restarts: r.restarts,
            report: outcome.report_path.clone(),
        });
        let sr = runs.iter().filter(|r| r.metrics.success).count() as f64 / runs.len() as f64;
        bar.set_message(format!("SR {:.1}", 100.0 * sr));
        bar.inc(1);
        let so_far = BatchReport::of(cfg_path, &sel.split, runs);
        write_json(out, &so_far).with_context(|| format!("cannot write {}", out.display()))?;
        runs = so_far.episodes;
    }
    bar.finish_and_clear();
    Ok(BatchReport::of(cfg_path, &sel.split, runs))
}

impl BatchReport {
    fn of(config: &Path, split: &str, runs: Vec<EpisodeRun>) -> Self {
        Self {
            config: config.to_path_buf(),
            split: split.to_string(),
            summary: Summary {
                metrics: MetricsSummary::aggregate(runs.iter().map(|r| &r.metrics)),
                aborted: runs.iter().filter(|r| r.result == "aborted").count(),
                mean_duration_s: runs.iter().map(|r| r.duration_s).sum::<f64>()
                    / runs.len().max(1) as f64,
            },
            episodes: runs,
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
