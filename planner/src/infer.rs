//! NavOne inference: `plan(map, start pose, instruction)` crops the map to the house and
//! resamples it to the model grid,
//! runs tokenizer → text encoder → network → Path Extractor and returns the probability maps,
//! the path in pixels and world coordinates, and the time of each stage. It is the `navone`
//! planner of the evaluation harness and what the runtime's planner node calls. What depends
//! on the map alone (the resampled grid, its tensors, the network's visual tokens) is kept
//! for a map named by its sequence number, and a node prepares it when the map arrives, so
//! that the first plan for an instruction waits only for the work the instruction needs.

use crate::extract::{CostModel, Extractor};
use crate::inputs::{batch, model_grid, pose_features, MapLayers, MapTensors};
use crate::model::checkpoint::{self, CheckpointError};
use crate::model::NavOne;
use crate::noise::corrupt;
use crate::planner::{Plan, PlanError, PlanRequest, Planner, StageTimes};
use crate::text::{TextEncoder, TextError, TextFeatures};
use candle_core::{Device, Tensor};
use navone_runtime::{Pose, TopDownMap};
use std::path::Path;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum InferError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Text(#[from] TextError),
    #[error(transparent)]
    Map(#[from] navone_runtime::MapError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    #[error(
        "the text encoder's hidden size is {encoder} but the checkpoint expects text_dim {model}"
    )]
    TextDim { encoder: usize, model: usize },
}

pub struct NavOnePlanner {
    pub model: NavOne,
    pub text: TextEncoder,
    extractor: Extractor,
    device: Device,
    pub last_times: StageTimes,
    /// Combined map noise (Appendix F) applied to the network's input map, for robustness
    /// evaluation; 0 for none. The extractor still plans on the clean occupancy.
    pub noise: f64,
    noise_rng: rand_chacha::ChaCha8Rng,
    /// The last instruction's token ids and features: a replan for the same instruction (the
    /// runtime's network replans) skips the text encoder.
    last_text: Option<(Vec<u32>, TextFeatures)>,
    /// The last map planned on or prepared, when it came with a sequence number.
    prepared: Option<PreparedMap>,
}

