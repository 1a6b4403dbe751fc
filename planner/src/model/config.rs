//! The network's RON configuration (`configs/model/*.ron`), stored inside every checkpoint
//! so that a checkpoint describes itself.

use navone_runtime::ron_file::{parse_ron, read_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// How the ViT encoder connects its layers (the paper's three rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Attention {
    /// Plain residual chain.
    Standard,
    /// Full Attention Residuals with one learned depth query per layer.
    ArFull,
    /// Full Attention Residuals with spatial-aware depth queries (paper eq. 3).
    ArFullSq,
}

/// Which map layers the network reads (the paper's Table 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Modalities {
    /// RGB, occupancy and the semantic embedding.
    #[default]
    All,
    /// RGB only.
    Rgb,
    /// The semantic embedding only.
    Sem,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Side of the square model grid, cells.
    pub grid: usize,
    /// Patch side P.
    pub patch: usize,
    /// Width D.
    pub dim: usize,
    pub heads: usize,
    pub mlp_ratio: usize,
    pub cross_layers: usize,
    pub encoder_layers: usize,
    pub attn_dropout: f64,
    /// D_sem of the semantic embedding.
    pub sem_dim: usize,
    /// Output channels of the stride-2 transposed convolutions, one per doubling.
    pub decoder_channels: Vec<usize>,
    pub final_kernel: usize,
    pub attention: Attention,
    /// Hidden size of the text encoder.
    pub text_dim: usize,
    pub max_text_tokens: usize,
    #[serde(default)]
    pub modalities: Modalities,
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] RonFileError),
    #[error("{origin}: {problem}")]
    Invalid { origin: String, problem: String },
}

impl ModelConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let c: Self = read_ron(path)?;
        c.check(&path.display().to_string())?;
        Ok(c)
    }

    /// Parses a config stored as text (e.g. in a checkpoint); `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self, ConfigError> {
        let c: Self = parse_ron(text, Path::new(source))?;
        c.check(source)?;
        Ok(c)
    }

    pub fn to_ron(&self) -> String {
        ron::ser::to_string(self).expect("a model config serialises")
    }

    /// Patches along one side.
    pub fn side(&self) -> usize {
        self.grid / self.patch
    }

    pub fn tokens(&self) -> usize {
        self.side() * self.side()
    }

    /// Input channels: RGB 3 + occupancy 1 + semantic embedding, or the selected ones.
    pub fn in_channels(&self) -> usize {
        match self.modalities {
            Modalities::All => 4 + self.sem_dim,
            Modalities::Rgb => 3,
            Modalities::Sem => self.sem_dim,
        }
    }

    fn check(&self, source: &str) -> Result<(), ConfigError> {
        let bad = |problem: String| {
            Err(ConfigError::Invalid {
                origin: source.to_owned(),
                problem,
            })
        };
        if self.patch == 0 || !self.grid.is_multiple_of(self.patch) {
            return bad(format!(
                "grid {} is not a multiple of patch {}",
                self.grid, self.patch
            ));
        }
        if !self.patch.is_power_of_two()
            || self.decoder_channels.len() != self.patch.trailing_zeros() as usize
        {
            return bad(format!(
                "patch {} needs log2(patch) decoder stages; decoder_channels has {}",
                self.patch,
                self.decoder_channels.len()
            ));
        }
        if self.heads == 0 || !self.dim.is_multiple_of(self.heads) {
            return bad(format!(
                "dim {} is not a multiple of heads {}",
                self.dim, self.heads
            ));
        }
        if !(0.0..1.0).contains(&self.attn_dropout) {
            return bad(format!(
                "attn_dropout {} is not in [0, 1)",
                self.attn_dropout
            ));
        }
        if self.final_kernel.is_multiple_of(2) {
            return bad(format!(
                "final_kernel {} must be odd (same padding)",
                self.final_kernel
            ));
        }
        if self.encoder_layers == 0 {
            return bad("encoder_layers must be ≥ 1".into());
        }
        if self.max_text_tokens < 2
            || self.text_dim == 0
            || self.mlp_ratio == 0
            || self.sem_dim == 0
        {
            return bad("max_text_tokens ≥ 2 and text_dim, mlp_ratio, sem_dim ≥ 1 expected".into());
        }
        Ok(())
    }
}
