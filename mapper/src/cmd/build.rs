//! `navone-mapper build`: a TUM-layout sequence (or a PLY cloud) → a scene folder plus the
//! ROS map pair, with a progress bar and a summary of what was fused.

use anyhow::{Context, Result};
use navone_mapper::depth::live::{LiveMultiview, LIVE_FOOT_RANGE_M};
use navone_mapper::depth::multiview::{integrate_multiview, MultiviewStats};
use navone_mapper::depth::planesweep::PlaneSweep;
use navone_mapper::depth::DepthSource;
use navone_mapper::ply::read_ply;
use navone_mapper::sequence::integrate_sequence;
use navone_mapper::{output, LabelSet, Mapper, MapperConfig, Snapshot};
use navone_rgbd::{Association, Sequence};
use navone_runtime::progress::ProgressBar;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct BuildArgs {
    /// TUM RGB-D layout folder (rgb.txt, depth.txt, groundtruth.txt, camera.ron, sem/).
    #[arg(long, required_unless_present = "ply", conflicts_with = "ply")]
    pub seq: Option<PathBuf>,
    /// A coloured point cloud from any SLAM system instead of posed frames.
    #[arg(long)]
    pub ply: Option<PathBuf>,
    /// Scene folder to write (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Mapper settings (RON); the defaults otherwise.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Depth from the frames' depth images, or from the posed RGB images alone.
    #[arg(long, value_enum, default_value = "sensor")]
    pub depth: DepthSource,
    /// With `--depth live`: plane-sweep stereo on key frames (`--stereo false`: the floor
    /// and the feet of what stands on it only, as `serve --stereo false`).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub stereo: bool,
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Command-line settings that override the config file.
#[derive(clap::Args, Clone, Default)]
pub struct Overrides {
    /// Voxel size, m.
    #[arg(long)]
    pub resolution: Option<f64>,
    /// Output cell size, m.
    #[arg(long)]
    pub output_resolution: Option<f64>,
    /// What the frames' label images hold.
    #[arg(long, value_enum)]
    pub labels: Option<LabelSet>,
    /// World point `X,Z` the grids are aligned to.
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub anchor: Option<(f64, f64)>,
    /// Drop depth images without a matching RGB image or pose instead of refusing.
    #[arg(long)]
    pub skip_unmatched: bool,
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("{s:?}: expected X,Z"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("{v:?} is not a number"))
    };
    Ok((num(a)?, num(b)?))
}

