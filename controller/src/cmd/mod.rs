//! The controller's subcommands, one module each, and the settings every one of them loads
//! alike.

pub mod bench;
pub mod follow;
pub mod replay;
pub mod serve;

use anyhow::Result;
use navone_controller::ControllerConfig;
use navone_runtime::body::BodyArgs;
use navone_runtime::exit::misconfigured;
use std::path::PathBuf;

/// `--config FILE [--profile NAME] [--padding M] [--body FILE]`: the controller's settings.
#[derive(clap::Args)]
pub struct ConfigArgs {
    /// Controller settings (RON).
    #[arg(long, default_value = "configs/controller.ron")]
    config: PathBuf,
    /// One of the config's `profiles` (e.g. explore), over its top-level settings.
    #[arg(long)]
    profile: Option<String>,
    /// Footprint padding, m: the footprint the controller keeps clear of obstacles grows by
    /// this beyond the body's radius (for a map made live, whose walls may lie a cell off).
    #[arg(long, default_value_t = 0.0)]
    padding: f64,
    #[command(flatten)]
    body: BodyArgs,
}

impl ConfigArgs {
    /// The settings: the config with the profile's changes, the body's footprint grown by
    /// the padding.
    pub fn load(&self) -> Result<ControllerConfig> {
        let padding = self.padding;
        if !(padding.is_finite() && padding >= 0.0) {
            return Err(misconfigured(format!(
                "--padding {padding}: expected a number of metres ≥ 0"
            )));
        }
        let body = self.body.load().map_err(misconfigured)?;
        let mut cfg = ControllerConfig::load(&self.config, self.profile.as_deref(), &body)
            .map_err(misconfigured)?;
        cfg.radius += padding;
        Ok(cfg)
    }
}
