//! `navone-sim generate`: houses for the `train` / `val_seen` split and unseen houses for
//! `val_unseen`, each written as a scene folder, and the three R2R-CE episode files. The
//! default counts mirror R2R-TopDown (61 + 11 houses; 6196 / 439 / 1003 episodes); the same
//! seed gives byte-identical files whatever the thread count.

use crate::episodes::{sample, Trajectory};
use crate::grid::Clearance;
use crate::house::House;
use crate::instruction::styles::StyleMix;
use crate::instruction::Route;
use indicatif::ParallelProgressIterator;
use navone_runtime::episode::{EpisodeId, EpisodeInfo, Extra, GroundTruth, Vocab};
use navone_runtime::ron_file::write_ron;
use navone_runtime::{
    DatasetLayout, Episode, EpisodeFile, Goal, GridTransform, Instruction, Pixel, Pose,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// Instructions written for each trajectory, as R2R has three per path.
pub const INSTRUCTIONS_PER_TRAJECTORY: usize = 3;

/// How many houses and episodes to make.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Counts {
    pub train_houses: usize,
    pub unseen_houses: usize,
    pub train: usize,
    pub val_seen: usize,
    pub val_unseen: usize,
}

impl Counts {
    /// The paper's counts (Table 1) scaled by `scale` (houses rounded up, at least one).
    pub fn scaled(scale: f64) -> Counts {
        let eps = |n: f64| ((n * scale).round() as usize).max(1);
        let houses = |n: f64| ((n * scale).ceil() as usize).max(1);
        Counts {
            train_houses: houses(61.0),
            unseen_houses: houses(11.0),
            train: eps(6196.0),
            val_seen: eps(439.0),
            val_unseen: eps(1003.0),
        }
    }
}

