//! The NavOne network in candle: config, layers, encoder variants, decoder, checkpoints.

pub mod checkpoint;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod kernels;
pub mod layers;
pub mod navone;

pub use config::{Attention, ModelConfig};
pub use navone::{ModelInput, NavOne};
