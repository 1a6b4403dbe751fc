//! The incremental mapper: `integrate` back-projects a posed frame (depth in metres, RGB,
//! optional labels) into the voxel grid, with range, validity and height filtering;
//! `snapshot` fits the floor, aligns it to Y = 0 and projects the three top-down layers.
//! The node calls both as frames arrive; `build` calls them over a whole sequence.

use crate::ade20k;
use crate::config::{ConfigError, LabelSet, MapperConfig};
use crate::floor::{fit_floor, FloorError, FloorFit};
use crate::project::project;
use crate::voxels::{VoxelGrid, NO_LABEL};
use nalgebra::Vector3;
use navone_rgbd::{FrameView, Intrinsics};
use navone_runtime::TopDownMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum MapperError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("frame at t = {t}: {problem}")]
    Frame { t: f64, problem: String },
    #[error("nothing integrated yet")]
    Empty,
    #[error(transparent)]
    Floor(#[from] FloorError),
    #[error("no observation falls in the floor-level band {0:?} m above the fitted floor")]
    NothingInBand((f64, f64)),
}

/// `v.floor() as i64` without the libm call that baseline x86-64 (no SSE4.1) makes for
/// `floor`: a truncation corrected for negative values.
#[inline]
pub fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    t - ((t as f64) > v) as i64
}

/// One observation of a voxel: its index, a colour and a label (or [`NO_LABEL`]).
pub type Observation = ([i64; 3], [u8; 3], u8);

/// A snapshot: the map (unobserved cells unknown) and the floor it was projected on.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub map: TopDownMap,
    pub floor: FloorFit,
}

pub struct Mapper {
    cfg: MapperConfig,
    grid: VoxelGrid,
    label_lut: [u8; 256],
    /// Camera centres, one per 5 cm moved (for the floor fit and footprint clearing).
    cameras: Vec<Vector3<f64>>,
    frames: usize,
    /// Reused per frame: the frame's voxel observations.
    batch: Vec<Observation>,
    /// Unit-depth rays of the last camera, per pixel.
    rays: Vec<[f32; 2]>,
    rays_for: Option<Intrinsics>,
}

impl Mapper {
    pub fn new(cfg: MapperConfig) -> Result<Self, MapperError> {
        cfg.validate()?;
        let label_lut = match cfg.labels {
            LabelSet::Mp3d => std::array::from_fn(|i| {
                if i < navone_runtime::NUM_CATEGORIES {
                    i as u8
                } else {
                    navone_runtime::VOID
                }
            }),
            LabelSet::Ade20k => ade20k::lookup(),
            LabelSet::None => [NO_LABEL; 256],
        };
        Ok(Self {
            cfg,
            grid: VoxelGrid::default(),
            label_lut,
            cameras: Vec::new(),
            frames: 0,
            batch: Vec::new(),
            rays: Vec::new(),
            rays_for: None,
        })
    }

    pub fn config(&self) -> &MapperConfig {
        &self.cfg
    }

    pub fn voxels(&self) -> &VoxelGrid {
        &self.grid
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Fuses one frame; returns how many depth readings passed the filters.
    pub fn integrate(&mut self, f: &FrameView) -> Result<usize, MapperError> {
        let n = self.observe(f)?.len();
        self.grid.add_batch(&self.batch);
        let c = f.pose.position;
        if self.cameras.last().is_none_or(|l| (l - c).norm() > 0.05) {
            self.cameras.push(c);
        }
        self.frames += 1;
        Ok(n)
    }

    /// Back-projects one frame into voxel observations (index, colour, label) without
    /// fusing them: the depth range, validity and height filters applied.
    pub fn observe(&mut self, f: &FrameView) -> Result<&[Observation], MapperError> {
        let cam = f.camera;
        let n = (cam.width * cam.height) as usize;
        let bad = |problem: String| MapperError::Frame { t: f.t, problem };
        if (f.rgb.width(), f.rgb.height()) != (cam.width, cam.height) || f.depth.len() != n {
            return Err(bad(format!(
                "RGB {}×{} / {} depth values for a {}×{} camera",
                f.rgb.width(),
                f.rgb.height(),
                f.depth.len(),
                cam.width,
                cam.height
            )));
        }
        if let Some(l) = f.labels {
            if (l.width(), l.height()) != (cam.width, cam.height) {
                return Err(bad(format!("labels are {}×{}", l.width(), l.height())));
            }
        }
        if self.rays_for != Some(*cam) {
            self.rays = (0..n)
                .map(|i| {
                    let r = cam.ray(
                        (i % cam.width as usize) as f64,
                        (i / cam.width as usize) as f64,
                    );
                    [r.x as f32, r.y as f32]
                })
                .collect();
            self.rays_for = Some(*cam);
        }
        let rot = f.pose.rotation.to_rotation_matrix();
        let m = rot.matrix().cast::<f32>();
        let m = glam::Mat3A::from_cols_slice(m.as_slice());
        let t = f.pose.position.cast::<f32>();
        let t = glam::Vec3A::new(t.x, t.y, t.z);
        let cfg = &self.cfg;
        let (lo, hi) = (cfg.min_depth_m as f32, cfg.max_depth_m as f32);
        let ceiling = t.y + cfg.max_above_camera_m as f32;
        let inv = 1.0 / cfg.voxel_m;
        let (ax, az) = cfg.grid_anchor;
        let rgb = f.rgb.as_raw();
        let labels = f.labels.map(|l| l.as_raw().as_slice());
        self.batch.clear();
        for (i, (&d, ray)) in f.depth.iter().zip(&self.rays).enumerate() {
            if !(d >= lo && d <= hi) {
                continue;
            }
            let pc = glam::Vec3A::new(ray[0] * d, ray[1] * d, d);
            let p = m * pc + t;
            if p.y > ceiling {
                continue;
            }
            let index = [
                floor_i64((p.x as f64 - ax) * inv),
                floor_i64(p.y as f64 * inv),
                floor_i64((p.z as f64 - az) * inv),
            ];
            let label = labels.map_or(NO_LABEL, |l| self.label_lut[l[i] as usize]);
            self.batch
                .push((index, [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]], label));
        }
        Ok(&self.batch)
    }

