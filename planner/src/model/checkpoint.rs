//! Checkpoints: one safetensors file with every variable (BatchNorm running statistics
//! included) and the model config in its metadata, so that a checkpoint describes itself.
//! Loading refuses a file whose tensors do not match the config, naming the tensor and both
//! shapes. Written atomically.

use super::config::{ConfigError, ModelConfig, Precision, PRECISION_ENV};
use super::kernels::{self, with_packing, Packing};
use super::navone::NavOne;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Metadata key holding the model config (RON).
pub const CONFIG_KEY: &str = "navone.model_config";

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a safetensors file: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path} has no model config (metadata key {CONFIG_KEY})")]
    NoConfig { path: PathBuf },
    #[error("{path}: {source}")]
    Config { path: PathBuf, source: ConfigError },
    #[error("{path}: tensor {name} has shape {found:?}; the config expects {expected:?}")]
    Shape {
        path: PathBuf,
        name: String,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error("{path}: tensor {name} is missing")]
    Missing { path: PathBuf, name: String },
    #[error("{path}: tensor {name} is not part of this model")]
    Unexpected { path: PathBuf, name: String },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// A model with the variables behind it.
pub struct Loaded {
    pub model: NavOne,
    pub vars: VarMap,
}

impl Loaded {
    /// The model rebuilt for inference only: its tensors are copies, detached from the
    /// variables (so that nothing tracks ops, the fused inference kernels run, linear
    /// weights are packed once and the variables can be freed), at the config's precision
    /// unless `NAVONE_PRECISION` says otherwise.
    pub fn into_inference(self) -> Result<NavOne, CheckpointError> {
        let precision =
            self.model
                .config
                .precision
                .or_env()
                .map_err(|source| CheckpointError::Config {
                    path: PathBuf::from(PRECISION_ENV),
                    source,
                })?;
        let config = self.model.config.clone();
        let tensors = inference_tensors(&self.vars)?;
        // The variables go before the weights are packed: the copies are all that is read.
        drop(self);
        build(&config, tensors, precision)
    }

    /// An inference copy at `precision` (the variables stay, for another copy).
    pub fn inference(&self, precision: Precision) -> Result<NavOne, CheckpointError> {
        build(
            &self.model.config,
            inference_tensors(&self.vars)?,
            precision,
        )
    }
}

/// The model for inference from detached `tensors`, its linear layers packed for
/// `precision` on this CPU.
fn build(
    config: &ModelConfig,
    tensors: HashMap<String, Tensor>,
    precision: Precision,
) -> Result<NavOne, CheckpointError> {
    let device = tensors
        .values()
        .next()
        .map_or(Device::Cpu, |t| t.device().clone());
    let packing = precision.packing(kernels::bf16_supported());
    if precision == Precision::Bf16 && packing != Packing::Bf16 {
        tracing::warn!("bf16 asked for, but this CPU has no AVX512-BF16: the network runs in f32");
    }
    tracing::info!("network packed as {packing:?} ({precision:?} asked for)");
    Ok(with_packing(packing, || {
        NavOne::new(
            config,
            VarBuilder::from_tensors(tensors, DType::F32, &device),
        )
    })?)
}

/// Copies of the variables for a model that only infers, detached from them.
pub fn inference_tensors(vars: &VarMap) -> candle_core::Result<HashMap<String, Tensor>> {
    named_tensors(vars)
        .into_iter()
        .map(|(name, t)| Ok((name, t.copy()?.detach())))
        .collect()
}

/// Builds a freshly initialised model, its weights drawn from `seed` (the same seed, the
/// same weights).
pub fn init(config: &ModelConfig, seed: u64, device: &Device) -> Result<Loaded, CheckpointError> {
    let vars = VarMap::new();
    let vb = super::seeded::var_builder(&vars, seed, device);
    let model = NavOne::new(config, vb)?;
    let prior = HEAD_PRIOR.map(|p| (p / (1.0 - p)).ln());
    vars.data()
        .lock()
        .expect("var map lock")
        .get(HEAD_BIAS)
        .ok_or_else(|| CheckpointError::Candle(candle_core::Error::Msg(format!("no {HEAD_BIAS}"))))?
        .set(&Tensor::new(&prior, device)?)?;
    Ok(Loaded { model, vars })
}

