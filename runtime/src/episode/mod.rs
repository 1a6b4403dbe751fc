//! R2R-CE episode files as VLN-CE reads them: `{split}.json.gz` holding
//! `{"episodes": [...], "instruction_vocab": {...}}` ([`vocab`]), beside `{split}_gt.json.gz`
//! with each episode's expert actions and locations ([`ground_truth`]). Fields this project
//! does not use are kept as they came, at every level, so a real file read and written back
//! loses nothing; missing required fields are refused by name.

pub mod ground_truth;
pub mod vocab;

pub use ground_truth::{GroundTruth, GroundTruthEpisode};
pub use vocab::Vocab;

use crate::atomic_file::write_atomic_with;
use crate::geometry::Pose;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use flate2::Compression;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Fields of a JSON object that this project does not read: kept, and written back.
pub type Extra = serde_json::Map<String, serde_json::Value>;

/// R2R-CE uses integers; some derived datasets use strings. Both load and write back as
/// they came.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EpisodeId {
    Num(u64),
    Str(String),
}

impl fmt::Display for EpisodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EpisodeId::Num(n) => write!(f, "{n}"),
            EpisodeId::Str(s) => f.write_str(s),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instruction {
    pub instruction_text: String,
    /// Word indices in the file's [`Vocab`], padded with its `<PAD>` to VLN-CE's 200.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_tokens: Option<Vec<u32>>,
    #[serde(flatten)]
    pub extra: Extra,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub position: [f64; 3],
    pub radius: f64,
    #[serde(flatten)]
    pub extra: Extra,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Shortest-path length from start to goal in metres.
    pub geodesic_distance: f64,
    #[serde(flatten)]
    pub extra: Extra,
}

/// One navigation episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub episode_id: EpisodeId,
    pub trajectory_id: EpisodeId,
    /// R2R-CE's `mp3d/<scan>/<scan>.glb`, or a bare scene name; see [`scene_name`].
    pub scene_id: String,
    pub start_position: [f64; 3],
    /// `[x, y, z, w]`.
    pub start_rotation: [f64; 4],
    pub instruction: Instruction,
    pub reference_path: Vec<[f64; 3]>,
    pub goals: Vec<Goal>,
    pub info: EpisodeInfo,
    #[serde(flatten)]
    pub extra: Extra,
}

/// The file's top level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeFile {
    pub episodes: Vec<Episode>,
    /// VLN-CE's loader requires it; every file this project writes has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_vocab: Option<Vocab>,
    #[serde(flatten)]
    pub extra: Extra,
}

#[derive(Debug, Error)]
pub enum EpisodeError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: io::Error },
    #[error("{path}: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{path}: episode {episode}: {problem}")]
    Invalid {
        path: PathBuf,
        episode: String,
        problem: String,
    },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: io::Error },
    #[error("{path}: no episode with id {episode}")]
    NotFound { path: PathBuf, episode: String },
}

/// The scene folder name an episode refers to: `mp3d/X/X.glb` → `X`, `X` → `X`.
pub fn scene_name(scene_id: &str) -> &str {
    let last = scene_id.rsplit('/').next().unwrap_or(scene_id);
    last.strip_suffix(".glb").unwrap_or(last)
}

impl Episode {
    /// The start pose; `None` if the stored quaternion is degenerate.
    pub fn start_pose(&self) -> Option<Pose> {
        Pose::from_r2r(self.start_position, self.start_rotation)
    }

    /// The first goal's position (R2R-CE episodes have exactly one).
    pub fn goal_position(&self) -> [f64; 3] {
        self.goals[0].position
    }

    /// Length of the reference path on the ground plane, in metres.
    pub fn reference_length(&self) -> f64 {
        path_length_xz(&self.reference_path)
    }

    /// Number of whitespace-separated words of the instruction.
    /// The instruction's style (`instruction.style`, which NavOne's generator writes for a
    /// mixed dataset); `route` where the file does not say, as in R2R's own files.
    pub fn instruction_style(&self) -> &str {
        self.instruction
            .extra
            .get("style")
            .and_then(|v| v.as_str())
            .unwrap_or("route")
    }

    pub fn instruction_words(&self) -> usize {
        self.instruction.instruction_text.split_whitespace().count()
    }

    fn check(&self) -> Result<(), String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.start_position) {
            return Err("start_position is not finite".into());
        }
        if self.start_pose().is_none() {
            return Err(format!(
                "start_rotation {:?} is not a valid [x, y, z, w] quaternion",
                self.start_rotation
            ));
        }
        if self.goals.is_empty() {
            return Err("goals is empty; expected at least one goal".into());
        }
        if self
            .goals
            .iter()
            .any(|g| !finite(&g.position) || !g.radius.is_finite())
        {
            return Err("a goal position or radius is not finite".into());
        }
        if self.reference_path.is_empty() || self.reference_path.iter().any(|p| !finite(p)) {
            return Err("reference_path is empty or not finite".into());
        }
        Ok(())
    }
}

/// Ground-plane length of a polyline of `[x, y, z]` points.
pub fn path_length_xz(points: &[[f64; 3]]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][2] - w[0][2]))
        .sum()
}

impl EpisodeFile {
    /// Reads a `.json.gz` (or plain `.json`) episode file and checks every episode.
    pub fn read(path: &Path) -> Result<Self, EpisodeError> {
        let file: EpisodeFile = read_json(path)?;
        for e in &file.episodes {
            e.check().map_err(|problem| EpisodeError::Invalid {
                path: path.to_owned(),
                episode: e.episode_id.to_string(),
                problem,
            })?;
        }
        Ok(file)
    }

