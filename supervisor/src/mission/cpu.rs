//! Each node's CPU use during the mission and, with `idle_check_s`, in a window after the
//! result while nothing changes (how much a node costs when it has nothing to do).

use crate::procs::Proc;
use crate::report::CpuUse;
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Default)]
pub struct CpuMeter {
    /// CPU seconds of each node when the mission started.
    at_start: Vec<Option<f64>>,
    /// When the idle window began and each node's CPU seconds then.
    idle: Option<(Instant, Vec<Option<f64>>)>,
}

fn percent(used: (Option<f64>, Option<f64>), over_s: f64) -> Option<f64> {
    match used {
        (Some(a), Some(b)) if over_s > 0.0 => Some(100.0 * (b - a) / over_s),
        _ => None,
    }
}

impl CpuMeter {
    pub fn start(&mut self, procs: &[Proc]) {
        self.at_start = procs.iter().map(Proc::cpu_seconds).collect();
    }

    /// The mission ended after `mission_s`: its use goes into `out`, and the idle window
    /// starts if one is wanted.
    pub fn mission_over(
        &mut self,
        procs: &[Proc],
        mission_s: f64,
        idle_window: bool,
        out: &mut BTreeMap<String, CpuUse>,
    ) {
        for (p, c0) in procs.iter().zip(&self.at_start) {
            out.entry(p.cfg.name.clone()).or_default().mission =
                percent((*c0, p.cpu_seconds()), mission_s);
        }
        if idle_window {
            self.idle = Some((
                Instant::now(),
                procs.iter().map(Proc::cpu_seconds).collect(),
            ));
        }
    }

    /// Whether the idle window (if any) is over; when it just ended, its use goes into `out`.
    pub fn idle_over(
        &mut self,
        procs: &[Proc],
        window_s: f64,
        out: &mut BTreeMap<String, CpuUse>,
    ) -> bool {
        let Some((since, cpu0)) = &self.idle else {
            return true;
        };
        let t = since.elapsed().as_secs_f64();
        if t < window_s {
            return false;
        }
        for (p, c0) in procs.iter().zip(cpu0) {
            if let Some(v) = percent((*c0, p.cpu_seconds()), t) {
                out.entry(p.cfg.name.clone()).or_default().idle = Some(v);
            }
        }
        self.idle = None;
        true
    }
}
