//! What the planner's test binaries share.

use navone_planner::model::ModelConfig;

/// A micro model (a 32-cell grid, 32-wide, two encoder layers) that trains in milliseconds,
/// with attention dropout `dropout`.
pub fn micro_config(dropout: f64) -> ModelConfig {
    ModelConfig::parse(
        &format!(
            "(grid: 32, patch: 8, dim: 32, heads: 2, mlp_ratio: 2, cross_layers: 1, \
             encoder_layers: 2, attn_dropout: {dropout:?}, sem_dim: 4, decoder_channels: [16, 16, 8], \
             final_kernel: 3, attention: ArFullSq, text_dim: 16, max_text_tokens: 8)"
        ),
        "micro",
    )
    .unwrap()
}
