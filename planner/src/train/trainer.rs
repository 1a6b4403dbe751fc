//! `navone-planner train`: the paper's recipe (Appendix C.2) on any dataset in the project's
//! layout. AdamW, cosine schedule with warm-up, clipping, a progress bar with every loss
//! term, the learning rate, samples/s and ETA; a checkpoint (model, optimiser moments, step)
//! every N steps and at the end; `--resume` continues from it; validation SR on `val_seen`
//! every K epochs with the best checkpoint kept.

use crate::eval::evaluate;
use crate::extract::CostModel;
use crate::infer::NavOnePlanner;
use crate::model::checkpoint::{self, CheckpointError};
use crate::model::{ModelConfig, ModelInput};
use crate::text::TextEncoder;
use crate::train::data::{DataError, TrainData};
use crate::train::losses::objective;
use crate::train::optim::{learning_rate, AdamW};
use candle_core::{DType, Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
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

fn batch_input(
    data: &TrainData,
    idx: &[usize],
    device: &Device,
) -> candle_core::Result<(ModelInput, [Tensor; 4])> {
    let samples: Vec<_> = idx.iter().map(|&i| &data.samples[i]).collect();
    let stack = |f: &dyn Fn(usize) -> Tensor| {
        Tensor::stack(
            &samples
                .iter()
                .enumerate()
                .map(|(k, _)| f(k))
                .collect::<Vec<_>>(),
            0,
        )
    };
    let t_max = samples
        .iter()
        .map(|s| data.texts[s.text].dim(0).unwrap_or(1))
        .max()
        .unwrap_or(1);
    let mut texts = Vec::new();
    let mut mask = Vec::new();
    for s in &samples {
        let t = &data.texts[s.text];
        let n = t.dim(0)?;
        texts.push(if n < t_max {
            Tensor::cat(
                &[
                    t,
                    &Tensor::zeros((t_max - n, t.dim(1)?), DType::F32, device)?,
                ],
                0,
            )?
        } else {
            t.clone()
        });
        mask.extend((0..t_max).map(|k| f32::from(k < n)));
    }
    let position: Vec<f32> = samples.iter().flat_map(|s| s.pose.0).collect();
    let rotation: Vec<f32> = samples.iter().flat_map(|s| s.pose.1).collect();
    let b = samples.len();
    let input = ModelInput {
        rgb: stack(&|k| data.scenes[samples[k].scene].rgb.clone())?,
        occ: stack(&|k| data.scenes[samples[k].scene].occ.clone())?,
        sem: stack(&|k| data.scenes[samples[k].scene].sem.clone())?,
        position: Tensor::from_vec(position, (b, 2), device)?,
        rotation: Tensor::from_vec(rotation, (b, 4), device)?,
        text: Tensor::stack(&texts, 0)?,
        text_mask: Tensor::from_vec(mask, (b, t_max), device)?,
    };
    let targets = [
        stack(&|k| samples[k].path.clone())?,
        stack(&|k| samples[k].goal.clone())?,
        stack(&|k| samples[k].start_target.clone())?,
        stack(&|k| samples[k].start_mask.clone())?,
    ];
    Ok((input, targets))
}

/// Trains; `data_dir` in the project's layout, checkpoints into `out`.
pub fn train(
    cfg: &TrainConfig,
    data_dir: &Path,
    out: &Path,
    resume: bool,
    text_dir: &Path,
) -> Result<TrainSummary, TrainError> {
    let device = Device::Cpu;
    let model_cfg = ModelConfig::load(&cfg.model)?;
    let layout = DatasetLayout::new(data_dir);
    // Validation data is checked up front too: a broken file stops the run before it starts.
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
        &device,
    )?;
    std::fs::create_dir_all(out).map_err(|source| TrainError::Write {
        path: out.to_owned(),
        source,
    })?;

    let loaded = if resume {
        checkpoint::load(&out.join(LAST), &device)?
    } else {
        checkpoint::init(&model_cfg, &device)?
    };
    let trainable: Vec<_> = {
        let map = loaded.vars.data().lock().expect("var map lock");
        let mut v: Vec<_> = map
            .iter()
            .filter(|(k, _)| !k.contains("running_"))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    };
    let mut opt = AdamW::new(trainable, cfg.weight_decay)?;
    if resume {
        let path = out.join(OPTIMISER);
        let bytes = std::fs::read(&path)
            .map_err(|e| TrainError::Resume(format!("{}: {e}", path.display())))?;
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| TrainError::Resume(format!("{}: {e}", path.display())))?;
        let step: usize = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("step"))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| TrainError::Resume(format!("{} has no step", path.display())))?;
        let state = candle_core::safetensors::load_buffer(&bytes, &device)?;
        opt.restore(&state, step)
            .map_err(|e| TrainError::Resume(format!("{}: {e}", path.display())))?;
    }

    let n = data.samples.len();
    let per_epoch = n.div_ceil(cfg.batch_size);
    let total = per_epoch * cfg.epochs;
    let warmup = ((total as f64) * cfg.warmup_fraction).round() as usize;
    let bar = ProgressBar::new(total as u64).with_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg} ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_position(opt.step as u64);
    let save = |opt: &AdamW, name: &str| -> Result<(), TrainError> {
        let bytes =
            checkpoint::to_bytes(&loaded.vars, &model_cfg, &[("step", opt.step.to_string())])?;
        let path = out.join(name);
        navone_runtime::atomic_file::write_atomic(&path, &bytes).map_err(|source| {
            TrainError::Write {
                path: path.clone(),
                source,
            }
        })?;
        let state = opt.state();
        let meta = HashMap::from([("step".to_owned(), opt.step.to_string())]);
        let bytes = safetensors::serialize(state.iter().map(|(k, t)| (k.as_str(), t)), Some(meta))
            .map_err(|e| TrainError::Resume(e.to_string()))?;
        let path = out.join(OPTIMISER);
        navone_runtime::atomic_file::write_atomic(&path, &bytes)
            .map_err(|source| TrainError::Write { path, source })
    };
    let started = Instant::now();
    let first_step = opt.step;
    let mut losses = Vec::new();
    let mut best: Option<f64> = None;
    while opt.step < total {
        let epoch = opt.step / per_epoch;
        // The order of an epoch depends only on the seed and the epoch: a resumed run sees
        // the batches the uninterrupted one would have.
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            cfg.seed.wrapping_add(epoch as u64),
        ));
        let within = opt.step % per_epoch;
        for b in within..per_epoch {
            let idx = &order[b * cfg.batch_size..((b + 1) * cfg.batch_size).min(n)];
            let (input, [path, goal, start_t, start_m]) = batch_input(&data, idx, &device)?;
            let logits = loaded.model.forward(&input, true)?;
            let terms = objective(&logits, &path, &goal, &start_t, &start_m)?;
            let mut grads = terms.total.backward()?;
            opt.clip(&mut grads, cfg.clip_norm)?;
            let lr = learning_rate(opt.step, total, warmup, cfg.lr, cfg.min_lr);
            opt.update(&grads, lr)?;
            let loss = terms.total.to_scalar::<f32>()? as f64;
            losses.push(loss);
            let rate = (opt.step - first_step) as f64 * cfg.batch_size as f64
                / started.elapsed().as_secs_f64();
            let v = |t: &Tensor| t.to_scalar::<f32>().unwrap_or(f32::NAN);
            bar.set_message(format!(
                "loss {loss:.4} (path {:.4} goal {:.4} grad {:.3} start {:.3} erosion {:.4}) lr {lr:.2e} {rate:.1} samples/s",
                v(&terms.path),
                v(&terms.goal),
                v(&terms.grad),
                v(&terms.start),
                v(&terms.erosion)
            ));
            bar.set_position(opt.step as u64);
            if opt.step % cfg.checkpoint_every.max(1) == 0 {
                save(&opt, LAST)?;
            }
            let out_of_time =
                cfg.max_minutes > 0.0 && started.elapsed().as_secs_f64() > cfg.max_minutes * 60.0;
            if out_of_time || opt.step >= total {
                break;
            }
        }
        let epoch_done = opt.step % per_epoch == 0 || opt.step >= total;
        if epoch_done
            && cfg.val_every_epochs > 0
            && (opt.step / per_epoch) % cfg.val_every_epochs == 0
        {
            save(&opt, LAST)?;
            let text = TextEncoder::load(text_dir, model_cfg.max_text_tokens, &device)?;
            let model = checkpoint::load(&out.join(LAST), &device)?.model;
            let mut planner = NavOnePlanner::new(model, text, device.clone())
                .map_err(|e| TrainError::Resume(e.to_string()))?;
            let run = evaluate(
                &mut planner,
                &layout,
                "val_seen",
                CostModel::Paper,
                Some(cfg.val_episodes),
                false,
            )?;
            bar.println(format!(
                "step {}: val_seen SR {:.3} SPL {:.3} over {} episodes",
                opt.step, run.summary.sr, run.summary.spl, run.summary.episodes
            ));
            if best.is_none_or(|b| run.summary.sr > b) {
                best = Some(run.summary.sr);
                std::fs::copy(out.join(LAST), out.join(BEST)).map_err(|source| {
                    TrainError::Write {
                        path: out.join(BEST),
                        source,
                    }
                })?;
            }
        }
        if cfg.max_minutes > 0.0 && started.elapsed().as_secs_f64() > cfg.max_minutes * 60.0 {
            break;
        }
    }
    save(&opt, LAST)?;
    bar.finish();
    Ok(TrainSummary {
        steps: opt.step,
        last_loss: losses.last().copied().unwrap_or(f64::NAN),
        best_val_sr: best,
        samples_per_s: (opt.step - first_step) as f64 * cfg.batch_size as f64
            / started.elapsed().as_secs_f64(),
        losses,
    })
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
