//! `navone-planner train`: the paper's recipe (Appendix C.2) on any dataset in the project's
//! layout. AdamW, cosine schedule with warm-up, clipping, a progress bar with every loss
//! term, the learning rate, samples/s and ETA; a checkpoint (model, optimiser moments, step)
//! every N steps and at the end; `--resume` continues from it; validation SR on `val_seen`
//! every K epochs with the best checkpoint kept.

use crate::eval::evaluate;
use crate::extract::CostModel;
use crate::infer::NavOnePlanner;
use crate::model::checkpoint::{self, CheckpointError};
use crate::model::kernels::on_workers;
use crate::model::{ModelConfig, ModelInput, NavOne, Precision};
use crate::noise::corrupt;
use crate::text::TextEncoder;
use crate::train::augment::{GridSample, Warp};
use crate::train::data::{DataError, TrainData};
use crate::train::losses::{objective, LossTerms};
use crate::train::optim::{learning_rate, trainable_vars, AdamW};
use candle_core::{DType, Device, Tensor};
use navone_runtime::progress::ProgressBar;
use navone_runtime::ron_file::{read_ron, RonFileError};
use navone_runtime::DatasetLayout;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub model: PathBuf,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub min_lr: f64,
    pub weight_decay: f64,
    pub warmup_fraction: f64,
    pub clip_norm: f64,
    pub path_sigma: f64,
    pub goal_sigma: f64,
    pub checkpoint_every: usize,
    pub val_every_epochs: usize,
    pub val_episodes: usize,
    pub max_minutes: f64,
    pub seed: u64,
    /// Random rotation, translation and colour jitter of every training sample.
    pub augment: bool,
    /// Combined map noise (Appendix F) applied to training samples at this level; 0 for none.
    #[serde(default)]
    pub noise: f64,
    /// Stop (with a checkpoint) after this many steps in total; 0 runs to the end.
    #[serde(default)]
    pub stop_after_steps: usize,
    /// Weights to start from instead of a fresh initialisation (a checkpoint of the same
    /// model config).
    #[serde(default)]
    pub init: Option<PathBuf>,
}