/// The fraction of cells the path and goal targets typically cover on the tiny grid (a
/// 1.5-cell tube along a 10 m path, a 3-cell blob): a fresh network's head biases start at
/// their logits, the prior of RetinaNet's rare-class initialisation. From an unbiased start
/// the first few hundred steps only push every logit down (nearly every cell is a
/// negative), and the goal head ends up flat, its argmax a border cell.
pub const HEAD_PRIOR: [f32; 2] = [0.01, 0.0035];
const HEAD_BIAS: &str = "decoder.head.bias";

/// Every variable by name, sorted.
pub fn named_tensors(vars: &VarMap) -> Vec<(String, Tensor)> {
    let data = vars.data().lock().expect("var map lock");
    let mut out: Vec<(String, Tensor)> = data
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// Serialises variables and config into safetensors bytes, with extra metadata.
pub fn to_bytes(
    vars: &VarMap,
    config: &ModelConfig,
    extra: &[(&str, String)],
) -> Result<Vec<u8>, CheckpointError> {
    let tensors = named_tensors(vars);
    let mut meta = HashMap::from([(CONFIG_KEY.to_owned(), config.to_ron())]);
    for (k, v) in extra {
        meta.insert((*k).to_owned(), v.clone());
    }
    safetensors::serialize(tensors.iter().map(|(k, t)| (k.as_str(), t)), Some(meta)).map_err(|e| {
        CheckpointError::Format {
            path: PathBuf::new(),
            message: e.to_string(),
        }
    })
}

pub fn save(vars: &VarMap, config: &ModelConfig, path: &Path) -> Result<(), CheckpointError> {
    let bytes = to_bytes(vars, config, &[])?;
    navone_runtime::atomic_file::write_atomic(path, &bytes).map_err(|source| {
        CheckpointError::Write {
            path: path.to_owned(),
            source,
        }
    })
}

/// A checkpoint's contents: config, tensors by name, all metadata.
pub struct Contents {
    pub config: ModelConfig,
    pub tensors: HashMap<String, Tensor>,
    pub metadata: HashMap<String, String>,
}

/// Reads the config and tensors of a checkpoint.
pub fn read(path: &Path) -> Result<Contents, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_owned(),
        source,
    })?;
    let format = |e: &dyn std::fmt::Display| CheckpointError::Format {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| format(&e))?;
    let meta = meta.metadata().clone().unwrap_or_default();
    let text = meta
        .get(CONFIG_KEY)
        .ok_or_else(|| CheckpointError::NoConfig {
            path: path.to_owned(),
        })?;
    let config = ModelConfig::parse(text, &format!("{} (stored config)", path.display())).map_err(
        |source| CheckpointError::Config {
            path: path.to_owned(),
            source,
        },
    )?;
    let tensors =
        candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| format(&e))?;
    Ok(Contents {
        config,
        tensors,
        metadata: meta,
    })
}

/// Copies checkpoint tensors into `vars`, checking names and shapes both ways.
pub fn assign(
    vars: &VarMap,
    tensors: &HashMap<String, Tensor>,
    path: &Path,
) -> Result<(), CheckpointError> {
    let data = vars.data().lock().expect("var map lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let t = tensors.get(name).ok_or_else(|| CheckpointError::Missing {
            path: path.to_owned(),
            name: name.clone(),
        })?;
        if t.dims() != var.dims() {
            return Err(CheckpointError::Shape {
                path: path.to_owned(),
                name: name.clone(),
                found: t.dims().to_vec(),
                expected: var.dims().to_vec(),
            });
        }
        var.set(&t.to_device(var.device())?.to_dtype(var.dtype())?)?;
    }
    let mut extra: Vec<&String> = tensors.keys().filter(|k| !data.contains_key(*k)).collect();
    extra.sort();
    if let Some(name) = extra.first() {
        return Err(CheckpointError::Unexpected {
            path: path.to_owned(),
            name: (*name).clone(),
        });
    }
    Ok(())
}

/// Loads a checkpoint: the model its config describes, with its weights.
pub fn load(path: &Path, device: &Device) -> Result<Loaded, CheckpointError> {
    let contents = read(path)?;
    let loaded = init(&contents.config, 0, device)?;
    assign(&loaded.vars, &contents.tensors, path)?;
    Ok(loaded)
}
