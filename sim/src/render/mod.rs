//! The egocentric renderer: RGB, metric depth and semantic labels of a generated house seen
//! from a robot's camera, along a frontier-exploration trajectory, written as a TUM RGB-D
//! sequence (`navone-sim render`) for the mapper to rebuild the top-down maps from.

pub mod camera;
pub mod explore;
pub mod solid;

use crate::grid::Clearance;
use crate::house::House;
use anyhow::{Context, Result};
use camera::CameraRig;
use explore::{explore, ExploreConfig, ExploreStats};
use nalgebra::{UnitQuaternion, Vector3};
use navone_rgbd::{Intrinsics, SequenceWriter};
use navone_runtime::{Pixel, TopDownMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use solid::Solid;
use std::path::Path;

/// Height of walls and ceiling, m.
pub const CEILING_M: f32 = 2.6;
/// Frame period of the written sequence, s.
const FRAME_DT: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderConfig {
    pub rig: CameraRig,
    pub explore: ExploreConfig,
    /// Depth noise: standard deviation `k · d²` (structured-light sensors), m⁻¹; 0 for none.
    pub depth_noise: f64,
    /// Pose noise written into `groundtruth.txt`: translation σ (m) and rotation σ (degrees).
    pub pose_noise_m: f64,
    pub pose_noise_deg: f64,
    pub seed: u64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            rig: CameraRig {
                intrinsics: Intrinsics::from_hfov(640, 480, 90.0),
                height_m: 1.25,
                pitch_deg: 0.0,
                max_range_m: 10.0,
            },
            explore: ExploreConfig::default(),
            depth_noise: 0.0,
            pose_noise_m: 0.0,
            pose_noise_deg: 0.0,
            seed: 0,
        }
    }
}

/// What a render wrote, saved as `render.json` beside the sequence.
#[derive(Debug, Clone, Serialize)]
pub struct RenderSummary {
    pub scene: String,
    pub frames: usize,
    pub targets: usize,
    /// Share of the true free area the camera saw.
    pub coverage: f64,
}

/// A start cell drawn among those with at least 0.5 m clearance.
fn pick_start(map: &TopDownMap, rng: &mut impl Rng) -> Result<(f64, f64, f64)> {
    let clear = Clearance::of(map);
    let need = 0.5 / map.meta.meters_per_pixel;
    let cells: Vec<(i32, i32)> = (0..clear.height)
        .flat_map(|r| (0..clear.width).map(move |c| (r, c)))
        .filter(|&p| clear.at(p) as f64 >= need)
        .collect();
    anyhow::ensure!(
        !cells.is_empty(),
        "the house has no cell with 0.5 m clearance to start in"
    );
    let (r, c) = cells[rng.random_range(0..cells.len())];
    let p = map
        .transform()
        .pixel_center_to_world(Pixel::new(r as i64, c as i64));
    Ok((
        p.x,
        p.y,
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    ))
}

/// Renders an exploration of the scene folder `scene_dir` into the TUM folder `out`, calling
/// `written` with the number of frames written after each one.
pub fn render_scene(
    scene_dir: &Path,
    out: &Path,
    cfg: &RenderConfig,
    mut written: impl FnMut(usize),
) -> Result<RenderSummary> {
    let map = TopDownMap::load(scene_dir)?;
    let house = House::load_layout(scene_dir).with_context(|| {
        format!(
            "{} has no readable layout.ron (the renderer needs the generated geometry)",
            scene_dir.display()
        )
    })?;
    let solid = Solid::new(map, &house, CEILING_M);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let start = pick_start(&solid.map, &mut rng)?;
    let mut writer = SequenceWriter::create(out, cfg.rig.intrinsics)?;
    let unit = Normal::new(0.0, 1.0).expect("a unit normal");
    let mut depth = Vec::new();
    let mut t = 0.0;
    let mut frames = 0;
    let stats: ExploreStats = explore(&solid, cfg.rig, cfg.explore, start, |pose, view| {
        depth.clear();
        depth.extend(view.depth.iter().map(|&d| {
            if d > 0.0 && cfg.depth_noise > 0.0 {
                let sigma = cfg.depth_noise * (d as f64).powi(2);
                (d as f64 + sigma * unit.sample(&mut rng)).max(0.0) as f32
            } else {
                d
            }
        }));
        let mut noisy = *pose;
        if cfg.pose_noise_m > 0.0 || cfg.pose_noise_deg > 0.0 {
            let mut v = || unit.sample(&mut rng);
            noisy.position += Vector3::new(v(), v(), v()) * cfg.pose_noise_m;
            let axis = Vector3::new(v(), v(), v());
            let angle = cfg.pose_noise_deg.to_radians() * v();
            noisy.rotation =
                UnitQuaternion::from_scaled_axis(axis.normalize() * angle) * noisy.rotation;
        }
        writer.write(t, &view.rgb, &depth, Some(&view.labels), &noisy)?;
        t += FRAME_DT;
        frames += 1;
        written(frames);
        Ok(())
    })?;
    writer.finish()?;
    let summary = RenderSummary {
        scene: house.name.clone(),
        frames: stats.frames,
        targets: stats.targets,
        coverage: stats.coverage,
    };
    let json = serde_json::to_vec_pretty(&summary)?;
    navone_runtime::atomic_file::write_atomic(&out.join("render.json"), &json)?;
    Ok(summary)
}
