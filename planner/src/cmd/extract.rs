//! `navone-planner extract`: the Path Extractor on a path and a goal probability map (16-bit
//! PNGs) and an occupancy map, from a start cell; the extraction as JSON.

use anyhow::{bail, Context, Result};
use navone_planner::prob_map::ProbMap;
use navone_planner::{CostModel, Extractor, Grid};
use navone_runtime::atomic_file::write_json;
use navone_runtime::cli::numbers;
use navone_runtime::occupancy::{traversable, Occupancy, UnknownCells};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct ExtractArgs {
    /// Path probability map: 16-bit PNG, 0..65535 ↦ 0..1.
    #[arg(long)]
    path_prob: PathBuf,
    /// Goal probability map: 16-bit PNG, 0..65535 ↦ 0..1.
    #[arg(long)]
    goal_prob: PathBuf,
    /// 8-bit occupancy PNG: 255 free, 0 obstacle, 205 unknown (not crossed).
    #[arg(long)]
    occ: PathBuf,
    /// Start cell as ROW,COL.
    #[arg(long, value_name = "ROW,COL", value_parser = numbers::<i64, 2>)]
    start: [i64; 2],
    /// Cost model of the search.
    #[arg(long, value_enum, default_value_t = CostModel::Paper)]
    cost: CostModel,
    /// Where the extraction goes (JSON).
    #[arg(long)]
    out: PathBuf,
}

fn read_occ(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let img = image::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let image::DynamicImage::ImageLuma8(img) = img else {
        bail!(
            "{} is {:?}; expected an 8-bit greyscale PNG (255 free, 0 obstacle, 205 unknown)",
            path.display(),
            img.color()
        );
    };
    if let Some((x, y, p)) = img
        .enumerate_pixels()
        .find(|(_, _, p)| Occupancy::from_value(p.0[0]).is_none())
    {
        bail!(
            "{}: value {} at row {y}, column {x}; expected 0 (obstacle), 205 (unknown) or 255 \
             (free)",
            path.display(),
            p.0[0]
        );
    }
    let occ = traversable(img.as_raw(), UnknownCells::Lethal);
    Ok((img.width() as usize, img.height() as usize, occ))
}

pub fn run(a: ExtractArgs) -> Result<()> {
    let p = ProbMap::read_png(&a.path_prob)?;
    let g = ProbMap::read_png(&a.goal_prob)?;
    let (w, h, occ) = read_occ(&a.occ)?;
    for (name, m) in [(&a.path_prob, &p), (&a.goal_prob, &g)] {
        if (m.width, m.height) != (w, h) {
            bail!(
                "{} is {}×{} but {} is {w}×{h}",
                name.display(),
                m.width,
                m.height,
                a.occ.display()
            );
        }
    }
    let grid = Grid {
        width: w,
        height: h,
        path_prob: &p.data,
        goal_prob: &g.data,
        occ: &occ,
    };
    let e = Extractor::new().extract(&grid, (a.start[0], a.start[1]), a.cost)?;
    write_json(&a.out, &e).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!(
        "{} cells, {} waypoints, cost {:.3}, goal {:?}{}, {} obstacle cells crossed -> {}",
        e.path.len(),
        e.waypoints.len(),
        e.total_cost,
        e.goal,
        if e.goal_snapped { " (snapped)" } else { "" },
        e.obstacle_cells_crossed,
        a.out.display()
    );
    Ok(())
}
