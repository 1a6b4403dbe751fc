//! What every planner shares: a request (map, start pose, instruction), the plan it returns
//! (the dense maps it predicted, the extraction on them and world waypoints), and the trait
//! that the evaluation harness and the runtime's planner node call.

use crate::extract::{CostModel, ExtractError, Extraction, Extractor, Grid};
use navone_runtime::occupancy::{traversable, UnknownCells};
use navone_runtime::{Episode, GridTransform, Pixel, Pose, TopDownMap};
use serde::Serialize;
use thiserror::Error;

/// Milliseconds spent in each stage of one plan (of a planner that runs the network's stages).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StageTimes {
    /// The map resampled to the model grid and its tensors; 0 when the map was prepared
    /// before the plan (on its arrival, or by an earlier plan).
    pub map_ms: f64,
    /// The network's visual tokens of the map (patch embedding); 0 when prepared.
    pub visual_ms: f64,
    pub tokenize_ms: f64,
    pub text_encoder_ms: f64,
    pub network_ms: f64,
    pub extract_ms: f64,
}

impl std::fmt::Display for StageTimes {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "map {:.1}, visual tokens {:.1}, tokenise {:.1}, text encoder {:.1}, network {:.1}, extractor {:.1} ms",
            self.map_ms,
            self.visual_ms,
            self.tokenize_ms,
            self.text_encoder_ms,
            self.network_ms,
            self.extract_ms
        )
    }
}

impl StageTimes {
    pub fn total_ms(&self) -> f64 {
        self.map_ms
            + self.visual_ms
            + self.tokenize_ms
            + self.text_encoder_ms
            + self.network_ms
            + self.extract_ms
    }
}

/// One planning request.
pub struct PlanRequest<'a> {
    pub map: &'a TopDownMap,
    /// The map's sequence number on a map channel, when it has one: a planner may keep
    /// what it computed from the map for the next request that names the same number.
    pub map_seq: Option<u64>,
    pub start: Pose,
    pub instruction: &'a str,
    /// The episode, when planning one from a dataset (the oracle needs its reference path).
    pub episode: Option<&'a Episode>,
}

#[derive(Debug, Error)]
pub enum PlanError {
    #[error(transparent)]
    Extract(#[from] ExtractError),
    #[error("planner {planner}: {problem}")]
    Planner { planner: String, problem: String },
    #[error("goal ({x:.2}, {z:.2}) lies off the map")]
    GoalOffMap { x: f64, z: f64 },
}

/// A plan in the world frame.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// The grid the dense maps live on.
    #[serde(skip)]
    pub grid: GridTransform,
    pub width: usize,
    pub height: usize,
    #[serde(skip)]
    pub path_prob: Vec<f32>,
    #[serde(skip)]
    pub goal_prob: Vec<f32>,
    /// The occupancy the path was extracted on (for [`Plan::reextract`]).
    #[serde(skip)]
    pub occ: Vec<u8>,
    #[serde(skip)]
    pub floor_y: f64,
    pub extraction: Extraction,
    /// World waypoints `[x, y, z]`, from the robot's start position to the goal.
    pub waypoints: Vec<[f64; 3]>,
    /// World position of the (possibly snapped) goal.
    pub goal: [f64; 3],
}

impl Plan {
    /// Extracts a path on dense maps that live on `map`'s grid and expresses it in the world;
    /// the path crosses unknown space only when `unknown` lets it (an explorer's plan; a
    /// navigation plan keeps to cells observed to be free).
    pub fn extract(
        extractor: &mut Extractor,
        map: &TopDownMap,
        (path_prob, goal_prob): (Vec<f32>, Vec<f32>),
        start: &Pose,
        cost: CostModel,
        unknown: UnknownCells,
    ) -> Result<Plan, PlanError> {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let occ = traversable(map.occ.as_raw(), unknown);
        let on = (map.transform(), w, h, map.meta.floor_y);
        Self::extract_on(extractor, on, occ, path_prob, goal_prob, start, cost)
    }