/// What a plan needs from its map alone.
struct PreparedMap {
    /// The map channel's sequence number it was made for.
    seq: u64,
    /// The map resampled to the model grid (poses and paths are read on it).
    grid: TopDownMap,
    maps: MapTensors,
    /// `[1, N, D]`, the network's visual tokens of `maps`.
    visual: Tensor,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl NavOnePlanner {
    pub fn new(model: NavOne, text: TextEncoder, device: Device) -> Result<Self, InferError> {
        if text.hidden != model.config.text_dim {
            return Err(InferError::TextDim {
                encoder: text.hidden,
                model: model.config.text_dim,
            });
        }
        Ok(Self {
            model,
            text,
            extractor: Extractor::new(),
            device,
            last_times: StageTimes::default(),
            noise: 0.0,
            noise_rng: rand::SeedableRng::seed_from_u64(0),
            last_text: None,
            prepared: None,
        })
    }

    pub fn load(
        checkpoint_path: &Path,
        text_dir: &Path,
        device: &Device,
    ) -> Result<Self, InferError> {
        let model = checkpoint::load(checkpoint_path, device)?.into_inference()?;
        let text = TextEncoder::load(text_dir, model.config.max_text_tokens, device)?;
        Self::new(model, text, device.clone())
    }

    /// Drops the cached features of the last instruction, so that the next plan encodes its
    /// instruction again (what `bench model` times).
    pub fn forget_text(&mut self) {
        self.last_text = None;
    }

    /// Plans on `map` from `start` for `instruction`; the text encoder runs only when the
    /// instruction differs from the last one's (`last_times.text_encoder_ms` is 0 otherwise).
    /// Everything is computed from `map` (see [`plan_on`](Self::plan_on) for a map that
    /// stays).
    pub fn plan_map(
        &mut self,
        map: &TopDownMap,
        start: &Pose,
        instruction: &str,
        cost: CostModel,
    ) -> Result<Plan, PlanError> {
        self.plan_on(map, None, start, instruction, cost)
    }

    /// As [`plan_map`](Self::plan_map), on a map the caller names by `seq` (a map channel's
    /// sequence number): while `seq` stays the same, what depends on the map alone is reused
    /// (`last_times.map_ms` is 0), whether an earlier plan or [`prepare_map`](Self::prepare_map)
    /// computed it.
    pub fn plan_on(
        &mut self,
        map: &TopDownMap,
        seq: Option<u64>,
        start: &Pose,
        instruction: &str,
        cost: CostModel,
    ) -> Result<Plan, PlanError> {
        crate::model::kernels::on_workers(|| {
            let keep = seq.filter(|_| self.noise == 0.0);
            let (prepared, [map_ms, visual_ms]) = match self.prepared.take() {
                Some(p) if keep == Some(p.seq) => (p, [0.0; 2]),
                other => {
                    self.prepared = other;
                    self.compute_map(map, keep.unwrap_or(0))?
                }
            };
            let plan = self.plan_prepared(&prepared, start, instruction, cost);
            (self.last_times.map_ms, self.last_times.visual_ms) = (map_ms, visual_ms);
            if keep.is_some() {
                self.prepared = Some(prepared);
            }
            plan
        })
    }

    /// Does the work of a plan that depends on `map` alone, for the plans that name it by
    /// `seq`; nothing when that map is prepared already, or when noise makes every plan's
    /// input its own. Returns how long it took, ms.
    pub fn prepare_map(&mut self, map: &TopDownMap, seq: u64) -> Result<f64, PlanError> {
        let t = Instant::now();
        if self.noise == 0.0 && self.prepared.as_ref().is_none_or(|p| p.seq != seq) {
            let (p, _) = crate::model::kernels::on_workers(|| self.compute_map(map, seq))?;
            self.prepared = Some(p);
        }
        Ok(ms(t))
    }

    /// The prepared map for `map`, with the times of its two stages (`map_ms`, `visual_ms`).
    fn compute_map(
        &mut self,
        map: &TopDownMap,
        seq: u64,
    ) -> Result<(PreparedMap, [f64; 2]), PlanError> {
        let t = Instant::now();
        let grid = model_grid(map, self.model.config.grid as u32).map_err(|e| navone_error(&e))?;
        let mut layers = MapLayers::from_map(&grid);
        corrupt(
            self.noise,
            &mut layers.sem,
            &mut layers.occ,
            &mut layers.rgb,
            &mut self.noise_rng,
        );
        let maps = MapTensors::from_layers(layers, &self.device).map_err(|e| navone_error(&e))?;
        let map_ms = ms(t);
        let t = Instant::now();
        let one = |t: &Tensor| t.unsqueeze(0);
        let visual = (|| {
            self.model
                .visual_tokens(&one(&maps.rgb)?, &one(&maps.occ)?, &one(&maps.sem)?)
        })()
        .map_err(|e| navone_error(&e))?;
        let prepared = PreparedMap {
            seq,
            grid,
            maps,
            visual,
        };
        Ok((prepared, [map_ms, ms(t)]))
    }

    /// The stages after the map's: text, network, extractor.
    fn plan_prepared(
        &mut self,
        p: &PreparedMap,
        start: &Pose,
        instruction: &str,
        cost: CostModel,
    ) -> Result<Plan, PlanError> {
        let mut times = StageTimes::default();
        let t = Instant::now();
        let ids = self
            .text
            .token_ids(instruction)
            .map_err(|e| navone_error(&e))?;
        times.tokenize_ms = ms(t);
        let text = match self.last_text.take() {
            Some((last, features)) if last == ids => (last, features),
            _ => {
                let t = Instant::now();
                let features = self.text.encode_ids(std::slice::from_ref(&ids));
                times.text_encoder_ms = ms(t);
                (ids, features.map_err(|e| navone_error(&e))?)
            }
        };
        let text = &self.last_text.insert(text).1;
        let t = Instant::now();
        let probs = (|| -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
            let input = batch(
                &[&p.maps],
                &[pose_features(&p.grid, start)],
                text,
                &self.device,
            )?;
            let logits = self.model.forward_from_visual(&p.visual, &input, false)?;
            let probs = candle_nn::ops::sigmoid(&logits)?.squeeze(0)?;
            Ok((
                probs.get(0)?.flatten_all()?.to_vec1()?,
                probs.get(1)?.flatten_all()?.to_vec1()?,
            ))
        })()
        .map_err(|e| navone_error(&e))?;
        times.network_ms = ms(t);
        let t = Instant::now();
        let lethal = navone_runtime::UnknownCells::Lethal;
        let plan = Plan::extract(&mut self.extractor, &p.grid, probs, start, cost, lethal)?;
        times.extract_ms = ms(t);
        self.last_times = times;
        Ok(plan)
    }
}

