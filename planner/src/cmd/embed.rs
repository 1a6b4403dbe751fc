//! `navone-planner embed`: the text encoder's sentence embedding of one text, as JSON (the
//! fixture test compares it with sentence-transformers).

use anyhow::Result;
use candle_core::Device;
use navone_planner::text::{default_dir, TextEncoder};

#[derive(clap::Args)]
pub struct EmbedArgs {
    /// The text to embed.
    #[arg(long)]
    text: String,
}

pub fn run(a: EmbedArgs) -> Result<()> {
    let enc = TextEncoder::load(&default_dir(), 512, &Device::Cpu)?;
    println!(
        "{}",
        serde_json::to_string(&enc.sentence_embedding(&a.text)?)?
    );
    Ok(())
}