#[derive(Debug, Error)]
pub enum TrainError {
    #[error(transparent)]
    Config(#[from] RonFileError),
    #[error(transparent)]
    Model(#[from] crate::model::config::ConfigError),
    #[error(transparent)]
    Data(Box<DataError>),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Text(#[from] crate::text::TextError),
    #[error("{0}")]
    Resume(String),
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// What one run reports.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub steps: usize,
    pub last_loss: f64,
    pub best_val_sr: Option<f64>,
    pub samples_per_s: f64,
    pub losses: Vec<f64>,
}

const LAST: &str = "last.safetensors";
const BEST: &str = "best.safetensors";
const OPTIMISER: &str = "optimiser.safetensors";

/// Builds a batch; with `rng`, each sample is augmented (warp and colour jitter when
/// `augment`, combined noise at level `noise`).
fn batch_input(
    data: &TrainData,
    idx: &[usize],
    rng: Option<&mut ChaCha8Rng>,
    augment: bool,
    noise: f64,
    device: &Device,
) -> candle_core::Result<(ModelInput, [Tensor; 4])> {
    let n = data.grid;
    let mut grids: Vec<GridSample> = idx.iter().map(|&i| data.grid_sample(i)).collect();
    if let Some(rng) = rng {
        for g in grids.iter_mut() {
            if augment {
                let w = Warp::random(rng, n);
                *g = g.warped(&w);
                g.jitter_colour(rng);
            }
            corrupt(noise, &mut g.sem, &mut g.occ, &mut g.rgb, rng);
        }
    }
    let b = grids.len();
    let cat = |f: &dyn Fn(&GridSample) -> Vec<f32>| grids.iter().flat_map(f).collect::<Vec<f32>>();
    let t_max = idx
        .iter()
        .map(|&i| data.texts[data.samples[i].text].dim(0).unwrap_or(1))
        .max()
        .unwrap_or(1);
    let mut texts = Vec::new();
    let mut mask = Vec::new();
    for &i in idx {
        let t = &data.texts[data.samples[i].text];
        let k = t.dim(0)?;
        texts.push(if k < t_max {
            Tensor::cat(
                &[
                    t,
                    &Tensor::zeros((t_max - k, t.dim(1)?), DType::F32, device)?,
                ],
                0,
            )?
        } else {
            t.clone()
        });
        mask.extend((0..t_max).map(|j| f32::from(j < k)));
    }
    let poses: Vec<_> = grids.iter().map(|g| g.pose_features()).collect();
    let starts: Vec<_> = grids.iter().map(|g| g.start_target()).collect();
    let input = ModelInput {
        rgb: Tensor::from_vec(cat(&|g| g.rgb.clone()), (b, 3, n, n), device)?,
        occ: Tensor::from_vec(cat(&|g| g.occ.clone()), (b, 1, n, n), device)?,
        sem: Tensor::from_vec(
            grids
                .iter()
                .flat_map(|g| g.sem.clone())
                .collect::<Vec<u32>>(),
            (b, n, n),
            device,
        )?,
        position: Tensor::from_vec(
            poses.iter().flat_map(|p| p.0).collect::<Vec<f32>>(),
            (b, 2),
            device,
        )?,
        rotation: Tensor::from_vec(
            poses.iter().flat_map(|p| p.1).collect::<Vec<f32>>(),
            (b, 4),
            device,
        )?,
        text: Tensor::stack(&texts, 0)?,
        text_mask: Tensor::from_vec(mask, (b, t_max), device)?,
    };
    let four = |v: Vec<f32>| Tensor::from_vec(v, (b, 1, n, n), device);
    let targets = [
        four(cat(&|g| g.path.clone()))?,
        four(cat(&|g| g.goal.clone()))?,
        four(starts.iter().flat_map(|s| s.0.clone()).collect())?,
        four(starts.iter().flat_map(|s| s.1.clone()).collect())?,
    ];
    Ok((input, targets))
}

/// Set by a Ctrl-C handler: the run writes its checkpoint after the current step and stops.
pub static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// One optimisation step on a rayon worker: the forward pass in training mode, the
/// objective against `[path, goal, start target, start mask]`, the backward pass, clipping
/// at global norm `clip` and an AdamW update at learning rate `lr`. Returns the loss terms.
pub fn step(
    model: &NavOne,
    opt: &mut AdamW,
    input: &ModelInput,
    [path, goal, start_t, start_m]: [&Tensor; 4],
    clip: f64,
    lr: f64,
) -> Result<LossTerms, TrainError> {
    on_workers(|| {
        let logits = model.forward(input, true)?;
        let terms = objective(&logits, path, goal, start_t, start_m)?;
        let mut grads = terms.total.backward()?;
        opt.clip(&mut grads, clip)?;
        opt.update(&grads, lr)?;
        Ok(terms)
    })
}

/// Trains; `data_dir` in the project's layout, checkpoints into `out`.
pub fn train(
    cfg: &TrainConfig,
    data_dir: &Path,
    out: &Path,
    resume: bool,
    text_dir: &Path,
) -> Result<TrainSummary, TrainError> {
    let mut run = Run::start(cfg, data_dir, out, resume, text_dir)?;
    while run.opt.step < run.total {
        run.epoch()?;
        if run.stop() {
            break;
        }
    }
    run.finish()
}

/// One training run: the data, the model and its optimiser, and what it has seen so far.
struct Run<'a> {
    cfg: &'a TrainConfig,
    model_cfg: ModelConfig,
    out: &'a Path,
    text_dir: &'a Path,
    layout: DatasetLayout,
    device: Device,
    data: TrainData,
    loaded: checkpoint::Loaded,
    opt: AdamW,
    /// Steps per epoch, in all, and of warm-up.
    per_epoch: usize,
    total: usize,
    warmup: usize,
    bar: ProgressBar,
    started: Instant,
    first_step: usize,
    losses: Vec<f64>,
    best: Option<f64>,
}

impl<'a> Run<'a> {
    fn start(
        cfg: &'a TrainConfig,
        data_dir: &Path,
        out: &'a Path,
        resume: bool,
        text_dir: &'a Path,
    ) -> Result<Self, TrainError> {
        let device = Device::Cpu;
        let model_cfg = ModelConfig::load(&cfg.model)?;
        let layout = DatasetLayout::new(data_dir);
        // Validation data is checked up front too: a broken file stops the run before it
        // starts.
        navone_runtime::EpisodeFile::read(&layout.episodes_file("val_seen"))
            .map_err(DataError::from)?;
        let text = TextEncoder::load(text_dir, model_cfg.max_text_tokens, &device)?;
        let data = TrainData::load(
            &layout,
            "train",
            model_cfg.grid,
            cfg.path_sigma,
            cfg.goal_sigma,
            &text,
        )?;
        std::fs::create_dir_all(out).map_err(|source| TrainError::Write {
            path: out.to_owned(),
            source,
        })?;
        let loaded = start_weights(cfg, &model_cfg, out, resume, &device)?;
        let mut opt = AdamW::new(trainable_vars(&loaded.vars), cfg.weight_decay)?;
        if resume {
            restore_optimiser(&mut opt, &out.join(OPTIMISER), &device)?;
        }
        // Dropout's masks from the seed too (and from the step, so a resumed run does not
        // repeat the masks it started with).
        crate::model::seeded::seed_dropout(cfg.seed ^ (opt.step as u64).rotate_left(32));
        let n = data.samples.len();
        let per_epoch = n.div_ceil(cfg.batch_size);
        let total = per_epoch * cfg.epochs;
        let bar = navone_runtime::progress::bar(total as u64, "steps");
        bar.set_position(opt.step as u64);
        Ok(Self {
            warmup: ((total as f64) * cfg.warmup_fraction).round() as usize,
            first_step: opt.step,
            cfg,
            model_cfg,
            out,
            text_dir,
            layout,
            device,
            data,
            loaded,
            opt,
            per_epoch,
            total,
            bar,
            started: Instant::now(),
            losses: Vec::new(),
            best: None,
        })
    }

    /// The time budget, the step limit and Ctrl-C end a run early, with a checkpoint.
    fn stop(&self) -> bool {
        let cfg = self.cfg;
        (cfg.max_minutes > 0.0 && self.started.elapsed().as_secs_f64() > cfg.max_minutes * 60.0)
            || (cfg.stop_after_steps > 0 && self.opt.step >= cfg.stop_after_steps)
            || INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The rest of the current epoch, then validation when it is due.
    fn epoch(&mut self) -> Result<(), TrainError> {
        let (cfg, n) = (self.cfg, self.data.samples.len());
        let epoch = self.opt.step / self.per_epoch;
        // The order of an epoch depends only on the seed and the epoch: a resumed run sees
        // the batches the uninterrupted one would have.
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            cfg.seed.wrapping_add(epoch as u64),
        ));
        let within = self.opt.step % self.per_epoch;
        for b in within..self.per_epoch {
            let idx = &order[b * cfg.batch_size..((b + 1) * cfg.batch_size).min(n)];
            self.one_step(idx)?;
            if self.stop() || self.opt.step >= self.total {
                break;
            }
        }
        let epoch_done =
            self.opt.step.is_multiple_of(self.per_epoch) || self.opt.step >= self.total;
        if epoch_done
            && cfg.val_every_epochs > 0
            && (self.opt.step / self.per_epoch).is_multiple_of(cfg.val_every_epochs)
        {
            self.validate()?;
        }
        Ok(())
    }

    /// One optimisation step on the samples `idx`, shown on the bar, with a checkpoint when
    /// one is due.
    fn one_step(&mut self, idx: &[usize]) -> Result<(), TrainError> {
        let cfg = self.cfg;
        // Augmentation draws from a generator seeded by the step, so a resumed run augments
        // as the uninterrupted one would.
        let mut aug = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ (self.opt.step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let rng = (cfg.augment || cfg.noise > 0.0).then_some(&mut aug);
        let (input, [path, goal, start_t, start_m]) =
            batch_input(&self.data, idx, rng, cfg.augment, cfg.noise, &self.device)?;
        let lr = learning_rate(self.opt.step, self.total, self.warmup, cfg.lr, cfg.min_lr);
        let terms = step(
            &self.loaded.model,
            &mut self.opt,
            &input,
            [&path, &goal, &start_t, &start_m],
            cfg.clip_norm,
            lr,
        )?;
        let loss = terms.total.to_scalar::<f32>()? as f64;
        self.losses.push(loss);
        let rate = (self.opt.step - self.first_step) as f64 * cfg.batch_size as f64
            / self.started.elapsed().as_secs_f64();
        let v = |t: &Tensor| t.to_scalar::<f32>().unwrap_or(f32::NAN);
        let message = format!(
            "loss {loss:.4} (path {:.4} goal {:.4} grad {:.3} start {:.3} erosion {:.4}) lr {lr:.2e} {rate:.1} samples/s",
            v(&terms.path),
            v(&terms.goal),
            v(&terms.grad),
            v(&terms.start),
            v(&terms.erosion)
        );
        // Without a terminal the bar is hidden: a log line every 50 steps instead.
        if self.bar.is_hidden() && self.opt.step.is_multiple_of(50) {
            tracing::info!("step {}/{}: {message}", self.opt.step, self.total);
        }
        self.bar.set_message(message);
        self.bar.set_position(self.opt.step as u64);
        if self.opt.step.is_multiple_of(cfg.checkpoint_every.max(1)) {
            self.save(LAST)?;
        }
        Ok(())
    }

    /// Writes the model as `name` and the optimiser's state, both with the step.
    fn save(&self, name: &str) -> Result<(), TrainError> {
        let step = self.opt.step.to_string();
        let bytes = checkpoint::to_bytes(
            &self.loaded.vars,
            &self.model_cfg,
            &[("step", step.clone())],
        )?;
        write(&self.out.join(name), &bytes)?;
        let state = self.opt.state();
        let meta = HashMap::from([("step".to_owned(), step)]);
        let bytes = safetensors::serialize(state.iter().map(|(k, t)| (k.as_str(), t)), Some(meta))
            .map_err(|e| TrainError::Resume(e.to_string()))?;
        write(&self.out.join(OPTIMISER), &bytes)
    }

    /// `val_seen` SR of the current weights; the best checkpoint so far is kept.
    fn validate(&mut self) -> Result<(), TrainError> {
        self.save(LAST)?;
        let text = TextEncoder::load(self.text_dir, self.model_cfg.max_text_tokens, &self.device)?;
        // In f32 whatever the CPU: which checkpoint is best must not depend on the machine.
        let model =
            checkpoint::load(&self.out.join(LAST), &self.device)?.inference(Precision::F32)?;
        let mut planner = NavOnePlanner::new(model, text, self.device.clone())
            .map_err(|e| TrainError::Resume(e.to_string()))?;
        let run = evaluate(
            &mut planner,
            &self.layout,
            None,
            "val_seen",
            CostModel::Paper,
            Some(self.cfg.val_episodes),
            false,
        )?;
        let line = format!(
            "step {}: val_seen SR {:.3} SPL {:.3} over {} episodes",
            self.opt.step, run.summary.sr, run.summary.spl, run.summary.episodes
        );
        if self.bar.is_hidden() {
            tracing::info!("{line}");
        } else {
            self.bar.println(line);
        }
        if self.best.is_none_or(|b| run.summary.sr > b) {
            self.best = Some(run.summary.sr);
            let best = self.out.join(BEST);
            std::fs::copy(self.out.join(LAST), &best)
                .map_err(|source| TrainError::Write { path: best, source })?;
        }
        Ok(())
    }

    /// The last checkpoint and the run's summary (also written as `summary.json`).
    fn finish(self) -> Result<TrainSummary, TrainError> {
        self.save(LAST)?;
        self.bar.finish();
        let summary = TrainSummary {
            steps: self.opt.step,
            last_loss: self.losses.last().copied().unwrap_or(f64::NAN),
            best_val_sr: self.best,
            samples_per_s: (self.opt.step - self.first_step) as f64 * self.cfg.batch_size as f64
                / self.started.elapsed().as_secs_f64(),
            losses: self.losses,
        };
        let path = self.out.join("summary.json");
        navone_runtime::atomic_file::write_json(&path, &summary)
            .map_err(|source| TrainError::Write { path, source })?;
        Ok(summary)
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    navone_runtime::atomic_file::write_atomic(path, bytes).map_err(|source| TrainError::Write {
        path: path.to_owned(),
        source,
    })
}

/// The weights a run starts from: the last checkpoint when resuming, the config's `init`
/// (which must be of the same model config), or a fresh initialisation.
fn start_weights(
    cfg: &TrainConfig,
    model_cfg: &ModelConfig,
    out: &Path,
    resume: bool,
    device: &Device,
) -> Result<checkpoint::Loaded, TrainError> {
    if resume {
        return Ok(checkpoint::load(&out.join(LAST), device)?);
    }
    let Some(init) = &cfg.init else {
        return Ok(checkpoint::init(model_cfg, cfg.seed, device)?);
    };
    let l = checkpoint::load(init, device)?;
    if &l.model.config != model_cfg {
        return Err(TrainError::Resume(format!(
            "{} was made for another model config than {}",
            init.display(),
            cfg.model.display()
        )));
    }
    Ok(l)
}

/// Restores the optimiser's moments and step from `path`.
fn restore_optimiser(opt: &mut AdamW, path: &Path, device: &Device) -> Result<(), TrainError> {
    let fail = |e: &dyn std::fmt::Display| TrainError::Resume(format!("{}: {e}", path.display()));
    let bytes = std::fs::read(path).map_err(|e| fail(&e))?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| fail(&e))?;
    let step: usize = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("step"))
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| TrainError::Resume(format!("{} has no step", path.display())))?;
    let state = candle_core::safetensors::load_buffer(&bytes, device)?;
    opt.restore(&state, step).map_err(|e| fail(&e))
}

impl TrainConfig {
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        Ok(read_ron(path)?)
    }
}

impl From<DataError> for TrainError {
    fn from(e: DataError) -> Self {
        TrainError::Data(Box::new(e))
    }
}
