//! The `multiview` depth source over a whole sequence: key frames are chosen by how far the
//! camera moved or turned, each gets the neighbours with the widest baselines within the
//! configured range and a similar viewing direction, and its depth comes from a
//! [`DepthEstimator`] (plane-sweep stereo by default) on its non-floor pixels. The key frames
//! are fused (floor pixels included, so that the floor plane can be fitted on them), and
//! then every frame's floor pixels are added by intersecting their rays with that plane
//! (inverse perspective mapping). Images are processed at `scale` of their size; the recorded depth, when the
//! sequence has it, is used only to report the estimate's error.

use super::{DepthEstimator, DepthView};
use crate::config::StereoConfig;
use crate::floor::Plane;
use crate::mapper::{Mapper, MapperError};
use crate::sequence::SequenceError;
use image::imageops::{resize, FilterType};
use image::RgbImage;
use nalgebra::Vector3;
use navone_rgbd::{FrameView, Intrinsics, RgbdFrame, Sequence};
use navone_runtime::{Pose, FLOOR};
use std::collections::BTreeMap;

/// What the multiview pass did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MultiviewStats {
    pub key_frames: usize,
    /// Key frames without a usable neighbour (pure rotation, too short a baseline).
    pub key_frames_without_neighbours: usize,
    /// Pixels given a depth by the estimator.
    pub stereo_pixels: usize,
    /// Floor pixels added by inverse perspective mapping.
    pub floor_pixels: usize,
    /// Pixel × hypothesis × neighbour evaluations (plane sweep).
    pub evaluations: u64,
    /// Median |estimate − recorded depth| over the estimator's pixels, when depth was
    /// recorded.
    pub median_abs_error_m: Option<f64>,
    /// Seconds spent estimating depth.
    pub estimate_seconds: f64,
}

/// A frame reduced to the processing resolution, with its grey levels; `frame.depth` is the
/// recorded depth, used only for the error report.
pub struct ScaledFrame {
    camera: Intrinsics,
    frame: RgbdFrame,
    gray: Vec<f32>,
}

impl ScaledFrame {
    pub fn depth_view(&self) -> DepthView<'_> {
        DepthView {
            camera: &self.camera,
            pose: &self.frame.pose,
            gray: &self.gray,
        }
    }

    /// Fuses this frame with `depth` in place of the recorded one.
    pub fn integrate(&self, mapper: &mut Mapper, depth: &[f32]) -> Result<usize, MapperError> {
        mapper.integrate(&FrameView {
            depth,
            ..self.frame.view(&self.camera)
        })
    }
}

/// Grey levels (0–255) of an RGB image, row-major.
fn gray(rgb: &RgbImage) -> Vec<f32> {
    rgb.pixels()
        .map(|p| 0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32)
        .collect()
}

/// The intrinsics of images resized by `s`.
fn scaled(cam: &Intrinsics, s: f64) -> Intrinsics {
    let w = ((cam.width as f64 * s).round() as u32).max(1);
    let h = ((cam.height as f64 * s).round() as u32).max(1);
    let (sx, sy) = (w as f64 / cam.width as f64, h as f64 / cam.height as f64);
    Intrinsics {
        width: w,
        height: h,
        fx: cam.fx * sx,
        fy: cam.fy * sy,
        cx: (cam.cx + 0.5) * sx - 0.5,
        cy: (cam.cy + 0.5) * sy - 0.5,
        depth_scale: cam.depth_scale,
    }
}

/// Frame `i` of `seq` resized by `scale`.
pub fn load_scaled(seq: &Sequence, i: usize, scale: f64) -> Result<ScaledFrame, SequenceError> {
    Ok(ScaledFrame::new(seq.load(i)?, &seq.camera, scale))
}

