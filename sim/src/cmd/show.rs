//! `navone-sim show`: the four panels of the paper's Figure 2 for one episode.

use anyhow::{bail, Context, Result};
use navone_runtime::atomic_file::write_png;
use navone_runtime::{DatasetLayout, Episode, EpisodeFile, TopDownMap, SPLITS};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct ShowArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: PathBuf,
    /// Episode id; with --split, looked up in that split only.
    #[arg(long)]
    episode: String,
    /// The split to look in (every split when not given).
    #[arg(long)]
    split: Option<String>,
    /// Where the picture goes (PNG).
    #[arg(long)]
    out: PathBuf,
}

/// The episode `id` and the split it is in.
fn find(data: &Path, id: &str, split: Option<&str>) -> Result<(&'static str, Episode)> {
    let layout = DatasetLayout::new(data);
    let splits: Vec<&'static str> = match split {
        Some(s) => match SPLITS.iter().find(|k| **k == s) {
            Some(k) => vec![*k],
            None => bail!("--split {s}: expected one of {}", SPLITS.join(", ")),
        },
        None => SPLITS.to_vec(),
    };
    for s in splits {
        let file = EpisodeFile::read(&layout.episodes_file(s))?;
        if let Some(e) = file
            .episodes
            .into_iter()
            .find(|e| e.episode_id.to_string() == id)
        {
            return Ok((s, e));
        }
    }
    bail!("episode {id} is in no split of {}", data.display())
}

pub fn run(a: ShowArgs) -> Result<()> {
    let (s, ep) = find(&a.data, &a.episode, a.split.as_deref())?;
    let map = TopDownMap::load(&DatasetLayout::new(&a.data).scene_dir(&ep.scene_id))?;
    let img = navone_sim::show::figure(&map, &ep);
    write_png(&a.out, &img).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!(
        "{s} episode {} ({}) drawn to {}",
        a.episode,
        ep.scene_id,
        a.out.display()
    );
    println!("{}", ep.instruction.instruction_text);
    Ok(())
}
