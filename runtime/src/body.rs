//! The robot's body (`configs/body.ron`): its footprint and the speeds it may be commanded,
//! one file every node reads instead of a copy each. A node takes it from `--body FILE`, or
//! from `NAVONE_BODY`, which the supervisor sets to its launch file's `body` for every node
//! it starts; with neither, the defaults below, which are the shipped file's values.

use crate::ron_file::{read_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The environment variable the supervisor hands the body file's path in.
pub const BODY_ENV: &str = "NAVONE_BODY";

/// A circular ground robot driven by (v, ω) commands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Radius of the circular footprint, m: collision checks, the clearance paths and
    /// exploration targets keep, the floor marked free under the robot.
    pub radius_m: f64,
    /// Largest forward speed a command may ask for, m/s: a command beyond it is refused (the
    /// ROS 2 bridge, the simulated robot), and no controller profile may drive faster.
    pub max_v: f64,
    /// Largest turn rate a command may ask for, rad/s, as `max_v`.
    pub max_w: f64,
}

impl Default for Body {
    fn default() -> Self {
        Self {
            radius_m: 0.18,
            max_v: 1.0,
            max_w: 2.5,
        }
    }
}

#[derive(Debug, Error)]
pub enum BodyError {
    #[error(transparent)]
    File(#[from] RonFileError),
    #[error("{path}: {field} is {value}; expected {expected}")]
    Invalid {
        path: PathBuf,
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

impl Body {
    /// Reads and checks a body file.
    pub fn load(path: &Path) -> Result<Self, BodyError> {
        let body: Self = read_ron(path)?;
        body.check(path)?;
        Ok(body)
    }

    fn check(&self, path: &Path) -> Result<(), BodyError> {
        let fields = [
            ("radius_m", self.radius_m, 2.0, "metres in (0, 2]"),
            ("max_v", self.max_v, 10.0, "m/s in (0, 10]"),
            ("max_w", self.max_w, 20.0, "rad/s in (0, 20]"),
        ];
        for (field, value, most, expected) in fields {
            if !(value.is_finite() && value > 0.0 && value <= most) {
                return Err(BodyError::Invalid {
                    path: path.to_owned(),
                    field,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// `--body FILE` (or `NAVONE_BODY`): the robot's body, for the nodes that need it.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct BodyArgs {
    /// The robot's body (footprint radius, command limits), RON; without it (and without
    /// NAVONE_BODY, which the supervisor sets) the values of configs/body.ron.
    #[arg(long, env = BODY_ENV)]
    pub body: Option<PathBuf>,
}

impl BodyArgs {
    /// The body the arguments name, or the default one.
    pub fn load(&self) -> Result<Body, BodyError> {
        match &self.body {
            Some(path) => Body::load(path),
            None => Ok(Body::default()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/body.ron")
    }

    /// A node started without `--body` drives the robot the shipped file describes.
    #[test]
    fn the_defaults_are_the_shipped_file() {
        assert_eq!(Body::load(&shipped()).unwrap(), Body::default());
        assert_eq!(BodyArgs::default().load().unwrap(), Body::default());
    }

    #[test]
    fn a_bad_value_is_named_with_its_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.ron");
        let text = std::fs::read_to_string(shipped()).unwrap();
        std::fs::write(&p, text.replace("max_w: 2.5", "max_w: -1.0")).unwrap();
        let e = Body::load(&p).unwrap_err().to_string();
        assert!(e.contains("b.ron") && e.contains("max_w is -1"), "{e}");
        std::fs::write(&p, text.replace("radius_m", "radius")).unwrap();
        let e = Body::load(&p).unwrap_err().to_string();
        assert!(e.contains("b.ron:") && e.contains("radius"), "{e}");
    }
}