    /// Fuses points of a cloud from any source (world frame, colour, MP3D label or
    /// [`NO_LABEL`]), already filtered.
    pub fn integrate_points(&mut self, points: impl IntoIterator<Item = ([f64; 3], [u8; 3], u8)>) {
        let inv = 1.0 / self.cfg.voxel_m;
        let (ax, az) = self.cfg.grid_anchor;
        self.batch.clear();
        for (p, rgb, label) in points {
            let index = [
                floor_i64((p[0] - ax) * inv),
                floor_i64(p[1] * inv),
                floor_i64((p[2] - az) * inv),
            ];
            let label = if label == NO_LABEL {
                NO_LABEL
            } else {
                self.label_lut[label as usize]
            };
            self.batch.push((index, rgb, label));
        }
        self.grid.add_batch(&self.batch);
    }

    /// Fits the floor on a sample of voxel centres (raw frame).
    pub fn floor(&self) -> Result<FloorFit, MapperError> {
        self.fit_floor_on(None)
    }

    /// Fits the floor on the voxels labelled floor only (when labels are trusted more than
    /// the geometry, as with stereo depth).
    pub fn floor_from_floor_labels(&self) -> Result<FloorFit, MapperError> {
        self.fit_floor_on(Some(navone_runtime::FLOOR))
    }

