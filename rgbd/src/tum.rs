//! TUM RGB-D trajectory files (`timestamp tx ty tz qx qy qz qw` per line, `#` comments):
//! what the replay mode publishes and what recordings of this system are exported as.

use navone_runtime::geometry::Pose;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum TumError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {problem}")]
    Line {
        path: PathBuf,
        line: usize,
        problem: String,
    },
    #[error("{path}: no poses")]
    Empty { path: PathBuf },
}

/// One stamped pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    /// Seconds (any epoch; only differences matter).
    pub t: f64,
    pub pose: Pose,
}

/// Reads a trajectory; stamps must not decrease.
pub fn read_trajectory(path: &Path) -> Result<Vec<StampedPose>, TumError> {
    let text = std::fs::read_to_string(path).map_err(|source| TumError::Io {
        path: path.into(),
        source,
    })?;
    parse_trajectory(&text, path)
}

pub fn parse_trajectory(text: &str, path: &Path) -> Result<Vec<StampedPose>, TumError> {
    let mut out: Vec<StampedPose> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |problem: String| TumError::Line {
            path: path.into(),
            line: i + 1,
            problem,
        };
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|f| {
                f.parse::<f64>()
                    .map_err(|_| bad(format!("{f:?} is not a number")))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 8 {
            return Err(bad(format!(
                "{} fields; expected 8 (timestamp tx ty tz qx qy qz qw)",
                v.len()
            )));
        }
        let pose = Pose::from_r2r([v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]])
            .ok_or_else(|| bad("the quaternion has zero or non-finite norm".into()))?;
        if let Some(prev) = out.last() {
            if v[0] < prev.t {
                return Err(bad(format!(
                    "timestamp {} is before the previous one ({})",
                    v[0], prev.t
                )));
            }
        }
        out.push(StampedPose { t: v[0], pose });
    }
    if out.is_empty() {
        return Err(TumError::Empty { path: path.into() });
    }
    Ok(out)
}

/// Formats a trajectory in the TUM layout.
pub fn format_trajectory(poses: &[StampedPose]) -> String {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for p in poses {
        let [x, y, z] = p.pose.position_xyz();
        let [qx, qy, qz, qw] = p.pose.rotation_xyzw();
        s.push_str(&format!(
            "{:.6} {x:.6} {y:.6} {z:.6} {qx:.7} {qy:.7} {qz:.7} {qw:.7}\n",
            p.t
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_names_the_bad_line() {
        let poses = vec![
            StampedPose {
                t: 1.0,
                pose: Pose::from_yaw(1.0, 0.0, 2.0, 0.3),
            },
            StampedPose {
                t: 1.5,
                pose: Pose::from_yaw(1.5, 0.0, 2.5, -0.3),
            },
        ];
        let text = format_trajectory(&poses);
        let back = parse_trajectory(&text, Path::new("t.txt")).unwrap();
        assert_eq!(back.len(), 2);
        assert!((back[1].pose.yaw() + 0.3).abs() < 1e-6);
        let err = parse_trajectory("1 2 3\n", Path::new("t.txt")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "t.txt:1: 3 fields; expected 8 (timestamp tx ty tz qx qy qz qw)"
        );
        let err =
            parse_trajectory("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", Path::new("t.txt")).unwrap_err();
        assert!(err.to_string().starts_with("t.txt:2: timestamp 1"));
    }
}
