//! The frozen text encoder: a BERT-architecture model (`bert`, on the network's fused
//! inference kernels) and its tokenizer, loaded from `config.json`, `tokenizer.json` and
//! `model.safetensors`. The
//! default is all-MiniLM-L6-v2 in `models/text-encoder/` (fetched by
//! `scripts/fetch-text-encoder.sh`); bert-base-uncased loads the same way. Its weights are
//! plain tensors, not variables: nothing upstream of the projection trains.

mod bert;

pub use bert::{Bert, BertConfig};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::path::{Path, PathBuf};
use thiserror::Error;
use tokenizers::Tokenizer;

/// Where the text encoder lives unless `NAVONE_TEXT_ENCODER` says otherwise.
pub const DEFAULT_DIR: &str = "models/text-encoder";

#[derive(Debug, Error)]
pub enum TextError {
    #[error("{path} is missing; run scripts/fetch-text-encoder.sh (or point NAVONE_TEXT_ENCODER at a folder with config.json, tokenizer.json and model.safetensors)")]
    Missing { path: PathBuf },
    #[error("{path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error("tokenizing {text:?}: {message}")]
    Tokenize { text: String, message: String },
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

pub struct TextEncoder {
    tokenizer: Tokenizer,
    bert: Bert,
    pub hidden: usize,
    pub max_tokens: usize,
    pub config: BertConfig,
    device: Device,
}

/// Per-token features and the attention mask of a batch of instructions.
pub struct TextFeatures {
    /// `[B, T, hidden]`.
    pub tokens: Tensor,
    /// `[B, T]` f32, 1 token / 0 padding.
    pub mask: Tensor,
}

/// The folder the encoder is read from: `NAVONE_TEXT_ENCODER`, else [`DEFAULT_DIR`] under the
/// current directory or, when run from inside the workspace, its root.
pub fn default_dir() -> PathBuf {
    dir_for(None)
}

/// The encoder a checkpoint is read with: `NAVONE_TEXT_ENCODER`, else `text-encoder/` beside
/// the checkpoint (where `scripts/fetch-text-encoder.sh` puts it for the shipped ones), else
/// [`default_dir`]'s places. The checkpoint's folder comes first because a node runs from
/// wherever its launch was started, and a binary's build-time workspace may not be this one
/// (one target directory serves several clones).
pub fn dir_for(checkpoint: Option<&Path>) -> PathBuf {
    if let Ok(p) = std::env::var("NAVONE_TEXT_ENCODER") {
        return PathBuf::from(p);
    }
    let beside = checkpoint
        .and_then(Path::parent)
        .map(|d| d.join("text-encoder"));
    let here = PathBuf::from(DEFAULT_DIR);
    let built = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(DEFAULT_DIR);
    beside
        .into_iter()
        .chain([here])
        .find(|d| d.join("config.json").exists())
        .unwrap_or(built)
}

impl TextEncoder {
    pub fn load(dir: &Path, max_tokens: usize, device: &Device) -> Result<Self, TextError> {
        let file = |name: &str| {
            let p = dir.join(name);
            if p.exists() {
                Ok(p)
            } else {
                Err(TextError::Missing { path: p })
            }
        };
        let load = |path: &Path, e: &dyn std::fmt::Display| TextError::Load {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let cfg_path = file("config.json")?;
        let text = std::fs::read_to_string(&cfg_path).map_err(|e| load(&cfg_path, &e))?;
        let config: BertConfig = serde_json::from_str(&text).map_err(|e| load(&cfg_path, &e))?;
        config.check().map_err(|e| load(&cfg_path, &e))?;
        let tok_path = file("tokenizer.json")?;
        let mut tokenizer = Tokenizer::from_file(&tok_path).map_err(|e| load(&tok_path, &e))?;
        // Batches are padded here, to their longest instruction; a tokenizer.json may ask for
        // fixed-length padding (all-MiniLM-L6-v2's pads to 128), which would count padding
        // as tokens.
        tokenizer.with_padding(None);
        tokenizer
            .with_truncation(None)
            .map_err(|e| load(&tok_path, &e))?;
        let w_path = file("model.safetensors")?;
        let bytes = std::fs::read(&w_path).map_err(|e| load(&w_path, &e))?;
        let weights =
            candle_core::safetensors::load_buffer(&bytes, device).map_err(|e| load(&w_path, &e))?;
        let vb = VarBuilder::from_tensors(weights, DType::F32, device);
        let bert = Bert::load(vb, &config).map_err(|e| load(&w_path, &e))?;
        Ok(Self {
            tokenizer,
            bert,
            hidden: config.hidden_size,
            max_tokens,
            config,
            device: device.clone(),
        })
    }

    /// Token ids (with [CLS] … [SEP], cut to `max_tokens` keeping the final [SEP]).
    pub fn token_ids(&self, text: &str) -> Result<Vec<u32>, TextError> {
        let enc = self
            .tokenizer
            .encode(text, true)
            .map_err(|e| TextError::Tokenize {
                text: text.to_owned(),
                message: e.to_string(),
            })?;
        let mut ids = enc.get_ids().to_vec();
        if ids.len() > self.max_tokens {
            let last = *ids.last().expect("non-empty");
            ids.truncate(self.max_tokens - 1);
            ids.push(last);
        }
        Ok(ids)
    }

    /// Encodes a batch, padded to its longest instruction.
    pub fn encode(&self, texts: &[&str]) -> Result<TextFeatures, TextError> {
        let ids = texts
            .iter()
            .map(|t| self.token_ids(t))
            .collect::<Result<Vec<_>, _>>()?;
        self.encode_ids(&ids)
    }

    /// Runs the encoder on tokenized instructions, padded to the longest.
    pub fn encode_ids(&self, ids: &[Vec<u32>]) -> Result<TextFeatures, TextError> {
        let t = ids.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let b = ids.len();
        let mut flat = vec![0u32; b * t];
        let mut mask = vec![0f32; b * t];
        for (i, row) in ids.iter().enumerate() {
            flat[i * t..i * t + row.len()].copy_from_slice(row);
            mask[i * t..i * t + row.len()].fill(1.0);
        }
        crate::model::kernels::on_workers(|| {
            let input = Tensor::from_vec(flat, (b, t), &self.device)?;
            let mask = Tensor::from_vec(mask, (b, t), &self.device)?;
            let tokens = self.bert.forward(&input, &mask)?;
            Ok(TextFeatures { tokens, mask })
        })
    }

    /// The sentence-transformers embedding: mean over tokens (mask-weighted), L2-normalised.
    pub fn sentence_embedding(&self, text: &str) -> Result<Vec<f32>, TextError> {
        let f = self.encode(&[text])?;
        let m = f.mask.unsqueeze(2)?;
        let summed = f.tokens.broadcast_mul(&m)?.sum(1)?;
        let mean = summed.broadcast_div(&m.sum(1)?)?;
        let norm = mean.sqr()?.sum_keepdim(1)?.sqrt()?;
        Ok(mean.broadcast_div(&norm)?.squeeze(0)?.to_vec1()?)
    }
}
