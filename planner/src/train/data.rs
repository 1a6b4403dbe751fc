//! Training samples from a dataset in the project's layout: each scene resampled once to the
//! model grid, each episode's targets (path tube and goal blob, see `targets`), start target
//! and pose features precomputed, and each distinct instruction encoded once by the frozen
//! text encoder and cached. Missing scenes and broken episode files are refused before
//! training starts, naming the file.

use crate::inputs::{model_grid, MapLayers};
use crate::targets::{goal_target, path_target};
use crate::text::{TextEncoder, TextError};
use crate::train::augment::GridSample;
use candle_core::Tensor;
use navone_runtime::{DatasetLayout, EpisodeError, EpisodeFile, SceneError, TopDownMap};
use std::collections::HashMap;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DataError {
    #[error(transparent)]
    Episodes(#[from] EpisodeError),
    #[error("{episode}: scene {scene}: {source}")]
    Scene {
        episode: String,
        scene: String,
        source: Box<SceneError>,
    },
    #[error("episode {0}: start pose is not valid")]
    BadStart(String),
    #[error(transparent)]
    Text(#[from] TextError),
    #[error(transparent)]
    Map(#[from] navone_runtime::MapError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

pub struct Sample {
    pub scene: usize,
    pub text: usize,
    /// Path and goal targets on the grid, row-major.
    pub path: Vec<f32>,
    pub goal: Vec<f32>,
    /// Start as continuous (row, col) on the grid, and its yaw.
    pub start: (f64, f64),
    pub yaw: f64,
}

pub struct TrainData {
    pub grid: usize,
    /// Each scene's layers on the model grid.
    pub scenes: Vec<MapLayers>,
    /// Per instruction: `[T, hidden]` token features.
    pub texts: Vec<Tensor>,
    pub samples: Vec<Sample>,
}

impl TrainData {
    pub fn load(
        layout: &DatasetLayout,
        split: &str,
        grid: usize,
        path_sigma: f64,
        goal_sigma: f64,
        text: &TextEncoder,
    ) -> Result<Self, DataError> {
        let file = EpisodeFile::read(&layout.episodes_file(split))?;
        let mut scene_index: HashMap<String, usize> = HashMap::new();
        let mut grids: Vec<TopDownMap> = Vec::new();
        // Every scene first, so that a missing one stops us before any work.
        for e in &file.episodes {
            if !scene_index.contains_key(&e.scene_id) {
                let map = TopDownMap::load(&layout.scene_dir(&e.scene_id)).map_err(|source| {
                    DataError::Scene {
                        episode: format!(
                            "{} episode {}",
                            layout.episodes_file(split).display(),
                            e.episode_id
                        ),
                        scene: e.scene_id.clone(),
                        source: Box::new(source),
                    }
                })?;
                scene_index.insert(e.scene_id.clone(), grids.len());
                grids.push(model_grid(&map, grid as u32)?);
            }
        }
        let scenes = grids.iter().map(MapLayers::from_map).collect();
        let mut text_index: HashMap<&str, usize> = HashMap::new();
        let mut texts = Vec::new();
        let mut samples = Vec::with_capacity(file.episodes.len());
        // The text encoder runs once per distinct instruction: the slow part of loading.
        let bar = navone_runtime::progress::bar(file.episodes.len() as u64, "episodes");
        bar.set_message(format!("{split}: text features"));
        for e in &file.episodes {
            bar.inc(1);
            let s = scene_index[&e.scene_id];
            let g = &grids[s];
            let t = g.transform();
            let start = e
                .start_pose()
                .ok_or_else(|| DataError::BadStart(e.episode_id.to_string()))?;
            let instruction = e.instruction.instruction_text.as_str();
            let ti = match text_index.get(instruction) {
                Some(&i) => i,
                None => {
                    let f = text.encode(&[instruction])?;
                    texts.push(f.tokens.squeeze(0)?);
                    text_index.insert(instruction, texts.len() - 1);
                    texts.len() - 1
                }
            };
            let mut reference = e.reference_path.clone();
            reference.insert(0, e.start_position);
            let path = path_target(grid, grid, &t, &reference, path_sigma);
            let goal = goal_target(grid, grid, &t, e.goal_position(), goal_sigma);
            samples.push(Sample {
                scene: s,
                text: ti,
                path,
                goal,
                start: t.world_to_continuous(start.position.x, start.position.z),
                yaw: start.yaw(),
            });
        }
        bar.finish_and_clear();
        Ok(Self {
            grid,
            scenes,
            texts,
            samples,
        })
    }

    /// The sample as a grid sample (layers copied from its scene).
    pub fn grid_sample(&self, i: usize) -> GridSample {
        let s = &self.samples[i];
        let scene = &self.scenes[s.scene];
        GridSample {
            n: self.grid,
            rgb: scene.rgb.clone(),
            occ: scene.occ.clone(),
            sem: scene.sem.clone(),
            path: s.path.clone(),
            goal: s.goal.clone(),
            start: s.start,
            yaw: s.yaw,
        }
    }
}
