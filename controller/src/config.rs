//! The controller's RON configuration (`configs/controller.ron`): limits, sampling, timeouts
//! and critic weights, and named profiles that change a few of them (`explore`). The
//! footprint comes from the robot's body, whose command limits no profile may pass.
//! Unknown fields are refused with file, line and column.

use navone_runtime::body::Body;
use navone_runtime::ron_file::{parse_ron, read_text, RonFileError};
use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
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

/// The `profiles` of a controller config, read on their own.
#[derive(Debug, Default, Deserialize)]
pub struct ProfilesOnly {
    #[serde(default)]
    pub profiles: BTreeMap<String, Profile>,
}

/// What a named profile changes: each field given replaces the file's.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    #[serde(default)]
    pub v_max: Option<f64>,
    #[serde(default)]
    pub w_max: Option<f64>,
    #[serde(default)]
    pub acc_lin: Option<f64>,
    #[serde(default)]
    pub acc_ang: Option<f64>,
    #[serde(default)]
    pub look_around_w: Option<f64>,
    #[serde(default)]
    pub look_around_deg: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub rate_hz: f64,
    /// Radius of the circular footprint, m: the body's (and `--padding`), not the file's.
    #[serde(skip, default = "defaults::radius")]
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
    /// Each velocity command holds for this long (its deadline); a robot that hears no
    /// newer one stops then, s.
    #[serde(default = "defaults::command_ttl")]
    pub command_ttl: f64,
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
    /// Progress over the last `oscillation_flips` reversals below which they count as
    /// oscillating, m.
    #[serde(default = "defaults::oscillation_progress")]
    pub oscillation_progress: f64,
    /// A reversal this recent (s) with less progress than `flip_recent_progress` (m) since
    /// arms the oscillation critic.
    #[serde(default = "defaults::flip_recent_s")]
    pub flip_recent_s: f64,
    #[serde(default = "defaults::flip_recent_progress")]
    pub flip_recent_progress: f64,
    /// Turn rates below this count as driving straight (no turn direction), rad/s.
    #[serde(default = "defaults::turn_threshold")]
    pub turn_threshold: f64,
    /// The plan is searched for the robot and the arcs' ends from this far behind the
    /// progress made, m.
    #[serde(default = "defaults::plan_backtrack")]
    pub plan_backtrack: f64,
    /// …up to `lookahead` plus this for the robot…
    #[serde(default = "defaults::robot_locate_margin")]
    pub robot_locate_margin: f64,
    /// …and up to `lookahead` plus this for the arcs' ends, m.
    #[serde(default = "defaults::arc_locate_margin")]
    pub arc_locate_margin: f64,
    /// Speed from which coming closer to obstacles than the robot stands costs in full;
    /// below it the obstacle critic counts that closeness in proportion to the speed, m/s
    /// (0: in full at any speed). In full, a robot at rest before a passage narrower than
    /// its inflation stayed there: every arc it could reach cost more closeness than it
    /// gained along the plan.
    #[serde(default = "defaults::obstacle_full_speed")]
    pub obstacle_full_speed: f64,
    /// The obstacle critic watches the braking distance plus this, m.
    #[serde(default = "defaults::watch_margin")]
    pub watch_margin: f64,
    /// A robot found inside its footprint's clearance is to be out within this long, s.
    #[serde(default = "defaults::escape_s")]
    pub escape_s: f64,
    /// An arc is admissible if the robot can stop this far before its first collision, m.
    #[serde(default = "defaults::brake_margin")]
    pub brake_margin: f64,
    /// The path-alignment critic looks this far ahead of an arc's end, m.
    #[serde(default = "defaults::align_ahead")]
    pub align_ahead: f64,
    /// Where the plan runs closer to an obstacle than the footprint and the inflation, it
    /// is followed bent away from it by up to this much, m (0: as sent).
    #[serde(default = "defaults::plan_push")]
    pub plan_push: f64,
    /// Turning in place, the turn rate is this times the heading error (1/s).
    #[serde(default = "defaults::rotate_gain")]
    pub rotate_gain: f64,
    /// Turn rate of the turn round on the spot at the end of an exploration plan, rad/s
    /// (slow enough for the camera's frames to overlap).
    #[serde(default = "defaults::look_around_w")]
    pub look_around_w: f64,
    /// How far that turn goes, degrees: a full circle by default; a camera that sees
    /// `fov` degrees across has seen all about it after `360 - fov`.
    #[serde(default = "defaults::look_around_deg")]
    pub look_around_deg: f64,
    pub weights: Weights,
    /// Named variants of these settings, chosen with `--profile NAME`: read apart (by
    /// [`ControllerConfig::load`], into [`ProfilesOnly`]) so that the settings stay `Copy`.
    #[serde(default, skip_serializing)]
    pub profiles: IgnoredAny,
}

