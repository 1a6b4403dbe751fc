//! VLN-CE's `{split}_gt.json.gz`: per episode id, the expert's discrete actions along the
//! reference path (`0` stop, `1` forward 0.25 m, `2` turn left 15°, `3` turn right 15°, as
//! in VLN-CE's task), the agent's location after each move and the number of forward steps:
//! what VLN-CE's nDTW / SDTW measures and its teacher-forcing trainers read.

use super::{read_json, write_json_gz, Episode, EpisodeError, Extra};
use crate::geometry::{wrap_angle, yaw_of_direction};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// VLN-CE's forward step, metres.
pub const FORWARD_STEP_M: f64 = 0.25;
/// VLN-CE's turn, degrees.
pub const TURN_DEG: f64 = 15.0;

pub const STOP: u8 = 0;
pub const MOVE_FORWARD: u8 = 1;
pub const TURN_LEFT: u8 = 2;
pub const TURN_RIGHT: u8 = 3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthEpisode {
    /// `[x, y, z]` at the start and after every forward step.
    pub locations: Vec<[f64; 3]>,
    pub actions: Vec<u8>,
    pub forward_steps: usize,
    #[serde(flatten)]
    pub extra: Extra,
}

/// The file: episode id (as a string, as VLN-CE looks it up) to its ground truth.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GroundTruth(pub BTreeMap<String, GroundTruthEpisode>);

impl GroundTruth {
    /// The expert's actions for every episode.
    pub fn of(episodes: &[Episode]) -> Self {
        Self(
            episodes
                .iter()
                .map(|e| (e.episode_id.to_string(), GroundTruthEpisode::follow(e)))
                .collect(),
        )
    }

    pub fn read(path: &Path) -> Result<Self, EpisodeError> {
        read_json(path)
    }

    /// Writes gzip-compressed JSON atomically and reproducibly.
    pub fn write(&self, path: &Path) -> Result<(), EpisodeError> {
        write_json_gz(path, self)
    }
}

impl GroundTruthEpisode {
    /// Follows the reference path with VLN-CE's actions: at each waypoint in turn, turn
    /// until facing it within half a turn, step forward, until it is within half a step.
    pub fn follow(e: &Episode) -> Self {
        let turn = TURN_DEG.to_radians();
        let [mut x, y, mut z] = e.start_position;
        let mut yaw = e.start_pose().map_or(0.0, |p| p.yaw());
        let mut locations = vec![[x, y, z]];
        let mut actions = Vec::new();
        for target in e.reference_path.iter().skip(1) {
            // Enough moves to reach any waypoint from anywhere near it, so a path that
            // cannot be followed still ends.
            let budget = 4 * ((target[0] - x).hypot(target[2] - z) / FORWARD_STEP_M) as usize + 40;
            for _ in 0..budget {
                let (dx, dz) = (target[0] - x, target[2] - z);
                if dx.hypot(dz) < FORWARD_STEP_M / 2.0 {
                    break;
                }
                let off = wrap_angle(yaw_of_direction(dx, dz) - yaw);
                if off.abs() > turn / 2.0 {
                    let left = off > 0.0;
                    actions.push(if left { TURN_LEFT } else { TURN_RIGHT });
                    yaw = wrap_angle(yaw + if left { turn } else { -turn });
                    continue;
                }
                x -= yaw.sin() * FORWARD_STEP_M;
                z -= yaw.cos() * FORWARD_STEP_M;
                actions.push(MOVE_FORWARD);
                locations.push([x, y, z]);
            }
        }
        actions.push(STOP);
        Self {
            forward_steps: locations.len() - 1,
            locations,
            actions,
            extra: Extra::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{EpisodeFile, EpisodeId};

    fn l_shaped() -> Episode {
        let text = r#"{"episodes": [{"episode_id": 7, "trajectory_id": 1, "scene_id": "s",
            "start_position": [0, 0.5, 0], "start_rotation": [0, 0, 0, 1],
            "info": {"geodesic_distance": 4},
            "goals": [{"position": [2, 0.5, -2], "radius": 3}],
            "instruction": {"instruction_text": "ahead, then right"},
            "reference_path": [[0, 0.5, 0], [0, 0.5, -2], [2, 0.5, -2]]}]}"#;
        serde_json::from_str::<EpisodeFile>(text).unwrap().episodes[0].clone()
    }

    #[test]
    fn the_expert_walks_the_reference_path_in_vln_ce_actions() {
        let g = GroundTruthEpisode::follow(&l_shaped());
        // Facing -Z: 8 steps of 0.25 m, a right-angle right turn (6 × 15°), 8 steps, stop.
        let mut want = vec![MOVE_FORWARD; 8];
        want.extend([TURN_RIGHT; 6]);
        want.extend([MOVE_FORWARD; 8]);
        want.push(STOP);
        assert_eq!(g.actions, want);
        assert_eq!(g.forward_steps, 16);
        assert_eq!(g.locations.len(), 17);
        let end = g.locations[16];
        assert!(
            (end[0] - 2.0).abs() < 1e-9 && (end[2] + 2.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!(g.locations.iter().all(|l| l[1] == 0.5));
    }

    #[test]
    fn the_file_is_keyed_by_episode_id_and_round_trips() {
        let mut e = l_shaped();
        e.episode_id = EpisodeId::Str("a-7".into());
        let gt = GroundTruth::of(&[e]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("val_unseen_gt.json.gz");
        gt.write(&p).unwrap();
        let back = GroundTruth::read(&p).unwrap();
        assert_eq!(back, gt);
        assert_eq!(back.0["a-7"].forward_steps, 16);
    }
}