/// What a generation run made, written as `dataset.ron`.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    pub generator: String,
    pub seed: u64,
    pub scale: f64,
    pub counts: Counts,
    /// The instruction styles (`route`: R2R's full descriptions only; `mixed`).
    pub styles: StyleMix,
    pub train_houses: Vec<String>,
    pub unseen_houses: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("--scale {0} is out of range; expected 0 < scale ≤ 10")]
    BadScale(f64),
    #[error(transparent)]
    Scene(#[from] navone_runtime::SceneError),
    #[error(transparent)]
    Episodes(#[from] navone_runtime::EpisodeError),
    #[error(transparent)]
    Ron(#[from] navone_runtime::ron_file::RonFileError),
}

struct Job {
    name: String,
    seed: u64,
    /// Episodes wanted for the first split (train or val_unseen) and for val_seen.
    first: usize,
    seen: usize,
    styles: StyleMix,
}

/// Episodes of one house, for its first split and for val_seen.
struct HouseEpisodes {
    first: Vec<Episode>,
    seen: Vec<Episode>,
}

fn share(total: usize, parts: usize, i: usize) -> usize {
    total / parts + usize::from(i < total % parts)
}

fn round(v: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (v * k).round() / k
}

fn world(t: &GridTransform, (r, c): (i32, i32)) -> [f64; 3] {
    let p = t.pixel_center_to_world(Pixel::new(r as i64, c as i64));
    [round(p.x, 4), 0.0, round(p.y, 4)]
}

/// Turns trajectories into `count` episodes (up to three instructions each). Ids are set
/// later, once every house is done.
#[allow(clippy::too_many_arguments)]
fn episodes_of(
    rng: &mut impl Rng,
    house: &House,
    rooms: &[i16],
    trajs: &[Trajectory],
    first_id: usize,
    count: usize,
    styles: StyleMix,
) -> Vec<Episode> {
    let t = house.meta().transform();
    let mut out = Vec::with_capacity(count);
    for (k, traj) in trajs.iter().enumerate() {
        let goal = &house.objects[traj.goal.object];
        let route = Route::analyse(house, rooms, &traj.dense, traj.yaw, goal);
        let start = world(&t, traj.start);
        let rotation = Pose::from_yaw(start[0], 0.0, start[2], traj.yaw)
            .rotation_xyzw()
            .map(|v| round(v, 6));
        let reference_path: Vec<[f64; 3]> = traj.waypoints.iter().map(|&c| world(&t, c)).collect();
        let geodesic = round(navone_runtime::episode::path_length_xz(&reference_path), 4);
        for _ in 0..INSTRUCTIONS_PER_TRAJECTORY {
            if out.len() >= count {
                break;
            }
            out.push(Episode {
                episode_id: EpisodeId::Num(0),
                trajectory_id: EpisodeId::Num((first_id + k) as u64),
                scene_id: house.name.clone(),
                start_position: start,
                start_rotation: rotation,
                instruction: instruction(route.write_in(rng, styles), styles),
                reference_path: reference_path.clone(),
                goals: vec![Goal {
                    position: world(&t, traj.goal.cell),
                    radius: 3.0,
                    extra: Extra::new(),
                }],
                info: EpisodeInfo {
                    geodesic_distance: geodesic,
                    extra: Extra::new(),
                },
                extra: Extra::new(),
            });
        }
    }
    out
}

/// Writes each split as VLN-CE reads it: the episodes with their instruction tokens in one
/// vocabulary (of the train split's words, as R2R-CE's), and the expert's actions beside.
fn write_splits(
    layout: &DatasetLayout,
    splits: [(&str, Vec<Episode>); 3],
) -> Result<(), GenerateError> {
    let vocab = Vocab::from_texts(
        splits[0]
            .1
            .iter()
            .map(|e| e.instruction.instruction_text.as_str()),
    );
    let indexer = vocab.indexer();
    for (split, mut episodes) in splits {
        for e in &mut episodes {
            e.instruction.instruction_tokens =
                Some(indexer.token_ids(&e.instruction.instruction_text));
        }
        GroundTruth::of(&episodes).write(&layout.ground_truth_file(split))?;
        EpisodeFile {
            episodes,
            instruction_vocab: Some(vocab.clone()),
            extra: Extra::new(),
        }
        .write(&layout.episodes_file(split))?;
    }
    Ok(())
}

fn build_house(job: &Job, layout: &DatasetLayout) -> Result<HouseEpisodes, GenerateError> {
    let mut rng = ChaCha8Rng::seed_from_u64(job.seed);
    let trajs_for = |n: usize| n.div_ceil(INSTRUCTIONS_PER_TRAJECTORY);
    let mut best = None;
    // A house that cannot hold enough distinct routes (too few identifiable goals) is
    // drawn again; after a few tries the best one is kept.
    for _ in 0..8 {
        let house = House::generate(&mut rng, &job.name);
        let raster = house.rasterize();
        let clear = Clearance::of(&raster.map);
        let need = trajs_for(job.first) + trajs_for(job.seen);
        let trajs = sample(&mut rng, &house, &raster.rooms, &clear, need);
        let enough = trajs.len() >= need;
        let better = best
            .as_ref()
            .is_none_or(|b: &(House, _, Vec<Trajectory>)| trajs.len() > b.2.len());
        if better {
            best = Some((house, raster, trajs));
        }
        if enough {
            break;
        }
    }
    let (house, raster, trajs) = best.expect("at least one house was drawn");
    let dir = layout.scene_dir(&house.name);
    raster.map.save(&dir)?;
    house.save_layout(&dir)?;
    let split_at = trajs_for(job.first).min(trajs.len());
    let first = episodes_of(
        &mut rng,
        &house,
        &raster.rooms,
        &trajs[..split_at],
        0,
        job.first,
        job.styles,
    );
    let seen = episodes_of(
        &mut rng,
        &house,
        &raster.rooms,
        &trajs[split_at..],
        split_at,
        job.seen,
        job.styles,
    );
    Ok(HouseEpisodes { first, seen })
}

/// An episode's instruction; a mixed dataset says each one's style (`instruction.style`,
/// a field VLN-CE's loader ignores).
fn instruction(w: crate::instruction::styles::Written, styles: StyleMix) -> Instruction {
    let mut extra = Extra::new();
    if styles == StyleMix::Mixed {
        extra.insert("style".into(), w.style.name().into());
    }
    Instruction {
        instruction_text: w.text,
        instruction_tokens: None,
        extra,
    }
}

/// Generates the dataset into `out`, with instructions in `styles`.
pub fn generate(
    out: &Path,
    seed: u64,
    scale: f64,
    styles: StyleMix,
) -> Result<Manifest, GenerateError> {
    if !(scale > 0.0 && scale <= 10.0) {
        return Err(GenerateError::BadScale(scale));
    }
    let counts = Counts::scaled(scale);
    let layout = DatasetLayout::new(out);
    std::fs::create_dir_all(out.join("episodes")).map_err(|source| {
        navone_runtime::EpisodeError::Write {
            path: out.join("episodes"),
            source,
        }
    })?;
    let mut jobs = Vec::new();
    for i in 0..counts.train_houses {
        jobs.push(Job {
            name: format!("house_{i:03}"),
            seed: seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(i as u64),
            first: share(counts.train, counts.train_houses, i),
            seen: share(counts.val_seen, counts.train_houses, i),
            styles,
        });
    }
    for i in 0..counts.unseen_houses {
        let idx = counts.train_houses + i;
        jobs.push(Job {
            name: format!("house_{idx:03}"),
            seed: seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(1_000_000 + i as u64),
            first: share(counts.val_unseen, counts.unseen_houses, i),
            seen: 0,
            styles,
        });
    }
    let bar = navone_runtime::progress::bar(jobs.len() as u64, "houses");
    bar.set_message("generating");
    let results: Vec<HouseEpisodes> = jobs
        .par_iter()
        .progress_with(bar.clone())
        .map(|job| build_house(job, &layout))
        .collect::<Result<_, _>>()?;
    bar.finish_with_message("generated");

    // Trajectory ids are unique across the dataset (house index × 10000 + route); episode
    // ids run within each split.
    let mut splits: [(&str, Vec<Episode>); 3] = [
        ("train", vec![]),
        ("val_seen", vec![]),
        ("val_unseen", vec![]),
    ];
    for (h, res) in results.into_iter().enumerate() {
        let first = if h < counts.train_houses { 0 } else { 2 };
        for (split, eps) in [(first, res.first), (1, res.seen)] {
            for mut e in eps {
                if let EpisodeId::Num(t) = e.trajectory_id {
                    e.trajectory_id = EpisodeId::Num(h as u64 * 10_000 + t);
                }
                e.episode_id = EpisodeId::Num(splits[split].1.len() as u64);
                splits[split].1.push(e);
            }
        }
    }
    write_splits(&layout, splits)?;
    let manifest = Manifest {
        generator: format!("navone-sim {}", env!("CARGO_PKG_VERSION")),
        seed,
        scale,
        counts,
        styles,
        train_houses: jobs[..counts.train_houses]
            .iter()
            .map(|j| j.name.clone())
            .collect(),
        unseen_houses: jobs[counts.train_houses..]
            .iter()
            .map(|j| j.name.clone())
            .collect(),
    };
    write_ron(&out.join("dataset.ron"), &manifest)?;
    Ok(manifest)
}
