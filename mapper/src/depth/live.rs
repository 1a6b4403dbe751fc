//! The `multiview` depth source live, frame by frame as a camera sends them (the mapper
//! node's `--depth multiview`): from posed RGB and its labels alone, the recorded depth
//! ignored. Every frame adds
//! - its floor pixels, by intersecting their rays with the floor plane (inverse perspective
//!   mapping). A ground robot knows that plane before it has seen anything: its odometry
//!   frame lies on the floor (`floor_y`), so a robot turning on the spot, with no baseline
//!   for stereo, maps the floor it sees at once;
//! - the feet of what stands on the floor: in each image column the lowest pixel where the
//!   floor ends below something else (a wall, a sofa) marks, at the point where its ray
//!   meets the floor, the map cell of that thing as an obstacle of its label. Walls so bound
//!   the floor they enclose, from a single frame;
//! - on a key frame (moved or turned far enough), plane-sweep depth for its non-floor pixels
//!   from the frames just before it ([`neighbours`]), as offline.

use super::multiview::{is_key_frame, neighbours, ScaledFrame};
use super::planesweep::PlaneSweep;
use super::{DepthEstimator, DepthView};
use crate::config::StereoConfig;
use crate::floor::Plane;
use crate::mapper::{floor_i64, Mapper, MapperError};
use nalgebra::Vector3;
use navone_rgbd::Intrinsics;
use navone_rgbd::RgbdFrame;
use navone_runtime::{Pose, FLOOR};
use serde::Serialize;
use std::collections::VecDeque;

/// How far out obstacles' feet are marked by default, m (`serve --foot-range`).
pub const LIVE_FOOT_RANGE_M: f64 = 5.0;

/// Most rows the floor's far edge may step between neighbouring image columns for a foot
/// to count (a contact line up to 45° in the image). On the two houses of the README's
/// `evaluate --depth live` (before the frame count below) 1 gave free IoU 0.949, 2 0.932;
/// more lets the side edges of furniture through.
const CONTACT_LINE_STEP: u32 = 1;

/// A foot whose contact line in the image lies within this (sine of an angle) of the
/// image of a vertical line there is taken for the side edge of something, not its foot.
const VERTICAL_EDGE_SIN: f64 = 0.2;

/// Frames that must see a foot in a cell before it is marked. A foot seen past the side
/// edge of something moves as the camera does; a real one stays. On the same houses 1
/// frame gave free IoU 0.949, 2 0.962, 3 0.964, 5 0.963.
const FOOT_FRAMES: u16 = 3;

/// The stereo error's histogram: bins of 0.1 mm out to 1 m.
const ERROR_BIN_M: f64 = 1e-4;
const ERROR_BINS: usize = 10_001;

/// Height at which an obstacle's foot is marked, m above the floor (inside the projected
/// band, above the floor tolerance).
const FOOT_MARK_M: f64 = 0.1;

/// What the live multiview mapper has done so far.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LiveStats {
    pub frames: u64,
    pub key_frames: u64,
    /// Key frames with enough neighbours for stereo.
    pub stereo_key_frames: u64,
    pub stereo_pixels: u64,
    pub floor_pixels: u64,
    /// Obstacle cells marked from the floor's edge (one per image column and frame).
    pub obstacle_feet: u64,
    pub estimate_seconds: f64,
}

/// The live multiview mapper's state between frames.
pub struct LiveMultiview {
    cfg: StereoConfig,
    floor: Plane,
    /// Largest distance at which an obstacle's foot is marked, m.
    foot_range_m: f64,
    /// Stereo on key frames, if any.
    estimator: Option<Box<dyn DepthEstimator + Send>>,
    /// The last `search_frames` frames, oldest first: the key frames' neighbours.
    recent: VecDeque<ScaledFrame>,
    last_key: Option<Pose>,
    depth: Vec<f32>,
    stereo: Vec<f32>,
    feet: Vec<([f64; 3], [u8; 3], u8)>,
    /// Per image column, the row of the floor's far edge.
    rows: Vec<Option<u32>>,
    /// Per map cell, the frames that saw a foot in it.
    marks: std::collections::HashMap<(i64, i64), u16>,
    /// |stereo − recorded depth| per stereo pixel, where the frame has depth, in bins of
    /// [`ERROR_BIN_M`] (the last one for all beyond): a node that runs for hours keeps a
    /// fixed amount of it.
    errors: Vec<u64>,
    stats: LiveStats,
}

