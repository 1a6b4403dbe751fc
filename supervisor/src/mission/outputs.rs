//! The end of a mission: the nodes are stopped (the controller, listed last, first: it sends
//! a zero command as it stops), the recording is closed, and the report and the picture of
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
}

impl Mission {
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
        self.report.duration_s = if self.phase == Phase::Running {
            self.t()
        } else {
            0.0
        };
        self.report.summarise(std::mem::take(&mut self.pose_ages));
        if let Some(r) = self.recorder.take() {
            if let Err(e) = r.finish() {
                tracing::warn!("{e}");
            }
        }
        let report_path = self.cfg.out.join("report.json");
        write_json(&report_path, &self.report)
            .with_context(|| format!("cannot write {}", report_path.display()))?;
        if let Some((map, _)) = &self.map {
            let img = draw(map, &self.report, self.goal.map(|g| [g[0], g[2]]));
            let png = self.cfg.out.join("run.png");
            write_png(&png, &img).with_context(|| format!("cannot write {}", png.display()))?;
        }
        Ok(Outcome {
            report: self.report,
            report_path,
        })
    }
}
