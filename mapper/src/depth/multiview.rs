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
use crate::mapper::Mapper;
use crate::sequence::SequenceError;
use image::imageops::{resize, FilterType};
use image::RgbImage;
use nalgebra::Vector3;
use navone_runtime::rgbd::{FrameView, Intrinsics, RgbdFrame, Sequence};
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
    fn integrate(&self, mapper: &mut Mapper, depth: &[f32]) -> Result<usize, SequenceError> {
        Ok(mapper.integrate(&FrameView {
            depth,
            ..self.frame.view(&self.camera)
        })?)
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
    let f = seq.load(i)?;
    let camera = scaled(&seq.camera, scale);
    let (w, h) = (camera.width, camera.height);
    let rgb = if (w, h) == (f.rgb.width(), f.rgb.height()) {
        f.rgb
    } else {
        resize(&f.rgb, w, h, FilterType::Triangle)
    };
    let gray = gray(&rgb);
    let labels = f.labels.map(|l| resize(&l, w, h, FilterType::Nearest));
    // Nearest sampling by hand: `resize` clamps floating-point pixels to [0, 1].
    let (fw, fh) = (seq.camera.width as usize, seq.camera.height as usize);
    let depth = (0..(w * h) as usize)
        .map(|i| {
            let (u, v) = (i % w as usize, i / w as usize);
            let x = ((u as f64 + 0.5) * fw as f64 / w as f64) as usize;
            let y = ((v as f64 + 0.5) * fh as f64 / h as f64) as usize;
            f.depth[y.min(fh - 1) * fw + x.min(fw - 1)]
        })
        .collect();
    Ok(ScaledFrame {
        camera,
        frame: RgbdFrame {
            t: f.t,
            rgb,
            depth,
            labels,
            pose: f.pose,
        },
        gray,
    })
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
        let is_key = last.is_none_or(|l| {
            (poses[i].position - poses[l].position).norm() >= cfg.key_baseline_m
                || axis(poses[i]).angle(&axis(poses[l])).to_degrees() >= cfg.key_angle_deg
        });
        if !is_key {
            continue;
        }
        last = Some(i);
        let lo = i.saturating_sub(cfg.search_frames);
        let hi = (i + cfg.search_frames).min(poses.len() - 1);
        let mut cands: Vec<(f64, usize)> = (lo..=hi)
            .filter(|&j| j != i)
            .filter_map(|j| {
                let b = (poses[j].position - poses[i].position).norm();
                let angle = axis(poses[j]).angle(&axis(poses[i])).to_degrees();
                (b >= cfg.min_baseline_m && b <= cfg.max_baseline_m && angle <= cfg.max_angle_deg)
                    .then_some((b, j))
            })
            .collect();
        cands.sort_by(|a, b| b.0.total_cmp(&a.0));
        // Widest baselines first, each from a place of its own (two views from one spot
        // would agree on the same mistake).
        let mut nbs: Vec<usize> = Vec::new();
        for (_, j) in cands {
            let apart = nbs.iter().all(|&k| {
                (poses[k].position - poses[j].position).norm() >= 0.5 * cfg.min_baseline_m
            });
            if apart && nbs.len() < cfg.neighbours {
                nbs.push(j);
            }
        }
        // With fewer neighbours than configured there is no cross-check: no stereo.
        keys.push((
            i,
            if nbs.len() == cfg.neighbours {
                nbs
            } else {
                Vec::new()
            },
        ));
    }
    keys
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
        let Some(labels) = &f.frame.labels else {
            progress(keys.len() + i + 1, total);
            continue;
        };
        let cam = f.camera;
        let rot = f.frame.pose.rotation.to_rotation_matrix();
        let o = f.frame.pose.position;
        let h0 = plane.height(&o);
        out.clear();
        out.extend(labels.enumerate_pixels().map(|(u, v, l)| {
            if l.0[0] != FLOOR {
                return 0.0;
            }
            // Ray o + t·d (t = z-depth) meets the plane where height(o) + t·n·d = 0.
            let d = rot * cam.ray(u as f64, v as f64);
            let nd = plane.normal.dot(&d);
            let t = -h0 / nd;
            if nd < 0.0 && t > 0.0 && t <= cfg.max_depth_m {
                t as f32
            } else {
                0.0
            }
        }));
        stats.floor_pixels += out.iter().filter(|&&d| d > 0.0).count();
        f.integrate(mapper, &out)?;
        progress(keys.len() + i + 1, total);
    }
    Ok(stats)
}
