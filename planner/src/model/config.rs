//! The network's RON configuration (`configs/model/*.ron`), stored inside every checkpoint
//! so that a checkpoint describes itself.

use super::kernels::Packing;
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

/// The arithmetic of the network's linear layers when it infers (training is f32).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Precision {
    /// bf16 where the CPU multiplies it, f32 otherwise: on a 2-core Zen 5 the network alone
    /// ran 0.56–0.74× of its f32 time for the paper config and 0.69–0.92× for the tiny one
    /// (the narrowest shipped), the tiny model's SR on `val_unseen` 86.8 % against 86.9 %
    /// (docs/training-and-evaluation.md).
    #[default]
    #[serde(alias = "auto")]
    Auto,
    #[serde(alias = "f32")]
    F32,
    /// bf16 weights and inputs with f32 sums, on a CPU with AVX512-BF16; f32 on others.
    #[serde(alias = "bf16")]
    Bf16,
}

/// Overrides a checkpoint's precision for a whole run (`auto`, `f32` or `bf16`).
pub const PRECISION_ENV: &str = "NAVONE_PRECISION";

impl Precision {
    /// How the network packs its layers on a CPU that does (`bf16_cpu`) or does not
    /// multiply bf16.
    pub fn packing(self, bf16_cpu: bool) -> Packing {
        match self {
            Precision::Bf16 | Precision::Auto if bf16_cpu => Packing::Bf16,
            _ => Packing::F32,
        }
    }

    /// [`PRECISION_ENV`]'s precision, else `self`; an unknown value is an error naming it.
    pub fn or_env(self) -> Result<Self, ConfigError> {
        match std::env::var(PRECISION_ENV) {
            Err(_) => Ok(self),
            Ok(v) => Self::parse(&v).ok_or(ConfigError::Invalid {
                origin: PRECISION_ENV.into(),
                problem: format!("{v:?} is not auto, f32 or bf16"),
            }),
        }
    }

    /// `auto`, `f32` or `bf16` (any case).
    pub fn parse(text: &str) -> Option<Self> {
        match text.to_ascii_lowercase().as_str() {
            "auto" => Some(Precision::Auto),
            "f32" => Some(Precision::F32),
            "bf16" => Some(Precision::Bf16),
            _ => None,
        }
    }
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
    /// Inference arithmetic; a checkpoint without it is `Auto`.
    #[serde(default)]
    pub precision: Precision,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_is_taken_only_where_the_cpu_multiplies_it() {
        use Packing::{Bf16, F32};
        for (precision, cpu, want) in [
            (Precision::Bf16, true, Bf16),
            (Precision::Auto, true, Bf16),
            // The fallback: no AVX512-BF16, f32 whatever was asked.
            (Precision::Bf16, false, F32),
            (Precision::Auto, false, F32),
            (Precision::F32, true, F32),
        ] {
            assert_eq!(
                precision.packing(cpu),
                want,
                "{precision:?}, bf16 CPU {cpu}"
            );
        }
        assert_eq!(Precision::parse("BF16"), Some(Precision::Bf16));
        assert_eq!(Precision::parse("fp16"), None);
    }

    #[test]
    fn a_config_without_a_precision_is_auto_and_one_with_it_keeps_it() {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/model/tiny.ron"),
        )
        .unwrap();
        let c = ModelConfig::parse(&text, "tiny.ron").unwrap();
        assert_eq!(c.precision, Precision::Auto);
        let f32 = ModelConfig {
            precision: Precision::F32,
            ..c
        };
        assert_eq!(ModelConfig::parse(&f32.to_ron(), "stored").unwrap(), f32);
        // The names `NAVONE_PRECISION` takes work in a file too.
        let lower = ModelConfig::parse(&text.replace("grid:", "precision: bf16, grid:"), "x.ron");
        assert_eq!(lower.unwrap().precision, Precision::Bf16);
        let e = ModelConfig::parse(&text.replace("grid:", "precision: Fp16, grid:"), "x.ron");
        assert!(e.unwrap_err().to_string().contains("Fp16"));
    }
}