impl ScaledFrame {
    /// `f`, taken by `camera`, resized by `scale`.
    pub fn new(f: RgbdFrame, camera: &Intrinsics, scale: f64) -> Self {
        let full = camera;
        let camera = scaled(full, scale);
        let (w, h) = (camera.width, camera.height);
        let rgb = if (w, h) == (f.rgb.width(), f.rgb.height()) {
            f.rgb
        } else {
            resize(&f.rgb, w, h, FilterType::Triangle)
        };
        let gray = gray(&rgb);
        let labels = f.labels.map(|l| match (w, h) == (l.width(), l.height()) {
            true => l,
            false => resize(&l, w, h, FilterType::Nearest),
        });
        // Nearest sampling by hand: `resize` clamps floating-point pixels to [0, 1].
        let (fw, fh) = (full.width as usize, full.height as usize);
        let depth = (0..(w * h) as usize)
            .map(|i| {
                let (u, v) = (i % w as usize, i / w as usize);
                let x = ((u as f64 + 0.5) * fw as f64 / w as f64) as usize;
                let y = ((v as f64 + 0.5) * fh as f64 / h as f64) as usize;
                f.depth
                    .get(y.min(fh - 1) * fw + x.min(fw - 1))
                    .copied()
                    .unwrap_or(0.0)
            })
            .collect();
        ScaledFrame {
            camera,
            frame: RgbdFrame {
                t: f.t,
                rgb,
                depth,
                labels,
                pose: f.pose,
            },
            gray,
        }
    }

    pub fn camera(&self) -> &Intrinsics {
        &self.camera
    }

    pub fn frame(&self) -> &RgbdFrame {
        &self.frame
    }

    /// The z-depth at which pixel `(u, v)`'s ray meets `plane` (within `max_depth`), if it
    /// meets it in front of the camera.
    pub fn floor_hit(&self, plane: &Plane, u: f64, v: f64, max_depth: f64) -> Option<f64> {
        let rot = self.frame.pose.rotation.to_rotation_matrix();
        let o = self.frame.pose.position;
        // Ray o + t·d (t = z-depth) meets the plane where height(o) + t·n·d = 0.
        let d = rot * self.camera.ray(u, v);
        let nd = plane.normal.dot(&d);
        let t = -plane.height(&o) / nd;
        (nd < 0.0 && t > 0.0 && t <= max_depth).then_some(t)
    }

    /// The floor pixels' depth by inverse perspective mapping onto `plane` into `out` (0
    /// elsewhere, and everywhere without labels); how many got one.
    pub fn floor_depth(&self, plane: &Plane, max_depth: f64, out: &mut Vec<f32>) -> usize {
        out.clear();
        out.resize(self.gray.len(), 0.0);
        let Some(labels) = &self.frame.labels else {
            return 0;
        };
        let mut n = 0;
        for ((u, v, l), d) in labels.enumerate_pixels().zip(out.iter_mut()) {
            if l.0[0] == FLOOR {
                if let Some(t) = self.floor_hit(plane, u as f64, v as f64, max_depth) {
                    *d = t as f32;
                    n += 1;
                }
            }
        }
        n
    }
}

fn axis(p: &Pose) -> Vector3<f64> {
    p.rotation * Vector3::z()
}

/// Key frames (by motion since the previous key frame) and, for each, its neighbours.
pub fn key_frames(seq: &Sequence, cfg: &StereoConfig) -> Vec<(usize, Vec<usize>)> {
    let poses: Vec<&Pose> = seq.frames.iter().map(|f| &f.pose).collect();
    let mut keys = Vec::new();
    let mut last: Option<usize> = None;
    for i in 0..poses.len() {
        if !is_key_frame(poses[i], last.map(|l| poses[l]), cfg) {
            continue;
        }
        last = Some(i);
        let lo = i.saturating_sub(cfg.search_frames);
        let hi = (i + cfg.search_frames).min(poses.len() - 1);
        let cands = (lo..=hi).filter(|&j| j != i).map(|j| (j, poses[j]));
        keys.push((i, neighbours(poses[i], cands, cfg)));
    }
    keys
}

/// Whether a camera at `pose` has moved or turned far enough from the last key frame's
/// `last` to be a key frame itself.
pub fn is_key_frame(pose: &Pose, last: Option<&Pose>, cfg: &StereoConfig) -> bool {
    last.is_none_or(|l| {
        (pose.position - l.position).norm() >= cfg.key_baseline_m
            || axis(pose).angle(&axis(l)).to_degrees() >= cfg.key_angle_deg
    })
}