impl LiveMultiview {
    /// Floor at world height `floor_y`; feet are marked out to `foot_range_m`.
    pub fn new(
        cfg: StereoConfig,
        floor_y: f64,
        foot_range_m: f64,
        estimator: Option<Box<dyn DepthEstimator + Send>>,
    ) -> Self {
        Self {
            floor: Plane {
                normal: Vector3::y(),
                d: -floor_y,
            },
            foot_range_m,
            estimator,
            recent: VecDeque::with_capacity(cfg.search_frames + 1),
            cfg,
            last_key: None,
            depth: Vec::new(),
            stereo: Vec::new(),
            feet: Vec::new(),
            rows: Vec::new(),
            marks: Default::default(),
            errors: vec![0; ERROR_BINS],
            stats: LiveStats::default(),
        }
    }

    /// As [`Self::new`], with plane-sweep stereo on key frames if `stereo`.
    pub fn with_plane_sweep(
        cfg: StereoConfig,
        floor_y: f64,
        foot_range_m: f64,
        stereo: bool,
    ) -> Self {
        let sweep: Option<Box<dyn DepthEstimator + Send>> =
            stereo.then(|| Box::new(PlaneSweep::new(cfg.clone())) as _);
        Self::new(cfg, floor_y, foot_range_m, sweep)
    }

    pub fn stats(&self) -> &LiveStats {
        &self.stats
    }

    /// The median |stereo − recorded depth| so far, where the frames had depth (the
    /// simulator's do), m.
    pub fn median_abs_error_m(&self) -> Option<f64> {
        let n: u64 = self.errors.iter().sum();
        let mut below = 0;
        let bin = self.errors.iter().position(|&c| {
            below += c;
            n > 0 && 2 * below > n
        })?;
        Some((bin as f64 + 0.5) * ERROR_BIN_M)
    }

    /// Fuses `frame`, taken by `camera` (with labels), into `mapper`.
    pub fn integrate(
        &mut self,
        mapper: &mut Mapper,
        frame: RgbdFrame,
        camera: &Intrinsics,
    ) -> Result<(), MapperError> {
        if frame.labels.is_none() {
            return Err(MapperError::Frame {
                t: frame.t,
                problem: "multiview depth needs the frame's labels (floor or not)".into(),
            });
        }
        let f = ScaledFrame::new(frame, camera, self.cfg.scale);
        let max_depth = self.cfg.max_depth_m;
        self.stats.floor_pixels += f.floor_depth(&self.floor, max_depth, &mut self.depth) as u64;
        if is_key_frame(&f.frame().pose, self.last_key.as_ref(), &self.cfg) {
            self.last_key = Some(f.frame().pose);
            self.stats.key_frames += 1;
            self.stereo_on_key(&f);
        }
        f.integrate(mapper, &self.depth)?;
        self.mark_feet(&f, mapper);
        mapper.integrate_points(self.feet.iter().copied());
        self.stats.frames += 1;
        if self.recent.len() == self.cfg.search_frames.max(1) {
            self.recent.pop_front();
        }
        self.recent.push_back(f);
        Ok(())
    }

