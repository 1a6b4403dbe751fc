//! `navone-planner analyze`: the paper's Appendix E angle matrix (Table 8) — mean angles in
//! degrees between the visual, instruction, initial-rotation and initial-position features
//! of a trained network over a split's episodes.

use navone_planner::infer::NavOnePlanner;
use navone_planner::inputs::{batch, model_grid, pose_features, MapTensors};
use navone_runtime::{DatasetLayout, EpisodeFile, TopDownMap};
use std::collections::HashMap;
use std::fmt::Write;

pub const NAMES: [&str; 4] = [
    "Visual",
    "Instruction",
    "Initial Rotation",
    "Initial Position",
];

/// Mean pairwise angles (degrees) over the first `n` episodes of `split`.
pub fn angle_matrix(
    planner: &NavOnePlanner,
    data: &DatasetLayout,
    split: &str,
    n: usize,
) -> anyhow::Result<[[f64; 4]; 4]> {
    let file = EpisodeFile::read(&data.episodes_file(split))?;
    let device = candle_core::Device::Cpu;
    let grid = planner.model.config.grid as u32;
    let mut maps: HashMap<String, TopDownMap> = HashMap::new();
    let mut sum = [[0f64; 4]; 4];
    let mut count = 0usize;
    for ep in file.episodes.iter().take(n) {
        if !maps.contains_key(&ep.scene_id) {
            maps.insert(
                ep.scene_id.clone(),
                model_grid(&TopDownMap::load(&data.scene_dir(&ep.scene_id))?, grid)?,
            );
        }
        let g = &maps[&ep.scene_id];
        let start = ep
            .start_pose()
            .ok_or_else(|| anyhow::anyhow!("episode {}: bad start pose", ep.episode_id))?;
        let text = planner
            .text
            .encode(&[ep.instruction.instruction_text.as_str()])?;
        let input = batch(
            &[&MapTensors::from_map(g, &device)?],
            &[pose_features(g, &start)],
            &text,
            &device,
        )?;
        let f: Vec<Vec<f32>> = planner
            .model
            .features(&input)?
            .iter()
            .map(|t| t.squeeze(0)?.to_vec1())
            .collect::<candle_core::Result<_>>()?;
        for i in 0..4 {
            for j in 0..4 {
                let dot: f64 = f[i]
                    .iter()
                    .zip(&f[j])
                    .map(|(a, b)| (*a as f64) * (*b as f64))
                    .sum();
                let norm = |v: &[f32]| v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
                let cos = (dot / (norm(&f[i]) * norm(&f[j])).max(1e-12)).clamp(-1.0, 1.0);
                sum[i][j] += if i == j { 0.0 } else { cos.acos().to_degrees() };
            }
        }
        count += 1;
    }
    Ok(sum.map(|row| row.map(|v| v / count.max(1) as f64)))
}

pub fn table(m: &[[f64; 4]; 4]) -> String {
    let mut s = format!("{:<18}", "");
    for n in NAMES {
        let _ = write!(s, "{n:>18}");
    }
    s.push('\n');
    for (i, row) in m.iter().enumerate() {
        let _ = write!(s, "{:<18}", NAMES[i]);
        for v in row {
            let _ = write!(s, "{v:>18.1}");
        }
        s.push('\n');
    }
    s
}

#[derive(clap::Args)]
pub struct AnalyzeArgs {
    /// NavOne checkpoint.
    #[arg(long, default_value = "models/navone-tiny.safetensors")]
    checkpoint: std::path::PathBuf,
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    data: std::path::PathBuf,
    /// Split whose episodes are analysed.
    #[arg(long, default_value = "val_seen")]
    split: String,
    /// Episodes to average over.
    #[arg(long, default_value_t = 100)]
    n: usize,
}

pub fn run(a: AnalyzeArgs) -> anyhow::Result<()> {
    let planner = navone_planner::PlannerKind::navone(&a.checkpoint)?;
    let m = angle_matrix(&planner, &DatasetLayout::new(&a.data), &a.split, a.n.max(1))?;
    print!("{}", table(&m));
    Ok(())
}
