//! The controller's subcommands, one module each, and the settings the node and its replay
//! load alike.

pub mod bench;
pub mod follow;
pub mod replay;
pub mod serve;

use anyhow::Result;
use navone_controller::ControllerConfig;
use navone_runtime::exit::misconfigured;
use std::path::Path;

/// The node's settings: `config` with the footprint grown by `padding` metres.
pub fn node_config(config: &Path, padding: f64) -> Result<ControllerConfig> {
    let mut cfg = ControllerConfig::load(config).map_err(misconfigured)?;
    if !(padding.is_finite() && padding >= 0.0) {
        return Err(misconfigured(format!(
            "--padding {padding}: expected a number of metres ≥ 0"
        )));
    }
    cfg.radius += padding;
    Ok(cfg)
}
