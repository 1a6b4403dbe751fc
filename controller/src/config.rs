//! The controller's RON configuration (`configs/controller.ron`): limits, sampling, timeouts
//! and critic weights. Unknown fields are refused with file, line and column.

use navone_runtime::ron_file::{read_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Closeness to obstacles along the arc (0 beyond `inflation`, 1 at contact).
    pub obstacle: f64,
    /// Distance from the arc's end to the plan.
    pub path_distance: f64,
    /// Distance from a point ahead of the arc's end to the plan.
    pub path_alignment: f64,
    /// Plan length still ahead of the arc end's projection onto the plan, m.
    pub goal_distance: f64,
    /// Heading error at the arc's end towards the look-ahead point ahead of it.
    pub goal_alignment: f64,
    /// Speed below the maximum.
    pub forward: f64,
    /// Reversing the turn direction of the last command.
    pub oscillation: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub rate_hz: f64,
    /// Radius of the circular footprint, m.
    pub radius: f64,
    /// Clearance beyond the footprint below which the obstacle critic penalises an arc
    /// (linearly, up to 1 at contact), m.
    pub inflation: f64,
    pub v_min: f64,
    pub v_max: f64,
    pub w_max: f64,
    pub acc_lin: f64,
    pub acc_ang: f64,
    /// Horizon of each simulated arc, s.
    pub sim_time: f64,
    /// Integration step of the arcs, s.
    pub dt: f64,
    pub samples_v: usize,
    pub samples_w: usize,
    /// Distance along the plan from the robot's projection to the point it steers to, m.
    pub lookahead: f64,
    pub goal_tolerance: f64,
    /// Pose or plan older than this stops the robot, s.
    pub stale_timeout: f64,
    /// Turn in place when the look-ahead point is more than this far off the heading.
    pub rotate_enter_deg: f64,
    /// …until it is within this.
    pub rotate_exit_deg: f64,
    /// No progress along the plan for this long reports `blocked`, s.
    pub blocked_time: f64,
    /// Progress smaller than this does not count, m.
    pub progress_epsilon: f64,
    /// Window of the oscillation detector, s.
    pub oscillation_window: f64,
    /// Turn-direction reversals within the window that count as oscillating.
    pub oscillation_flips: usize,
    pub weights: Weights,
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] RonFileError),
    #[error("{path}: {field} is {value}; expected {expected}")]
    Invalid {
        path: String,
        field: &'static str,
        value: String,
        expected: &'static str,
    },
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            radius: 0.18,
            inflation: 0.15,
            v_min: 0.0,
            v_max: 0.5,
            w_max: 1.5,
            acc_lin: 1.0,
            acc_ang: 3.0,
            sim_time: 1.7,
            dt: 0.1,
            samples_v: 20,
            samples_w: 20,
            lookahead: 0.6,
            goal_tolerance: 0.25,
            stale_timeout: 0.5,
            rotate_enter_deg: 60.0,
            rotate_exit_deg: 20.0,
            blocked_time: 5.0,
            progress_epsilon: 0.05,
            oscillation_window: 4.0,
            oscillation_flips: 6,
            weights: Weights {
                obstacle: 0.05,
                path_distance: 1.0,
                path_alignment: 0.6,
                goal_distance: 1.2,
                goal_alignment: 0.3,
                forward: 0.5,
                oscillation: 0.5,
            },
        }
    }
}

impl ControllerConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: Self = read_ron(path)?;
        cfg.check(&path.display().to_string())?;
        Ok(cfg)
    }

    /// Refuses values the controller cannot work with.
    pub fn check(&self, path: &str) -> Result<(), ConfigError> {
        let bad = |field: &'static str, value: String, expected: &'static str| {
            Err(ConfigError::Invalid {
                path: path.to_owned(),
                field,
                value,
                expected,
            })
        };
        let positive = [
            ("rate_hz", self.rate_hz),
            ("radius", self.radius),
            ("v_max", self.v_max),
            ("w_max", self.w_max),
            ("acc_lin", self.acc_lin),
            ("acc_ang", self.acc_ang),
            ("sim_time", self.sim_time),
            ("dt", self.dt),
            ("goal_tolerance", self.goal_tolerance),
            ("stale_timeout", self.stale_timeout),
            ("blocked_time", self.blocked_time),
            ("oscillation_window", self.oscillation_window),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v.to_string(), "a finite number > 0");
            }
        }
        if !(self.inflation.is_finite() && self.inflation > 0.0) {
            return bad(
                "inflation",
                self.inflation.to_string(),
                "a finite number > 0",
            );
        }
        if !(self.v_min >= 0.0 && self.v_min < self.v_max) {
            return bad(
                "v_min",
                self.v_min.to_string(),
                "0 ≤ v_min < v_max (the controller does not reverse)",
            );
        }
        if self.dt > self.sim_time {
            return bad("dt", self.dt.to_string(), "dt ≤ sim_time");
        }
        if self.samples_v < 2 || self.samples_w < 2 || self.samples_v * self.samples_w > 10_000 {
            return bad(
                "samples_v × samples_w",
                format!("{} × {}", self.samples_v, self.samples_w),
                "each ≥ 2, product ≤ 10000",
            );
        }
        Ok(())
    }
}