fn navone_error(e: &dyn std::fmt::Display) -> PlanError {
    PlanError::Planner {
        planner: "navone".into(),
        problem: e.to_string(),
    }
}

impl Planner for NavOnePlanner {
    fn name(&self) -> &str {
        "navone"
    }

    fn set_inflation(&mut self, metres: f64) {
        self.extractor.inflation_m = metres;
    }

    fn plan(&mut self, req: &PlanRequest, cost: CostModel) -> Result<Plan, PlanError> {
        self.plan_on(req.map, req.map_seq, &req.start, req.instruction, cost)
    }

    fn prepare(&mut self, map: &TopDownMap, seq: u64) -> Result<(), PlanError> {
        self.prepare_map(map, seq).map(|_| ())
    }

    fn stage_times(&self) -> Option<StageTimes> {
        Some(self.last_times)
    }

    /// One plan on an empty square room of the model's grid for an instruction of a typical
    /// length; the cached text features are dropped after it.
    fn warm_up(&mut self) -> Result<(), PlanError> {
        let side = self.model.config.grid as u32;
        let (w, f) = (
            image::Luma([navone_runtime::WALL]),
            image::Luma([navone_runtime::FLOOR]),
        );
        let edge = |x: u32, y: u32| x == 0 || y == 0 || x == side - 1 || y == side - 1;
        let sem = image::GrayImage::from_fn(side, side, |x, y| if edge(x, y) { w } else { f });
        let map = TopDownMap::new(
            navone_runtime::MapMeta::at_origin(side, side, 0.1),
            image::RgbImage::from_pixel(side, side, image::Rgb([128, 128, 128])),
            sem.clone(),
            TopDownMap::occupancy_from_semantics(&sem),
        )
        .map_err(|e| PlanError::Planner {
            planner: "navone".into(),
            problem: format!("warm-up map: {e}"),
        })?;
        let centre = f64::from(side) * 0.05;
        let start = Pose::from_yaw(centre, 0.0, centre, 0.0);
        const TEXT: &str = "Walk out of the bedroom, turn left down the hallway, go past the sofa in the living room and stop next to the fridge in the kitchen.";
        self.plan_map(&map, &start, TEXT, CostModel::Paper)?;
        self.forget_text();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::BenchGrid;
    use crate::model::ModelConfig;
    use crate::text::default_dir;

    /// A freshly initialised tiny NavOne with the text encoder, as a planner.
    fn tiny_planner() -> NavOnePlanner {
        let dev = Device::Cpu;
        let c = ModelConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/model/tiny.ron"),
        )
        .unwrap();
        let text = TextEncoder::load(&default_dir(), c.max_text_tokens, &dev).unwrap();
        let model = checkpoint::init(&c, 0, &dev)
            .unwrap()
            .into_inference()
            .unwrap();
        NavOnePlanner::new(model, text, dev).unwrap()
    }