    /// Plane-sweep depth for the key frame's non-floor pixels, from the recent frames.
    fn stereo_on_key(&mut self, key: &ScaledFrame) {
        let Some(estimator) = self.estimator.as_mut() else {
            return;
        };
        let pose = &key.frame().pose;
        let nbs = neighbours(
            pose,
            self.recent
                .iter()
                .enumerate()
                .map(|(j, f)| (j, &f.frame().pose)),
            &self.cfg,
        );
        if nbs.is_empty() {
            return;
        }
        self.stats.stereo_key_frames += 1;
        let views: Vec<DepthView> = nbs.iter().map(|&j| self.recent[j].depth_view()).collect();
        self.stereo.clear();
        self.stereo.resize(self.depth.len(), 0.0);
        let started = std::time::Instant::now();
        estimator.estimate(&key.depth_view(), &views, &mut self.stereo);
        self.stats.estimate_seconds += started.elapsed().as_secs_f64();
        let labels = key.frame().labels.as_ref().expect("checked on entry");
        let recorded = &key.frame().depth;
        for (((d, &s), l), &truth) in self
            .depth
            .iter_mut()
            .zip(&self.stereo)
            .zip(labels.as_raw())
            .zip(recorded)
        {
            if s > 0.0 && *l != FLOOR && s as f64 <= self.cfg.live_max_depth_m {
                *d = s;
                self.stats.stereo_pixels += 1;
                if truth > 0.0 {
                    let bin = ((s - truth).abs() as f64 / ERROR_BIN_M) as usize;
                    self.errors[bin.min(ERROR_BINS - 1)] += 1;
                }
            }
        }
    }

    /// The obstacle marks of `f` into `self.feet` (world points, colour, label). A foot is
    /// where the floor's far edge in an image column meets the floor, if that edge runs on
    /// smoothly into the neighbouring columns (see [`CONTACT_LINE_STEP`]); its mark goes
    /// half a cell on along the ray, into the cell the thing stands in, and that cell is
    /// marked once [`FOOT_FRAMES`] frames have seen a foot there: one voxel per column of
    /// the whole cell at [`FOOT_MARK_M`], so that the cell's label is the obstacle's however
    /// many floor columns it also holds.
    fn mark_feet(&mut self, f: &ScaledFrame, mapper: &Mapper) {
        let cfg = mapper.config();
        let (cell, voxel, (ax, az)) = (cfg.output_m, cfg.voxel_m, cfg.grid_anchor);
        let k = cfg.ratio() as i64;
        let labels = f.frame().labels.as_ref().expect("checked on entry");
        let (w, h) = labels.dimensions();
        let pose = &f.frame().pose;
        self.rows.clear();
        self.rows
            .extend((0..w).map(|u| foot_row(|v| labels.get_pixel(u, v).0[0] == FLOOR, h)));
        let mut cells: Vec<(i64, i64, [u8; 3], u8)> = Vec::new();
        for u in 2..w.saturating_sub(2) {
            let Some((p, v)) = self.foot(f, u) else {
                continue;
            };
            // Half a cell on along the ray: the thing fills at least half of that cell.
            let (dx, dz) = (p.x - pose.position.x, p.z - pose.position.z);
            let on = 0.5 * cell / dx.hypot(dz).max(1e-9);
            cells.push((
                floor_i64((p.x + on * dx - ax) / cell),
                floor_i64((p.z + on * dz - az) / cell),
                f.frame().rgb.get_pixel(u, v).0,
                labels.get_pixel(u, v).0[0],
            ));
        }
        cells.sort_unstable_by_key(|c| (c.0, c.1));
        cells.dedup_by_key(|c| (c.0, c.1));
        self.stats.obstacle_feet += cells.len() as u64;
        self.feet.clear();
        let y = self.floor_y() + FOOT_MARK_M;
        for (cx, cz, rgb, label) in cells {
            let seen = self.marks.entry((cx, cz)).or_insert(0);
            *seen = seen.saturating_add(1);
            if *seen < FOOT_FRAMES {
                continue;
            }
            for a in 0..k {
                for b in 0..k {
                    let x = ax + ((cx * k + a) as f64 + 0.5) * voxel;
                    let z = az + ((cz * k + b) as f64 + 0.5) * voxel;
                    self.feet.push(([x, y, z], rgb, label));
                }
            }
        }
    }

