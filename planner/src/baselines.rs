//! The planners every model is compared with. `oracle` plans on maps made from the episode's
//! own reference path and goal, so its SR checks the metrics and the extractor end to end.
//! `blind` ignores the instruction: its goal is a random free cell at a distance drawn from
//! the training split's path lengths — the floor that any model must beat.

use crate::extract::{CostModel, Extractor};
use crate::planner::{Plan, PlanError, PlanRequest, Planner};
use crate::targets::{goal_target, path_target};
use navone_runtime::map::OCC_FREE;
use navone_runtime::UnknownCells::Lethal;
use navone_runtime::{DatasetLayout, EpisodeError, EpisodeFile};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Width of the oracle's path tube and goal blob, metres.
const ORACLE_SIGMA_M: f64 = 0.15;

#[derive(Default)]
pub struct Oracle {
    extractor: Extractor,
}

impl Planner for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn set_inflation(&mut self, metres: f64) {
        self.extractor.inflation_m = metres;
    }

    fn plan(&mut self, req: &PlanRequest, cost: CostModel) -> Result<Plan, PlanError> {
        let ep = req.episode.ok_or_else(|| PlanError::Planner {
            planner: "oracle".into(),
            problem: "needs the episode's reference path; none was given".into(),
        })?;
        let (w, h) = (req.map.width() as usize, req.map.height() as usize);
        let t = req.map.transform();
        let sigma = ORACLE_SIGMA_M / t.meters_per_pixel;
        let path = path_target(w, h, &t, &ep.reference_path, sigma);
        let goal = goal_target(w, h, &t, ep.goal_position(), sigma);
        let maps = (path, goal);
        Plan::extract(&mut self.extractor, req.map, maps, &req.start, cost, Lethal)
    }
}

pub struct Blind {
    extractor: Extractor,
    lengths: Vec<f64>,
    seed: u64,
}

impl Blind {
    /// Draws goal distances from the reference path lengths of `train` in `data`.
    pub fn from_dataset(data: &DatasetLayout, seed: u64) -> Result<Self, EpisodeError> {
        let train = EpisodeFile::read(&data.episodes_file("train"))?;
        let lengths = train
            .episodes
            .iter()
            .map(|e| e.reference_length())
            .collect();
        Ok(Self::new(lengths, seed))
    }

    pub fn new(lengths: Vec<f64>, seed: u64) -> Self {
        Self {
            extractor: Extractor::new(),
            lengths,
            seed,
        }
    }
}

impl Planner for Blind {
    fn name(&self) -> &str {
        "blind"
    }

    fn set_inflation(&mut self, metres: f64) {
        self.extractor.inflation_m = metres;
    }

    fn plan(&mut self, req: &PlanRequest, cost: CostModel) -> Result<Plan, PlanError> {
        if self.lengths.is_empty() {
            return Err(PlanError::Planner {
                planner: "blind".into(),
                problem: "no training path lengths to draw from".into(),
            });
        }
        // Seeded by the start cell, so a run is reproducible and independent of order.
        let t = req.map.transform();
        let s = t.world_to_pixel(req.start.position.x, req.start.position.z);
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.seed ^ ((s.row as u64) << 32 | s.col as u64 & 0xffff_ffff),
        );
        let want = self.lengths[rng.random_range(0..self.lengths.len())] / t.meters_per_pixel;
        let (w, h) = (req.map.width() as usize, req.map.height() as usize);
        let occ = req.map.occ.as_raw();
        let mut best = None;
        for _ in 0..2000 {
            let i = rng.random_range(0..w * h);
            if occ[i] != OCC_FREE {
                continue;
            }
            let d = ((i / w) as f64 - s.row as f64).hypot((i % w) as f64 - s.col as f64);
            let err = (d - want).abs();
            if best.is_none_or(|(e, _)| err < e) {
                best = Some((err, i));
            }
        }
        let mut goal = vec![0f32; w * h];
        if let Some((_, i)) = best {
            goal[i] = 1.0;
        }
        // No path belief: every free cell costs the same, the extractor finds the shortest
        // path (snapping the goal if it is not reachable).
        let maps = (vec![0.0; w * h], goal);
        Plan::extract(&mut self.extractor, req.map, maps, &req.start, cost, Lethal)
    }
}