impl Overrides {
    pub fn config(&self, file: Option<&Path>) -> Result<MapperConfig> {
        let mut cfg = match file {
            Some(p) => MapperConfig::load(p)?,
            None => MapperConfig::default(),
        };
        if let Some(v) = self.resolution {
            cfg.voxel_m = v;
        }
        if let Some(v) = self.output_resolution {
            cfg.output_m = v;
        }
        if let Some(l) = self.labels {
            cfg.labels = l;
        }
        if let Some(a) = self.anchor {
            cfg.grid_anchor = a;
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

/// What a build fused.
pub struct Built {
    pub snapshot: Snapshot,
    /// With `multiview` depth: what the stereo pass did.
    pub multiview: Option<MultiviewStats>,
    pub frames: usize,
    pub points: usize,
    pub voxels: usize,
    pub seconds: f64,
}

/// Fuses a sequence folder with depth from `depth` (with `Live`, stereo on key frames if
/// `stereo`).
pub fn build_sequence(
    dir: &Path,
    cfg: MapperConfig,
    skip_unmatched: bool,
    bar: bool,
    (depth, stereo_on): (DepthSource, bool),
) -> Result<Built> {
    let seq = Sequence::open(
        dir,
        Association {
            skip_unmatched,
            ..Default::default()
        },
    )?;
    let stereo = cfg.stereo.clone();
    let mut cfg = cfg;
    if depth != DepthSource::Sensor {
        cfg.min_voxel_points = cfg.min_voxel_points.max(stereo.min_voxel_points);
    }
    if depth == DepthSource::Live {
        cfg.min_points_unseen_floor = stereo.live_min_points_unseen_floor;
    }
    let mut mapper = Mapper::new(cfg)?;
    let pb = if bar {
        navone_runtime::progress::bar(seq.frames.len() as u64, "frames")
    } else {
        ProgressBar::hidden()
    };
    let started = Instant::now();
    let (points, multiview) = match depth {
        DepthSource::Sensor => {
            pb.set_message("frames");
            let n = integrate_sequence(&mut mapper, &seq, |n| pb.set_position(n as u64))?;
            (n, None)
        }
        DepthSource::Multiview => {
            pb.set_message("key frames, then the floor");
            let mut sweep = PlaneSweep::new(stereo.clone());
            let stats =
                integrate_multiview(&mut mapper, &seq, &mut sweep, &stereo, |done, total| {
                    pb.set_length(total as u64);
                    pb.set_position(done as u64);
                })?;
            (stats.stereo_pixels + stats.floor_pixels, Some(stats))
        }
        DepthSource::Live => {
            pb.set_message("frames, as the live mapper");
            let mut live =
                LiveMultiview::with_plane_sweep(stereo, 0.0, LIVE_FOOT_RANGE_M, stereo_on);
            for i in 0..seq.frames.len() {
                live.integrate(&mut mapper, seq.load(i)?, &seq.camera)?;
                pb.set_position(i as u64 + 1);
            }
            let median_abs_error_m = live.median_abs_error_m();
            let s = live.stats();
            let stats = MultiviewStats {
                median_abs_error_m,
                key_frames: s.key_frames as usize,
                key_frames_without_neighbours: (s.key_frames - s.stereo_key_frames) as usize,
                stereo_pixels: s.stereo_pixels as usize,
                floor_pixels: s.floor_pixels as usize,
                estimate_seconds: s.estimate_seconds,
                ..Default::default()
            };
            (stats.stereo_pixels + stats.floor_pixels, Some(stats))
        }
    };
    pb.finish_and_clear();
    let snapshot = mapper
        .snapshot()
        .with_context(|| format!("mapping {}", dir.display()))?;
    Ok(Built {
        snapshot,
        multiview,
        frames: seq.frames.len(),
        points,
        voxels: mapper.voxels().len(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn build_ply(path: &Path, cfg: MapperConfig) -> Result<Built> {
    let started = Instant::now();
    let cloud = read_ply(path)?;
    let mut mapper = Mapper::new(cfg)?;
    mapper.integrate_points(cloud.iter().map(|p| (p.p, p.rgb, p.label)));
    let snapshot = mapper
        .snapshot()
        .with_context(|| format!("mapping {}", path.display()))?;
    Ok(Built {
        snapshot,
        multiview: None,
        frames: 0,
        points: cloud.len(),
        voxels: mapper.voxels().len(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

pub fn run(a: BuildArgs) -> Result<()> {
    let cfg = a.overrides.config(a.config.as_deref())?;
    let built = match (&a.seq, &a.ply) {
        (Some(seq), _) => build_sequence(
            seq,
            cfg,
            a.overrides.skip_unmatched,
            true,
            (a.depth, a.stereo),
        )?,
        (None, Some(ply)) => build_ply(ply, cfg)?,
        (None, None) => anyhow::bail!("give --seq or --ply"),
    };
    output::write_scene(&built.snapshot.map, &a.out)?;
    if let Some(mv) = &built.multiview {
        println!(
            "multiview: {} key frames ({} without a neighbour), {} stereo pixels ({:.1} s, {:.2} \
             key frames/s), {} floor pixels by inverse perspective mapping{}",
            mv.key_frames,
            mv.key_frames_without_neighbours,
            mv.stereo_pixels,
            mv.estimate_seconds,
            (mv.key_frames - mv.key_frames_without_neighbours) as f64
                / mv.estimate_seconds.max(1e-9),
            mv.floor_pixels,
            mv.median_abs_error_m
                .map(|e| format!("; median |error| against the recorded depth {e:.3} m"))
                .unwrap_or_default()
        );
    }
    let m = &built.snapshot.map;
    println!(
        "{} frames, {} points, {} voxels in {:.1} s ({:.1} frames/s); floor tilt {:.2}° ({} inliers); \
         map {}×{} at {} m -> {}",
        built.frames,
        built.points,
        built.voxels,
        built.seconds,
        built.frames as f64 / built.seconds.max(1e-9),
        built.snapshot.floor.plane.tilt_deg(),
        built.snapshot.floor.inliers,
        m.width(),
        m.height(),
        m.meta.meters_per_pixel,
        a.out.display()
    );
    Ok(())
}
