//! `navone-sim stats`: the paper's Table 1 (mean path length, mean instruction length and
//! sample count per split) for any dataset in the project's layout, with the instructions'
//! word-count distribution and the share of each instruction style.

use navone_runtime::metrics::quantile;
use navone_runtime::{DatasetLayout, EpisodeError, EpisodeFile, SPLITS};
use std::collections::BTreeMap;
use std::fmt::Write;

/// Statistics of one split.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitStats {
    pub split: &'static str,
    pub samples: usize,
    pub mean_path_m: f64,
    pub mean_instruction_words: f64,
    /// Share of reference paths between 3 and 25 m.
    pub in_range: f64,
    pub min_path_m: f64,
    pub max_path_m: f64,
    pub scenes: usize,
    /// Instruction words: 10th, 50th and 90th percentile, and the longest.
    pub words_p10_p50_p90_max: [usize; 4],
    /// Instructions per style.
    pub styles: BTreeMap<String, usize>,
}

pub fn split_stats(layout: &DatasetLayout) -> Result<Vec<SplitStats>, EpisodeError> {
    SPLITS
        .iter()
        .map(|&split| {
            let file = EpisodeFile::read(&layout.episodes_file(split))?;
            let eps = &file.episodes;
            let n = eps.len().max(1) as f64;
            let lens: Vec<f64> = eps.iter().map(|e| e.reference_length()).collect();
            let mut scenes: Vec<&str> = eps.iter().map(|e| e.scene_id.as_str()).collect();
            scenes.sort_unstable();
            scenes.dedup();
            let words: Vec<f64> = eps.iter().map(|e| e.instruction_words() as f64).collect();
            let words_at = |q: f64| match words.is_empty() {
                true => 0,
                false => quantile(&words, q) as usize,
            };
            let mut styles = BTreeMap::new();
            for e in eps {
                *styles.entry(e.instruction_style().to_string()).or_insert(0) += 1;
            }
            Ok(SplitStats {
                split,
                samples: eps.len(),
                mean_path_m: lens.iter().sum::<f64>() / n,
                mean_instruction_words: eps
                    .iter()
                    .map(|e| e.instruction_words() as f64)
                    .sum::<f64>()
                    / n,
                in_range: lens.iter().filter(|l| (3.0..=25.0).contains(*l)).count() as f64 / n,
                min_path_m: lens.iter().copied().fold(f64::INFINITY, f64::min),
                max_path_m: lens.iter().copied().fold(0.0, f64::max),
                scenes: scenes.len(),
                words_p10_p50_p90_max: [words_at(0.1), words_at(0.5), words_at(0.9), words_at(1.0)],
                styles,
            })
        })
        .collect()
}

/// Formats the table as the paper lays it out, plus the ranges.
pub fn table(stats: &[SplitStats]) -> String {
    let mut s = String::new();
    let row = |s: &mut String, name: &str, f: &dyn Fn(&SplitStats) -> String| {
        let _ = write!(s, "{name:<26}");
        for st in stats {
            let _ = write!(s, "{:>12}", f(st));
        }
        s.push('\n');
    };
    row(&mut s, "Metric", &|st| match st.split {
        "train" => "Train".into(),
        "val_seen" => "Val Seen".into(),
        _ => "Val Unseen".into(),
    });
    row(&mut s, "Path Len. (m)", &|st| {
        format!("{:.2}", st.mean_path_m)
    });
    row(&mut s, "Instr. Len.", &|st| {
        format!("{:.1}", st.mean_instruction_words)
    });
    row(&mut s, "Total Samples", &|st| st.samples.to_string());
    row(&mut s, "Scenes", &|st| st.scenes.to_string());
    row(&mut s, "Path 3-25 m (%)", &|st| {
        format!("{:.1}", 100.0 * st.in_range)
    });
    row(&mut s, "Path min-max (m)", &|st| {
        format!("{:.1}-{:.1}", st.min_path_m, st.max_path_m)
    });
    row(&mut s, "Words p10/50/90/max", &|st| {
        let [a, b, c, d] = st.words_p10_p50_p90_max;
        format!("{a}/{b}/{c}/{d}")
    });
    let mut styles: Vec<&String> = stats.iter().flat_map(|st| st.styles.keys()).collect();
    styles.sort_unstable();
    styles.dedup();
    for style in styles {
        row(&mut s, &format!("Style {style} (%)"), &|st| {
            let n = st.styles.get(style).copied().unwrap_or(0);
            format!("{:.1}", 100.0 * n as f64 / st.samples.max(1) as f64)
        });
    }
    s
}