    #[test]
    fn a_repeated_instruction_reuses_its_features_a_new_one_is_encoded_and_a_warm_up_leaves_nothing(
    ) {
        let mut planner = tiny_planner();
        let grid = planner.model.config.grid;
        let map = BenchGrid::building(grid, 11).top_down_map();
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.7);
        let plan = |p: &mut NavOnePlanner, instruction: &str| {
            let plan = p.plan_map(&map, &start, instruction, CostModel::Paper);
            (plan.unwrap().path_prob, p.last_times.text_encoder_ms)
        };
        let kitchen = "Walk down the hall and stop by the fridge in the kitchen.";
        let bedroom = "Leave the office, turn right and wait beside the bed.";
        let (first, ms) = plan(&mut planner, kitchen);
        assert!(ms > 0.0, "the first instruction must be encoded");
        let (again, ms) = plan(&mut planner, kitchen);
        assert_eq!(ms, 0.0, "the same instruction must reuse its features");
        assert_eq!(first, again);
        let (other, ms) = plan(&mut planner, bedroom);
        assert!(ms > 0.0, "a new instruction must be encoded");
        assert_ne!(first, other, "the new instruction's features must be used");
        planner.forget_text();
        let (fresh, _) = plan(&mut planner, bedroom);
        assert_eq!(other, fresh);
        // The node's warm-up plan changes no later plan and keeps no text features.
        planner.warm_up().unwrap();
        let (after, ms) = plan(&mut planner, kitchen);
        assert!(ms > 0.0, "after a warm-up the instruction must be encoded");
        assert_eq!(first, after);
    }

    #[test]
    fn a_prepared_map_gives_the_plan_of_a_fresh_one_until_its_number_changes() {
        let mut planner = tiny_planner();
        let grid = planner.model.config.grid;
        let (a, b) = (
            BenchGrid::building(grid, 11).top_down_map(),
            BenchGrid::building(grid, 12).top_down_map(),
        );
        let start = Pose::from_yaw(1.0, 0.0, 1.0, 0.7);
        let kitchen = "Walk down the hall and stop by the fridge in the kitchen.";
        let plan = |p: &mut NavOnePlanner, map, seq| {
            let plan = p.plan_on(map, seq, &start, kitchen, CostModel::Paper);
            (plan.unwrap().path_prob, p.last_times.map_ms)
        };
        let (fresh_a, _) = plan(&mut planner, &a, None);
        let (fresh_b, _) = plan(&mut planner, &b, None);
        assert_ne!(
            fresh_a, fresh_b,
            "the two maps must give different predictions"
        );
        planner.prepare_map(&a, 1).unwrap();
        let (on_a, ms) = plan(&mut planner, &a, Some(1));
        assert_eq!(ms, 0.0, "a prepared map is not computed again");
        assert_eq!(on_a, fresh_a);
        // A plan on an unnamed map leaves the prepared one in place.
        assert_eq!(plan(&mut planner, &b, None).0, fresh_b);
        assert_eq!(plan(&mut planner, &a, Some(1)), (fresh_a.clone(), 0.0));
        // A new number is a new map, computed and then kept.
        let (on_b, ms) = plan(&mut planner, &b, Some(2));
        assert!(ms > 0.0, "a new map number must be computed");
        assert_eq!(on_b, fresh_b);
        assert_eq!(plan(&mut planner, &b, Some(2)), (fresh_b, 0.0));
        // With map noise every plan's input is its own: nothing is kept.
        planner.noise = 0.5;
        planner.prepare_map(&a, 3).unwrap();
        let (_, ms) = plan(&mut planner, &a, Some(3));
        assert!(ms > 0.0, "a noisy map must be drawn again for every plan");
    }
}