    /// The shortest way from `start` to a given world point on `map`'s observed free cells
    /// (a goal without language): a certain goal at that point's cell and a uniform path
    /// belief, so the extractor's inflation alone keeps the way clear; a goal off the free
    /// space is snapped as a predicted one is.
    pub fn to_point(
        extractor: &mut Extractor,
        map: &TopDownMap,
        start: &Pose,
        goal: [f64; 3],
    ) -> Result<Plan, PlanError> {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let p = map.transform().world_to_pixel(goal[0], goal[2]);
        if !map.contains(p) {
            return Err(PlanError::GoalOffMap {
                x: goal[0],
                z: goal[2],
            });
        }
        let mut goal_prob = vec![0f32; w * h];
        goal_prob[p.row as usize * w + p.col as usize] = 1.0;
        let maps = (vec![1f32; w * h], goal_prob);
        Self::extract(
            extractor,
            map,
            maps,
            start,
            CostModel::Geometric,
            UnknownCells::Lethal,
        )
    }

    /// A* again from `start` on this plan's probability maps and occupancy: the same
    /// prediction, a new path (what a replan without the network is).
    pub fn reextract(
        &self,
        extractor: &mut Extractor,
        start: &Pose,
        cost: CostModel,
    ) -> Result<Plan, PlanError> {
        let on = (self.grid, self.width, self.height, self.floor_y);
        let (path, goal) = (self.path_prob.clone(), self.goal_prob.clone());
        Self::extract_on(extractor, on, self.occ.clone(), path, goal, start, cost)
    }

    fn extract_on(
        extractor: &mut Extractor,
        (t, w, h, y): (GridTransform, usize, usize, f64),
        occ: Vec<u8>,
        path_prob: Vec<f32>,
        goal_prob: Vec<f32>,
        start: &Pose,
        cost: CostModel,
    ) -> Result<Plan, PlanError> {
        let s = t.world_to_pixel(start.position.x, start.position.z);
        let grid = Grid {
            width: w,
            height: h,
            path_prob: &path_prob,
            goal_prob: &goal_prob,
            occ: &occ,
        };
        // A start off the map is planned from the nearest map cell.
        let clamp = |v: i64, n: usize| v.clamp(0, n as i64 - 1);
        extractor.inflation = (extractor.inflation_m / t.meters_per_pixel) as f32;
        let extraction = extractor.extract(&grid, (clamp(s.row, h), clamp(s.col, w)), cost)?;
        let world = |(r, c): (u32, u32)| {
            let p = t.pixel_center_to_world(Pixel::new(r as i64, c as i64));
            [p.x, y, p.y]
        };
        let mut waypoints = vec![[start.position.x, y, start.position.z]];
        waypoints.extend(extraction.waypoints.iter().skip(1).map(|&c| world(c)));
        let goal = world(extraction.goal);
        Ok(Plan {
            grid: t,
            width: w,
            height: h,
            path_prob,
            goal_prob,
            occ,
            floor_y: y,
            extraction,
            waypoints,
            goal,
        })
    }
}

/// A planner: the oracle, the blind baseline, NavOne.
pub trait Planner {
    fn name(&self) -> &str;
    fn plan(&mut self, req: &PlanRequest, cost: CostModel) -> Result<Plan, PlanError>;
    /// Keeps extracted paths this far (m) from obstacles where the map allows: the robot's
    /// radius plus a margin. 0 is the paper's formulation (what the evaluation uses).
    fn set_inflation(&mut self, metres: f64);
    /// Runs the planner once on made-up input, so that its first real plan finds its
    /// buffers allocated, its pages mapped and its threads awake (a node calls it before it
    /// says it is ready). Nothing of the made-up plan is kept.
    fn warm_up(&mut self) -> Result<(), PlanError> {
        Ok(())
    }
    /// Does the work that depends on the map alone for the requests that will name it by
    /// `seq` (a node calls it when a map arrives, so that the next plan does not wait for
    /// it). Planners with no such work do nothing.
    fn prepare(&mut self, _map: &TopDownMap, _seq: u64) -> Result<(), PlanError> {
        Ok(())
    }
    /// How long the last plan's stages took, for planners that run stages.
    fn stage_times(&self) -> Option<StageTimes> {
        None
    }
}