/// The neighbours of a key frame at `key` among `cands` (index, pose): those with the
/// widest baselines in the configured range and a similar viewing direction, each from a
/// place of its own; none unless there are `cfg.neighbours` of them.
pub fn neighbours<'a>(
    key: &Pose,
    cands: impl Iterator<Item = (usize, &'a Pose)>,
    cfg: &StereoConfig,
) -> Vec<usize> {
    let mut cands: Vec<(f64, usize, &Pose)> = cands
        .filter_map(|(j, p)| {
            let b = (p.position - key.position).norm();
            let angle = axis(p).angle(&axis(key)).to_degrees();
            (b >= cfg.min_baseline_m && b <= cfg.max_baseline_m && angle <= cfg.max_angle_deg)
                .then_some((b, j, p))
        })
        .collect();
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    // Widest baselines first, each from a place of its own (two views from one spot
    // would agree on the same mistake).
    let mut chosen: Vec<(usize, &Pose)> = Vec::new();
    for (_, j, p) in cands {
        let apart = chosen
            .iter()
            .all(|(_, q)| (q.position - p.position).norm() >= 0.5 * cfg.min_baseline_m);
        if apart && chosen.len() < cfg.neighbours {
            chosen.push((j, p));
        }
    }
    // With fewer neighbours than configured there is no cross-check: no stereo.
    match chosen.len() == cfg.neighbours {
        true => chosen.into_iter().map(|(j, _)| j).collect(),
        false => Vec::new(),
    }
}

/// Fuses `seq` into `mapper` with depth from `estimator`; `progress(done, total)` after each
/// step (key frames, then the floor pass over all frames).
pub fn integrate_multiview(
    mapper: &mut Mapper,
    seq: &Sequence,
    estimator: &mut dyn DepthEstimator,
    cfg: &StereoConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<MultiviewStats, SequenceError> {
    let keys = key_frames(seq, cfg);
    let total = keys.len() + seq.frames.len();
    let mut stats = MultiviewStats {
        key_frames: keys.len(),
        ..Default::default()
    };
    let mut cache: BTreeMap<usize, ScaledFrame> = BTreeMap::new();
    let mut errors: Vec<f32> = Vec::new();
    let mut out = Vec::new();
    for (done, (i, nbs)) in keys.iter().enumerate() {
        if nbs.is_empty() {
            stats.key_frames_without_neighbours += 1;
            progress(done + 1, total);
            continue;
        }
        // Frames behind the search window are not needed again.
        let keep_from = i.saturating_sub(cfg.search_frames);
        cache.retain(|&k, _| k >= keep_from);
        for &j in std::iter::once(i).chain(nbs) {
            if let std::collections::btree_map::Entry::Vacant(e) = cache.entry(j) {
                e.insert(load_scaled(seq, j, cfg.scale)?);
            }
        }
        let key = &cache[i];
        let views: Vec<DepthView> = nbs.iter().map(|j| cache[j].depth_view()).collect();
        out.resize(key.gray.len(), 0.0);
        let started = std::time::Instant::now();
        estimator.estimate(&key.depth_view(), &views, &mut out);
        stats.estimate_seconds += started.elapsed().as_secs_f64();
        stats.evaluations += estimator.last_evaluations();
        for (&d, &truth) in out.iter().zip(&key.frame.depth) {
            if d > 0.0 {
                stats.stereo_pixels += 1;
                if truth > 0.0 {
                    errors.push((d - truth).abs());
                }
            }
        }
        key.integrate(mapper, &out)?;
        progress(done + 1, total);
    }
    drop(cache);
    if !errors.is_empty() {
        let mid = errors.len() / 2;
        errors.select_nth_unstable_by(mid, f32::total_cmp);
        stats.median_abs_error_m = Some(errors[mid] as f64);
    }
    // The floor plane from the key frames' points, then every frame's floor pixels.
    let plane = match mapper.floor_from_floor_labels() {
        Ok(f) => f.plane,
        // Without floor labels: the plane of all the points.
        Err(_) => mapper.floor()?.plane,
    };
    for i in 0..seq.frames.len() {
        let f = load_scaled(seq, i, cfg.scale)?;
        if f.frame.labels.is_some() {
            stats.floor_pixels += f.floor_depth(&plane, cfg.max_depth_m, &mut out);
            f.integrate(mapper, &out)?;
        }
        progress(keys.len() + i + 1, total);
    }
    Ok(stats)
}
