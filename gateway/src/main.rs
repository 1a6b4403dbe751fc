//! `navone-gateway --config FILE.ron`: bridges the channels the config names between this
//! machine's loop (`NAVONE_NAMESPACE`) and zenoh. Exit codes: [`navone_runtime::exit`].

use anyhow::Context;
use clap::Parser;
use navone_gateway::config::GatewayConfig;
use navone_runtime::exit;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Bridges a NavOne loop's channels between iceoryx2 and zenoh")]
struct Cli {
    /// The gateway's RON config (zenoh endpoints, exported and imported topics).
    #[arg(long)]
    config: PathBuf,
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    let cli = Cli::parse();
    exit::code(run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let cfg = GatewayConfig::load(&cli.config).map_err(exit::misconfigured)?;
    navone_gateway::run(&cfg).context("gateway")?;
    Ok(())
}
