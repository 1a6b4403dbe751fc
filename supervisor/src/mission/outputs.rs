//! The mission's outputs. During the mission `report.json` is a snapshot, rewritten every
//! few seconds (result `running`), so that even after a SIGKILL it says how far the mission
//! got. At the end the nodes are stopped (the controller, listed last, first: it sends a
//! zero command as it stops), the recording is closed, and the report and the picture of
//! the run are written.

use super::{Mission, Phase};
use crate::report::{draw, RunReport};
use anyhow::{Context, Result};
use navone_runtime::atomic_file::{write_json, write_png};
use std::path::PathBuf;
use std::time::Duration;

/// How long a node has to stop after SIGTERM before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(3);

pub struct Outcome {
    pub report: RunReport,
    pub report_path: PathBuf,
    /// A node refused its configuration.
    pub config_problem: bool,
    /// An instruction a client sent while this mission explored, for the next mission.
    pub held: Option<navone_ipc::messages::InstructionMsg>,
}

impl Mission {
    fn report_path(&self) -> PathBuf {
        self.cfg.out.join("report.json")
    }

    /// The report as it stands, with the figures of the mission so far.
    pub(super) fn current_report(&self) -> RunReport {
        let mut r = self.report.clone();
        r.duration_s = if self.phase == Phase::Running {
            self.t()
        } else {
            0.0
        };
        r.summarise(self.pose_ages.clone());
        r
    }

    /// Rewrites `report.json` with the mission so far (a failure is logged: the mission
    /// goes on).
    pub(super) fn snapshot(&self) {
        let path = self.report_path();
        if let Err(e) = write_json(&path, &self.current_report()) {
            tracing::warn!("cannot write {}: {e}", path.display());
        }
    }

    pub(super) fn conclude(mut self) -> Result<Outcome> {
        for p in self.procs.iter_mut().rev() {
            p.stop(STOP_GRACE);
        }
        let (result, reason) = self
            .result
            .clone()
            .unwrap_or(("aborted", "no result".into()));
        self.report.result = result;
        self.report.reason = reason;
        if let Some(r) = self.recorder.take() {
            let failure = r.failure().map(str::to_string);
            let path = self.cfg.recording_path();
            self.report.recording.path = Some(path.display().to_string());
            match r.finish() {
                Ok(()) => self.report.recording.complete = true,
                Err(e) => {
                    tracing::warn!("{e}");
                    self.report.recording.error = Some(failure.unwrap_or(e.to_string()));
                }
            }
        }
        let report = self.current_report();
        let report_path = self.report_path();
        write_json(&report_path, &report)
            .with_context(|| format!("cannot write {}", report_path.display()))?;
        if let Some((map, _)) = &self.map {
            let img = draw(map, &report, self.goal.map(|g| [g[0], g[2]]));
            let png = self.cfg.out.join("run.png");
            write_png(&png, &img).with_context(|| format!("cannot write {}", png.display()))?;
        }
        Ok(Outcome {
            report,
            report_path,
            config_problem: self.config_problem,
            held: self.held,
        })
    }
}