/// Defaults of the fields a config may leave out.
mod defaults {
    pub fn radius() -> f64 {
        navone_runtime::body::Body::default().radius_m
    }
    pub fn command_ttl() -> f64 {
        0.3
    }
    pub fn oscillation_progress() -> f64 {
        0.3
    }
    pub fn flip_recent_s() -> f64 {
        1.0
    }
    pub fn flip_recent_progress() -> f64 {
        0.2
    }
    pub fn turn_threshold() -> f64 {
        0.05
    }
    pub fn plan_backtrack() -> f64 {
        0.2
    }
    pub fn robot_locate_margin() -> f64 {
        1.0
    }
    pub fn arc_locate_margin() -> f64 {
        1.5
    }
    pub fn obstacle_full_speed() -> f64 {
        0.2
    }
    pub fn watch_margin() -> f64 {
        0.3
    }
    pub fn escape_s() -> f64 {
        1.0
    }
    pub fn brake_margin() -> f64 {
        0.02
    }
    pub fn align_ahead() -> f64 {
        0.3
    }
    pub fn plan_push() -> f64 {
        0.15
    }
    pub fn rotate_gain() -> f64 {
        2.0
    }
    pub fn look_around_w() -> f64 {
        1.5
    }
    pub fn look_around_deg() -> f64 {
        360.0
    }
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
    #[error(
        "{path}: {field} is {value}; the robot's body (--body, NAVONE_BODY) allows at most {limit}"
    )]
    OverBody {
        path: String,
        field: &'static str,
        value: f64,
        limit: f64,
    },
    #[error("{path}: no profile {name:?} (the file has: {known})")]
    NoProfile {
        path: String,
        name: String,
        known: String,
    },
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            radius: defaults::radius(),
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
            command_ttl: defaults::command_ttl(),
            rotate_enter_deg: 60.0,
            rotate_exit_deg: 20.0,
            blocked_time: 5.0,
            progress_epsilon: 0.05,
            oscillation_window: 4.0,
            oscillation_flips: 6,
            oscillation_progress: defaults::oscillation_progress(),
            flip_recent_s: defaults::flip_recent_s(),
            flip_recent_progress: defaults::flip_recent_progress(),
            turn_threshold: defaults::turn_threshold(),
            plan_backtrack: defaults::plan_backtrack(),
            robot_locate_margin: defaults::robot_locate_margin(),
            arc_locate_margin: defaults::arc_locate_margin(),
            obstacle_full_speed: defaults::obstacle_full_speed(),
            watch_margin: defaults::watch_margin(),
            escape_s: defaults::escape_s(),
            brake_margin: defaults::brake_margin(),
            align_ahead: defaults::align_ahead(),
            plan_push: defaults::plan_push(),
            rotate_gain: defaults::rotate_gain(),
            look_around_w: defaults::look_around_w(),
            look_around_deg: defaults::look_around_deg(),
            profiles: IgnoredAny,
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
    /// Reads `path` with `profile`'s changes, for a robot of `body`.
    pub fn load(path: &Path, profile: Option<&str>, body: &Body) -> Result<Self, ConfigError> {
        // Read once, parsed twice: the settings, then their profiles.
        let text = read_text(path)?;
        let mut cfg: Self = parse_ron(&text, path)?;
        let profiles: ProfilesOnly = parse_ron(&text, path)?;
        let at = path.display().to_string();
        if let Some(name) = profile {
            cfg.apply(&profiles, name, &at)?;
        }
        cfg.radius = body.radius_m;
        cfg.check(&at)?;
        cfg.check_limits(body, &at)?;
        Ok(cfg)
    }

    /// Replaces the fields profile `name` gives.
    fn apply(&mut self, all: &ProfilesOnly, name: &str, at: &str) -> Result<(), ConfigError> {
        let p = *all
            .profiles
            .get(name)
            .ok_or_else(|| ConfigError::NoProfile {
                path: at.to_owned(),
                name: name.to_owned(),
                known: all.profiles.keys().cloned().collect::<Vec<_>>().join(", "),
            })?;
        let fields = [
            (&mut self.v_max, p.v_max),
            (&mut self.w_max, p.w_max),
            (&mut self.acc_lin, p.acc_lin),
            (&mut self.acc_ang, p.acc_ang),
            (&mut self.look_around_w, p.look_around_w),
            (&mut self.look_around_deg, p.look_around_deg),
        ];
        for (field, value) in fields {
            if let Some(v) = value {
                *field = v;
            }
        }
        Ok(())
    }

    /// Refuses speeds beyond what the robot may be commanded.
    fn check_limits(&self, body: &Body, at: &str) -> Result<(), ConfigError> {
        for (field, value, limit) in [
            ("v_max", self.v_max, body.max_v),
            ("w_max", self.w_max, body.max_w),
            ("look_around_w", self.look_around_w, body.max_w),
        ] {
            if value > limit {
                return Err(ConfigError::OverBody {
                    path: at.to_owned(),
                    field,
                    value,
                    limit,
                });
            }
        }
        Ok(())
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
            ("command_ttl", self.command_ttl),
            ("blocked_time", self.blocked_time),
            ("oscillation_window", self.oscillation_window),
            ("rotate_gain", self.rotate_gain),
            ("look_around_w", self.look_around_w),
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
        let non_negative = [
            ("oscillation_progress", self.oscillation_progress),
            ("flip_recent_s", self.flip_recent_s),
            ("flip_recent_progress", self.flip_recent_progress),
            ("turn_threshold", self.turn_threshold),
            ("plan_backtrack", self.plan_backtrack),
            ("robot_locate_margin", self.robot_locate_margin),
            ("arc_locate_margin", self.arc_locate_margin),
            ("obstacle_full_speed", self.obstacle_full_speed),
            ("watch_margin", self.watch_margin),
            ("brake_margin", self.brake_margin),
            ("escape_s", self.escape_s),
            ("align_ahead", self.align_ahead),
            ("plan_push", self.plan_push),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v.to_string(), "a finite number ≥ 0");
            }
        }
        if !(self.look_around_deg > 0.0 && self.look_around_deg <= 360.0) {
            return bad(
                "look_around_deg",
                self.look_around_deg.to_string(),
                "degrees in (0, 360]",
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