    /// Fits the floor on the voxels with `label` (all voxels with `None`).
    fn fit_floor_on(&self, label: Option<u8>) -> Result<FloorFit, MapperError> {
        if self.grid.is_empty() {
            return Err(MapperError::Empty);
        }
        let cfg = &self.cfg;
        let v = cfg.voxel_m;
        let (ax, az) = cfg.grid_anchor;
        // A uniform sample of voxel centres (every k-th, from a seeded start).
        let keep = |vox: &crate::voxels::Voxel| label.is_none_or(|l| vox.label == l);
        let eligible = match label {
            None => self.grid.len(),
            Some(_) => {
                let mut n = 0usize;
                self.grid.for_each(|_, vox| n += keep(vox) as usize);
                n
            }
        };
        let step = (eligible / cfg.floor.sample).max(1);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.floor.seed);
        let offset = rng.random_range(0..step);
        let mut sample = Vec::with_capacity(cfg.floor.sample + 1);
        let mut k = 0usize;
        self.grid.for_each(|i, vox| {
            if !keep(vox) {
                return;
            }
            if k % step == offset {
                sample.push(Vector3::new(
                    ax + (i[0] as f64 + 0.5) * v,
                    (i[1] as f64 + 0.5) * v,
                    az + (i[2] as f64 + 0.5) * v,
                ));
            }
            k += 1;
        });
        let mean_camera = (!self.cameras.is_empty())
            .then(|| self.cameras.iter().sum::<Vector3<f64>>() / self.cameras.len() as f64);
        let floor = fit_floor(&sample, mean_camera, &cfg.floor)?;
        Ok(floor)
    }

    /// Fits the floor and projects the maps.
    pub fn snapshot(&self) -> Result<Snapshot, MapperError> {
        let cfg = &self.cfg;
        let floor = self.floor()?;
        let map = project(&self.grid, &floor.align, cfg, &self.cameras)
            .ok_or(MapperError::NothingInBand(cfg.band))?;
        Ok(Snapshot { map, floor })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, RgbImage};
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
    use navone_runtime::map::{Occupancy, OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};
    use navone_runtime::Pixel;
    use navone_runtime::Pose;
    use navone_runtime::FLOOR;

    const TABLE: u8 = 5;

    /// A 20×20 camera 1 m above the floor looking straight down at (0.5, 0.5): optical x is
    /// world +X and optical y world +Z, so a floor pixel (u, v) sees the centre of the 5 cm
    /// cell (row v, column u) of a grid anchored at the origin. A table top 0.75 m high
    /// covers x, z ∈ [0.4, 0.6): pixels u, v ∈ 2..=17 see it at depth 0.25, four pixels per
    /// table cell, and the floor cells 2..=7 and 12..=17 around it stay hidden. Pixels with
    /// u < 10 are red, the others blue.
    fn downward_frame() -> (Intrinsics, Pose, RgbImage, Vec<f32>, GrayImage) {
        let cam = Intrinsics {
            width: 20,
            height: 20,
            fx: 20.0,
            fy: 20.0,
            cx: 9.5,
            cy: 9.5,
            depth_scale: 5000.0,
        };
        let r = Rotation3::from_matrix_unchecked(Matrix3::new(
            1.0, 0.0, 0.0, //
            0.0, 0.0, -1.0, //
            0.0, 1.0, 0.0,
        ));
        let pose = Pose {
            position: Vector3::new(0.5, 1.0, 0.5),
            rotation: UnitQuaternion::from_rotation_matrix(&r),
        };
        let table = |u: u32, v: u32| (2..=17).contains(&u) && (2..=17).contains(&v);
        let rgb = RgbImage::from_fn(20, 20, |u, _| {
            image::Rgb(if u < 10 { [200, 0, 0] } else { [0, 0, 200] })
        });
        let depth = (0..400)
            .map(|i| if table(i % 20, i / 20) { 0.25 } else { 1.0 })
            .collect();
        let labels = GrayImage::from_fn(20, 20, |u, v| {
            image::Luma([if table(u, v) { TABLE } else { FLOOR }])
        });
        (cam, pose, rgb, depth, labels)
    }

    fn integrate_one(mapper: &mut Mapper, labelled: bool) -> usize {
        let (cam, pose, rgb, depth, labels) = downward_frame();
        mapper
            .integrate(&FrameView {
                t: 0.0,
                camera: &cam,
                pose: &pose,
                rgb: &rgb,
                depth: &depth,
                labels: labelled.then_some(&labels),
            })
            .unwrap()
    }

    #[test]
    fn a_downward_frame_projects_to_the_cells_worked_out_by_hand() {
        let mut mapper = Mapper::new(MapperConfig::default()).unwrap();
        assert_eq!(integrate_one(&mut mapper, true), 400);
        let snap = mapper.snapshot().unwrap();
        assert!(snap.floor.plane.tilt_deg() < 0.1);
        let m = &snap.map;
        assert_eq!((m.width(), m.height()), (20, 20));
        assert!(m.meta.origin_x.abs() < 1e-9 && m.meta.origin_z.abs() < 1e-9);
        let ring = |i: u32| !(2..=17).contains(&i);
        let top = |i: u32| (8..=11).contains(&i);
        for r in 0..20 {
            for c in 0..20 {
                let at = format!("cell ({r}, {c})");
                let seen = m.is_observed(Pixel::new(r as i64, c as i64));
                let red = [200, 0, 0];
                let blue = [0, 0, 200];
                let expected = if ring(r) || ring(c) {
                    Some((FLOOR, OCC_FREE))
                } else if top(r) && top(c) {
                    Some((TABLE, OCC_OBSTACLE))
                } else {
                    None
                };
                if let Some((class, occ)) = expected {
                    assert!(seen, "{at}");
                    assert_eq!(
                        m.rgb.get_pixel(c, r).0,
                        if c < 10 { red } else { blue },
                        "{at}"
                    );
                    assert_eq!(m.sem.get_pixel(c, r).0[0], class, "{at}");
                    assert_eq!(m.occ.get_pixel(c, r).0[0], occ, "{at}");
                } else {
                    assert!(!seen, "{at} is hidden by the table");
                    assert_eq!(m.occ.get_pixel(c, r).0[0], OCC_UNKNOWN, "{at}");
                }
            }
        }
    }

    #[test]
    fn once_seen_voxels_count_over_floor_nothing_saw_and_nowhere_else() {
        // The table top of `downward_frame` is seen once; so is a mismatch that fills cell
        // (0, 0) 0.5 m over the floor the camera saw there.
        let map_with = |min_voxel_points, min_points_unseen_floor| {
            let mut mapper = Mapper::new(MapperConfig {
                min_voxel_points,
                min_points_unseen_floor,
                ..Default::default()
            })
            .unwrap();
            integrate_one(&mut mapper, true);
            let cm = |i: u32| (i as f64 + 0.5) * 0.01;
            let mismatch =
                (0..25).map(|i| ([cm(i % 5), 0.5, cm(i / 5)], [9; 3], navone_runtime::WALL));
            mapper.integrate_points(mismatch);
            mapper.snapshot().unwrap().map
        };
        let class = |m: &TopDownMap, r: u32, c: u32| {
            (m.sem.get_pixel(c, r).0[0], m.occ.get_pixel(c, r).0[0])
        };
        // Every voxel counts: the mismatch is a wall.
        let all = map_with(1, 0);
        assert_eq!(class(&all, 0, 0), (navone_runtime::WALL, OCC_OBSTACLE));
        assert_eq!(class(&all, 9, 9), (TABLE, OCC_OBSTACLE));
        // Twice-seen voxels only: the table is gone with the mismatch.
        let strict = map_with(2, 0);
        assert_eq!(class(&strict, 0, 0), (FLOOR, OCC_FREE));
        assert_eq!(
            strict.occupancy_at(Pixel::new(9, 9)),
            Some(Occupancy::Unknown)
        );
        // Once-seen voxels over floor nothing saw: the table is back, the mismatch not.
        let tops = map_with(2, 1);
        assert_eq!(class(&tops, 0, 0), (FLOOR, OCC_FREE));
        assert_eq!(class(&tops, 9, 9), (TABLE, OCC_OBSTACLE));
    }

    #[test]
    fn without_labels_the_table_is_an_obstacle_by_its_height() {
        let cfg = MapperConfig {
            labels: LabelSet::None,
            ..Default::default()
        };
        let mut mapper = Mapper::new(cfg).unwrap();
        integrate_one(&mut mapper, false);
        let m = mapper.snapshot().unwrap().map;
        assert_eq!(m.occ.get_pixel(9, 9).0[0], OCC_OBSTACLE);
        assert_eq!(m.occ.get_pixel(0, 0).0[0], OCC_FREE);
        assert_eq!(m.sem.get_pixel(0, 0).0[0], FLOOR);
    }

    #[test]
    fn the_floor_under_the_camera_is_free_with_footprint_clearing() {
        let cfg = MapperConfig {
            footprint_radius_m: 0.3,
            ..Default::default()
        };
        let mut mapper = Mapper::new(cfg).unwrap();
        integrate_one(&mut mapper, true);
        let snap = mapper.snapshot().unwrap();
        let m = &snap.map;
        // Cell (6, 6), centre (0.325, 0.325), is hidden by the table but 0.25 m from the
        // camera's ground point: free. Cell (2, 2) is 0.53 m away: still unobserved.
        assert_eq!(m.occ.get_pixel(6, 6).0[0], OCC_FREE);
        assert!(m.is_observed(Pixel::new(6, 6)));
        assert_eq!(m.occupancy_at(Pixel::new(2, 2)), Some(Occupancy::Unknown));
        // What the camera saw keeps its class.
        assert_eq!(m.sem.get_pixel(9, 9).0[0], TABLE);
    }

    #[test]
    fn fast_floor_matches_floor() {
        for v in [
            -2.5, -1.0, -0.999, -0.0, 0.0, 0.3, 1.0, 7.99, -1e-12, 123456.7,
        ] {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }

    #[test]
    fn depth_out_of_range_or_missing_is_dropped() {
        let (cam, pose, rgb, mut depth, labels) = downward_frame();
        depth[0] = 0.0;
        depth[1] = f32::NAN;
        depth[2] = 20.0;
        let mut mapper = Mapper::new(MapperConfig::default()).unwrap();
        let n = mapper
            .integrate(&FrameView {
                t: 0.0,
                camera: &cam,
                pose: &pose,
                rgb: &rgb,
                depth: &depth,
                labels: Some(&labels),
            })
            .unwrap();
        assert_eq!(n, 397);
        let short = &depth[..10];
        let err = mapper
            .integrate(&FrameView {
                t: 3.0,
                camera: &cam,
                pose: &pose,
                rgb: &rgb,
                depth: short,
                labels: Some(&labels),
            })
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("t = 3") && err.contains("10 depth values"),
            "{err}"
        );
    }
}