    /// The foot in image column `u` of `f` (world point, and the row of the thing's
    /// lowest pixel), if the floor's far edge there is a contact line: it runs on smoothly
    /// and not along the image of a vertical line (the side edge of something standing on
    /// the floor, whose floor below lies beside and behind it), within the foot range.
    fn foot(&self, f: &ScaledFrame, u: u32) -> Option<(Vector3<f64>, u32)> {
        let line = self.contact_line(u as usize)?;
        let v = self.rows[u as usize]?;
        let (uf, vf) = (u as f64, v as f64 + 0.5);
        let t = f.floor_hit(&self.floor, uf, vf, self.foot_range_m)?;
        let pose = &f.frame().pose;
        let p = pose.position + pose.rotation * (f.camera().ray(uf, vf) * t);
        let inverse = pose.rotation.inverse();
        let to_image = |q: Vector3<f64>| f.camera().project(&(inverse * (q - pose.position)));
        if let (Some(a), Some(b)) = (to_image(p), to_image(p + self.floor.normal * 0.1)) {
            let vertical = (b.0 - a.0, b.1 - a.1);
            let sin = (line.0 * vertical.1 - line.1 * vertical.0).abs()
                / (line.0.hypot(line.1) * vertical.0.hypot(vertical.1)).max(1e-12);
            if sin < VERTICAL_EDGE_SIN {
                return None;
            }
        }
        Some((p, v))
    }

    /// The direction in the image of the floor's far edge at column `u`, from the columns
    /// two either side, if it runs on smoothly there (no step over [`CONTACT_LINE_STEP`]
    /// rows between neighbours).
    fn contact_line(&self, u: usize) -> Option<(f64, f64)> {
        let rows = self.rows.get(u.checked_sub(2)?..=u + 2)?;
        let mut last: Option<u32> = None;
        for r in rows {
            let r = (*r)?;
            if last.is_some_and(|l| l.abs_diff(r) > CONTACT_LINE_STEP) {
                return None;
            }
            last = Some(r);
        }
        Some((4.0, rows[4]? as f64 - rows[0]? as f64))
    }

    /// The floor's world height.
    fn floor_y(&self) -> f64 {
        -self.floor.d
    }
}

