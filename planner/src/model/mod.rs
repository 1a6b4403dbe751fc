//! The NavOne network in candle: config, layers, encoder variants, decoder, checkpoints.

pub mod checkpoint;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod kernels;
pub mod layers;
pub mod navone;
pub mod seeded;

pub use config::{Attention, ModelConfig, Precision};
pub use navone::{ModelInput, NavOne};

/// The largest absolute difference between two tensors of one shape (for tests).
#[cfg(test)]
pub(crate) fn max_diff(a: &candle_core::Tensor, b: &candle_core::Tensor) -> f32 {
    (a - b)
        .and_then(|d| d.abs()?.flatten_all()?.max(0)?.to_scalar())
        .expect("tensors of one shape")
}