    /// Writes gzip-compressed JSON atomically. The bytes depend only on the content (no
    /// timestamp in the gzip header), so the same data gives the same file.
    pub fn write(&self, path: &Path) -> Result<(), EpisodeError> {
        write_json_gz(path, self)
    }
}

/// Reads JSON, gzip-compressed or plain.
fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, EpisodeError> {
    let read_error = |source| EpisodeError::Read {
        path: path.to_owned(),
        source,
    };
    let raw = std::fs::read(path).map_err(read_error)?;
    let text = if raw.starts_with(&[0x1f, 0x8b]) {
        let mut s = Vec::new();
        GzDecoder::new(&raw[..])
            .read_to_end(&mut s)
            .map_err(read_error)?;
        s
    } else {
        raw
    };
    serde_json::from_slice(&text).map_err(|source| EpisodeError::Json {
        path: path.to_owned(),
        source,
    })
}

/// Writes `value` as gzip-compressed JSON, atomically and reproducibly.
fn write_json_gz<T: Serialize>(path: &Path, value: &T) -> Result<(), EpisodeError> {
    write_atomic_with(path, |w| {
        let mut gz = GzEncoder::new(w, Compression::default());
        serde_json::to_writer(&mut gz, value).map_err(io::Error::other)?;
        gz.finish()?;
        Ok(())
    })
    .map_err(|source| EpisodeError::Write {
        path: path.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const REAL_STYLE: &str = r#"{"episodes": [{"episode_id": 4991, "trajectory_id": 3279,
        "scene_id": "mp3d/2azQ1b91cZZ/2azQ1b91cZZ.glb",
        "start_position": [-16.267, 0.152, 0.710],
        "start_rotation": [0, 0.984, 0, 0.176],
        "info": {"geodesic_distance": 6.4},
        "goals": [{"position": [-12.0, 0.15, 2.0], "radius": 3.0}],
        "instruction": {"instruction_text": "Walk past the table.", "instruction_tokens": [2384, 1627, 0],
            "instruction_id": "4991_0"},
        "reference_path": [[-16.267, 0.152, 0.710], [-12.0, 0.15, 2.0]],
        "extra_field": {"kept": true}}],
        "instruction_vocab": {"word_list": ["<PAD>", "<UNK>", "walk"], "num_vocab": 3,
            "UNK_INDEX": 1, "PAD_INDEX": 0, "stoi": {"<PAD>": 0, "<UNK>": 1, "walk": 2}},
        "dataset_version": "v1-3"}"#;

    /// `v` with every number as a float (a file's `0` and our `0.0` are the same value).
    fn numbers_as_floats(v: serde_json::Value) -> serde_json::Value {
        use serde_json::Value;
        match v {
            Value::Number(n) => n.as_f64().map_or(Value::Null, Value::from),
            Value::Array(a) => Value::Array(a.into_iter().map(numbers_as_floats).collect()),
            Value::Object(o) => Value::Object(
                o.into_iter()
                    .map(|(k, v)| (k, numbers_as_floats(v)))
                    .collect(),
            ),
            other => other,
        }
    }

    #[test]
    fn real_r2r_ce_layout_loads_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("val_seen.json");
        std::fs::write(&plain, REAL_STYLE).unwrap();
        let f = EpisodeFile::read(&plain).unwrap();
        let e = &f.episodes[0];
        assert_eq!(e.episode_id, EpisodeId::Num(4991));
        assert_eq!(scene_name(&e.scene_id), "2azQ1b91cZZ");
        assert_eq!(
            e.instruction.instruction_tokens.as_deref(),
            Some(&[2384, 1627, 0][..])
        );
        let gz = dir.path().join("val_seen.json.gz");
        f.write(&gz).unwrap();
        let back = EpisodeFile::read(&gz).unwrap();
        assert_eq!(back, f);
        // Every field of the original, known or not, at every level, is in what we wrote.
        let written: serde_json::Value = serde_json::from_slice(&{
            let mut s = Vec::new();
            GzDecoder::new(&std::fs::read(&gz).unwrap()[..])
                .read_to_end(&mut s)
                .unwrap();
            s
        })
        .unwrap();
        let original: serde_json::Value = serde_json::from_str(REAL_STYLE).unwrap();
        assert_eq!(numbers_as_floats(written), numbers_as_floats(original));
        let again = dir.path().join("again.json.gz");
        back.write(&again).unwrap();
        assert_eq!(std::fs::read(&gz).unwrap(), std::fs::read(&again).unwrap());
    }

    #[test]
    fn missing_fields_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.json");
        // The file with `from` replaced by `to`, as read: its error.
        let refused = |from: &str, to: &str| {
            std::fs::write(&p, REAL_STYLE.replace(from, to)).unwrap();
            EpisodeFile::read(&p).unwrap_err().to_string()
        };
        let e = refused("\"reference_path\"", "\"ref_path\"");
        assert!(
            e.contains("train.json") && e.contains("missing field `reference_path`"),
            "{e}"
        );
        let e = refused("[0, 0.984, 0, 0.176]", "[0, 0, 0, 0]");
        assert!(
            e.contains("episode 4991") && e.contains("start_rotation"),
            "{e}"
        );
        let e = refused("{\"position\": [-12.0, 0.15, 2.0], \"radius\": 3.0}", "");
        assert!(e.contains("goals is empty"), "{e}");
    }

    #[test]
    fn scene_names() {
        assert_eq!(scene_name("mp3d/abc/abc.glb"), "abc");
        assert_eq!(scene_name("house_0003"), "house_0003");
        assert_eq!(
            path_length_xz(&[[0.0, 0.0, 0.0], [3.0, 9.0, 4.0], [3.0, 0.0, 5.0]]),
            6.0
        );
    }
}