/// The row of the lowest non-floor pixel with floor right below it, scanning a column of
/// `h` pixels from the bottom (`floor(v)` says whether row `v` is floor); `None` when the
/// column's bottom pixel is not floor (what stands there is nearer than the view reaches)
/// or the floor reaches the top.
fn foot_row(floor: impl Fn(u32) -> bool, h: u32) -> Option<u32> {
    if h == 0 || !floor(h - 1) {
        return None;
    }
    (0..h - 1).rev().find(|&v| !floor(v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MapperConfig;
    use crate::voxels::NO_LABEL;
    use image::{GrayImage, Luma, RgbImage};
    use nalgebra::UnitQuaternion;
    use navone_runtime::map::Occupancy;

    const WALL: u8 = 1;
    const HEIGHT: f64 = 1.25;

    #[test]
    fn the_foot_is_the_lowest_non_floor_pixel_above_floor() {
        let col = |s: &'static str| move |v: u32| s.as_bytes()[v as usize] == b'f';
        // Rows from the top: wall, wall, floor, chair, floor, floor.
        assert_eq!(foot_row(col("wwfcff"), 6), Some(3));
        assert_eq!(foot_row(col("wwwfff"), 6), Some(2));
        assert_eq!(foot_row(col("ffffff"), 6), None, "floor to the top");
        assert_eq!(foot_row(col("fffffw"), 6), None, "nearer than the view");
    }

    /// A 160×120 camera (90° across) 1.25 m above the floor at `(0, z0)`, pitched 45°
    /// down, facing -Z (the simulator's rig at yaw 0); `label(o, d)` labels the pixel whose
    /// ray is `o + t·d`.
    fn frame_at(
        z0: f64,
        label: impl Fn(&Vector3<f64>, &Vector3<f64>) -> u8,
    ) -> (RgbdFrame, Intrinsics) {
        let cam = Intrinsics::from_hfov(160, 120, 90.0);
        let rotation = UnitQuaternion::from_axis_angle(
            &Vector3::x_axis(),
            std::f64::consts::PI - 45f64.to_radians(),
        );
        let o = Vector3::new(0.0, HEIGHT, z0);
        let labels = GrayImage::from_fn(160, 120, |u, v| {
            Luma([label(&o, &(rotation * cam.ray(u as f64, v as f64)))])
        });
        let frame = RgbdFrame {
            t: 0.0,
            rgb: RgbImage::from_pixel(160, 120, image::Rgb([90, 90, 90])),
            depth: vec![0.0; 160 * 120],
            labels: Some(labels),
            pose: Pose {
                position: o,
                rotation,
            },
        };
        (frame, cam)
    }

    /// Where the ray `o + t·d` meets the floor, if it does.
    fn floor_t(o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        (d.y < 0.0).then(|| -o.y / d.y)
    }

    /// Before a wall across the floor at Z = -2, from just off the cell grid (so that no
    /// row of floor pixels lands on cell edges).
    fn frame_before_a_wall() -> (RgbdFrame, Intrinsics) {
        frame_at(0.0123, |o, d| match floor_t(o, d) {
            Some(t) if o.z + t * d.z > -2.0 => FLOOR,
            _ => WALL,
        })
    }

    fn live() -> LiveMultiview {
        let cfg = StereoConfig {
            scale: 1.0,
            ..Default::default()
        };
        LiveMultiview::with_plane_sweep(cfg, 0.0, 5.0, true)
    }

    #[test]
    fn one_view_without_baseline_maps_the_floor_up_to_the_wall_and_the_wall_itself() {
        let (frame, cam) = frame_before_a_wall();
        let mut mapper = Mapper::new(MapperConfig {
            min_voxel_points: 2,
            ..Default::default()
        })
        .unwrap();
        let mut live = live();
        // From one place (a robot standing still), until the feet count: no baseline, no
        // stereo.
        for _ in 0..=FOOT_FRAMES {
            live.integrate(&mut mapper, frame.clone(), &cam).unwrap();
        }
        let s = live.stats();
        assert_eq!(
            (s.key_frames, s.stereo_key_frames, s.stereo_pixels),
            (1, 0, 0)
        );
        assert!(s.obstacle_feet > 0 && s.floor_pixels > 0, "{s:?}");
        let map = mapper.snapshot().unwrap().map;
        let at = |x: f64, z: f64| {
            let p = map.transform().world_to_pixel(x, z);
            let label = map
                .occupancy_at(p)
                .map(|_| map.sem.get_pixel(p.col as u32, p.row as u32).0[0]);
            (map.occupancy_at(p), label.unwrap_or(NO_LABEL))
        };
        for i in -6..=6 {
            let x = 0.05 * i as f64 + 0.025;
            for z in [-0.6, -1.0, -1.5, -1.9] {
                assert_eq!(
                    at(x, z),
                    (Some(Occupancy::Free), FLOOR),
                    "floor at ({x}, {z})"
                );
            }
            // The wall's foot lies in the cell on one side of Z = -2 or the other.
            let wall = [-1.975, -2.025].map(|z| at(x, z));
            assert!(
                wall.contains(&(Some(Occupancy::Obstacle), WALL)),
                "no wall at x = {x} by Z = -2: {wall:?}"
            );
            let behind = map.transform().world_to_pixel(x, -2.3);
            assert!(!map.is_observed(behind), "behind the wall at x = {x}");
        }
    }

    /// The first hit of the ray `o + t·d` with the box `lo..hi`, if any (slabs).
    fn box_hit(o: &Vector3<f64>, d: &Vector3<f64>, lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1).then_some(t0)
    }

    #[test]
    fn the_side_edges_of_a_box_mark_nothing_behind_it() {
        // A chest 1 m high on open floor, off to the right, as the robot drives towards it:
        // with the camera pitched, the chest's vertical edges cross the image columns
        // steeply, and below them the columns see floor beside and behind the chest.
        let (lo, hi) = ([0.3, 0.0, -1.5], [1.0, 1.0, -1.0]);
        let chest =
            |o: &Vector3<f64>, d: &Vector3<f64>| match (box_hit(o, d, lo, hi), floor_t(o, d)) {
                (Some(b), f) if f.is_none_or(|f| b < f) => 13,
                (_, Some(_)) => FLOOR,
                _ => WALL,
            };
        let mut mapper = Mapper::new(MapperConfig {
            min_voxel_points: 2,
            ..Default::default()
        })
        .unwrap();
        let mut live = live();
        for k in 0..8 {
            let (frame, cam) = frame_at(0.6 - 0.05 * k as f64, chest);
            live.integrate(&mut mapper, frame, &cam).unwrap();
        }
        let map = mapper.snapshot().unwrap().map;
        let mut marked = 0;
        for r in 0..map.height() {
            for c in 0..map.width() {
                let p = navone_runtime::Pixel::new(r as i64, c as i64);
                if map.occupancy_at(p) != Some(Occupancy::Obstacle) {
                    continue;
                }
                let w = map.transform().pixel_center_to_world(p);
                let inside = (lo[0] - 0.05..hi[0] + 0.05).contains(&w.x)
                    && (lo[2] - 0.05..hi[2] + 0.05).contains(&w.y);
                assert!(
                    inside,
                    "an obstacle at ({:.3}, {:.3}), off the chest",
                    w.x, w.y
                );
                marked += 1;
            }
        }
        assert!(
            marked >= 10,
            "only {marked} cells of the chest's front marked"
        );
    }

    /// Stereo that puts every pixel at one depth.
    struct FlatDepth(f32);

    impl DepthEstimator for FlatDepth {
        fn estimate(&mut self, _: &DepthView, _: &[DepthView], out: &mut [f32]) {
            out.fill(self.0);
        }
    }

    #[test]
    fn stereo_depths_beyond_the_live_range_are_dropped() {
        let cfg = StereoConfig::default();
        let stereo_pixels = |depth: f64| {
            let mut mapper = Mapper::new(MapperConfig::default()).unwrap();
            let mut live = LiveMultiview::new(
                cfg.clone(),
                0.0,
                5.0,
                Some(Box::new(FlatDepth(depth as f32))),
            );
            // Key frames at 0 and -0.5 m: the second has two neighbours, 0.5 and 0.3 m back.
            for z0 in [0.0, -0.2, -0.5] {
                let (frame, cam) = frame_at(z0, |o, d| match floor_t(o, d) {
                    Some(t) if o.z + t * d.z > -2.0 => FLOOR,
                    _ => WALL,
                });
                live.integrate(&mut mapper, frame, &cam).unwrap();
            }
            assert_eq!(live.stats().stereo_key_frames, 1);
            live.stats().stereo_pixels
        };
        let range = cfg.live_max_depth_m;
        assert!(stereo_pixels(range - 0.1) > 0, "within the range");
        assert_eq!(stereo_pixels(range + 0.1), 0, "beyond the range");
    }

    #[test]
    fn a_frame_without_labels_is_refused_naming_them() {
        let (mut frame, cam) = frame_before_a_wall();
        frame.labels = None;
        let mut mapper = Mapper::new(MapperConfig::default()).unwrap();
        let e = live()
            .integrate(&mut mapper, frame, &cam)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs the frame's labels"), "{e}");
        assert_eq!(mapper.frames(), 0);
    }
}
