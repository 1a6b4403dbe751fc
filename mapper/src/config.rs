//! The mapper's settings (`configs/mapper.ron`): voxel and output resolution, the depth
//! range and height filters, the floor-level band that is projected, the floor fit and the
//! label vocabulary of the incoming frames.

use navone_runtime::ron_file::{read_ron, RonFileError};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// What the per-pixel labels of the frames mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LabelSet {
    /// MP3D-41 ids (the renderer's labels, the paper's vocabulary).
    Mp3d,
    /// ADE20K-150 ids, 0-based (what a Mask2Former trained on ADE20K predicts); mapped to
    /// MP3D-41 by the table in `ade20k`.
    Ade20k,
    /// No labels: occupancy from geometry alone.
    None,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Voxel edge, m (the paper: 1 cm).
    pub voxel_m: f64,
    /// Output cell size, m; a whole multiple of `voxel_m`.
    pub output_m: f64,
    /// Depth readings outside `[min_depth_m, max_depth_m]` are dropped.
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    /// Points more than this above the camera (ceiling, upper walls) are dropped, m.
    pub max_above_camera_m: f64,
    /// The floor-level height band `[h_min, h_floor + Δh]` that is projected, m above the
    /// fitted floor.
    pub band: (f64, f64),
    /// Points within this height of the floor are floor, m.
    pub floor_tolerance_m: f64,
    /// Without labels: a cell is free iff it has floor points and no points between
    /// `floor_tolerance_m` and this height, m.
    pub robot_height_m: f64,
    /// Floor within this radius of every camera's ground point is free even if unseen (the
    /// robot stood there; a camera never sees the floor under its robot), m; 0 = off.
    pub footprint_radius_m: f64,
    /// Voxels with fewer observations than this are not projected (floor voxels excepted)...
    pub min_voxel_points: u8,
    /// ...unless seen at least this often in an output cell where no frame saw floor: the
    /// top of something standing there, which hides the floor below it; 0 = no exception.
    pub min_points_unseen_floor: u8,
    /// The world point the voxel and output grids are aligned to (x, z), m.
    pub grid_anchor: (f64, f64),
    pub labels: LabelSet,
    pub floor: FloorConfig,
    /// The `multiview` depth source.
    pub stereo: StereoConfig,
}

/// Plane-sweep stereo and key-frame selection (`--depth multiview`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoConfig {
    /// Images are matched at this fraction of their size (1 = full resolution).
    pub scale: f64,
    /// Fronto-parallel planes, uniform in inverse depth over `[min_depth_m, max_depth_m]`.
    pub hypotheses: usize,
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    /// ZNCC window `(2r+1)²`.
    pub window_radius: usize,
    /// Windows whose grey-level standard deviation is below this are textureless: no depth.
    pub min_texture: f32,
    /// Largest accepted mean cost (1 − ZNCC).
    pub max_cost: f32,
    /// The best cost must be below this fraction of the best cost two or more hypotheses
    /// away (cost-curve distinctness).
    pub distinctness: f32,
    /// Each neighbour's own best hypothesis must lie within this many of the joint one.
    pub agreement: usize,
    /// Neighbours per key frame.
    pub neighbours: usize,
    /// A neighbour's baseline to the key frame, m.
    pub min_baseline_m: f64,
    pub max_baseline_m: f64,
    /// Largest angle between the key frame's and a neighbour's optical axes, degrees.
    pub max_angle_deg: f64,
    /// Frames searched on each side of a key frame for neighbours.
    pub search_frames: usize,
    /// A new key frame once the camera has moved this far or turned this much.
    pub key_baseline_m: f64,
    pub key_angle_deg: f64,
    /// With multiview depth, voxels seen fewer times than this are left out of the
    /// projection (isolated mismatches are seen once; surfaces again and again).
    pub min_voxel_points: u8,
    /// On the live path (`--depth live`, `serve --frames --depth multiview`), voxels seen
    /// this often count in cells where no frame saw floor
    /// (`MapperConfig::min_points_unseen_floor`).
    /// Its key frames come one at a time, and a surface they match, at a median error of
    /// 1.5 cm, seldom lands twice in one 1 cm voxel: with `min_voxel_points` alone the
    /// tops of furniture were left out and the map drew only their feet.
    pub live_min_points_unseen_floor: u8,
    /// On the live path, stereo depths beyond this are dropped, m. The planes are uniform
    /// in inverse depth, so one plane's step in depth grows as its square: 1.3 cm at 0.5 m,
    /// 20 cm at 2 m, 46 cm at 3 m with the defaults. A far surface's points land cells
    /// away from it, each seen once, in cells whose floor no frame saw up close: they
    /// speckled rooms seen through their doors with obstacles, which the explorer's
    /// footprint could not pass, and it never went in.
    pub live_max_depth_m: f64,
}

impl Default for StereoConfig {
    fn default() -> Self {
        Self {
            scale: 0.5,
            hypotheses: 64,
            min_depth_m: 0.3,
            max_depth_m: 8.0,
            window_radius: 3,
            min_texture: 2.0,
            max_cost: 0.3,
            distinctness: 0.8,
            agreement: 2,
            neighbours: 2,
            min_baseline_m: 0.1,
            max_baseline_m: 0.7,
            max_angle_deg: 30.0,
            search_frames: 12,
            key_baseline_m: 0.45,
            key_angle_deg: 15.0,
            min_voxel_points: 2,
            live_min_points_unseen_floor: 1,
            live_max_depth_m: 2.5,
        }
    }
}

/// RANSAC floor-plane fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FloorConfig {
    pub iterations: usize,
    /// Inlier distance to the plane, m.
    pub inlier_m: f64,
    /// Largest angle between the floor's normal and the input's +Y, degrees.
    pub max_tilt_deg: f64,
    /// Points drawn from the voxel grid for the fit.
    pub sample: usize,
    pub seed: u64,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            iterations: 400,
            inlier_m: 0.02,
            max_tilt_deg: 25.0,
            sample: 60_000,
            seed: 0,
        }
    }
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            voxel_m: 0.01,
            output_m: 0.05,
            min_depth_m: 0.1,
            max_depth_m: 8.0,
            max_above_camera_m: 1.0,
            band: (-0.05, 1.5),
            floor_tolerance_m: 0.05,
            robot_height_m: 1.2,
            footprint_radius_m: 0.0,
            min_voxel_points: 1,
            min_points_unseen_floor: 0,
            grid_anchor: (0.0, 0.0),
            labels: LabelSet::Mp3d,
            floor: FloorConfig::default(),
            stereo: StereoConfig::default(),
        }
    }
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] RonFileError),
    #[error("{field} = {value}: {expected}")]
    Invalid {
        field: &'static str,
        value: String,
        expected: &'static str,
    },
}

/// `v > 0`, false for NaN.
fn positive(v: f64) -> bool {
    v > 0.0
}

impl MapperConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: MapperConfig = read_ron(path)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Output cells per voxel column, along each axis.
    pub fn ratio(&self) -> usize {
        (self.output_m / self.voxel_m).round() as usize
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, value: f64, expected| {
            Err(ConfigError::Invalid {
                field,
                value: value.to_string(),
                expected,
            })
        };
        if !(self.voxel_m >= 0.002 && self.voxel_m <= 0.5) {
            return bad("voxel_m", self.voxel_m, "expected 0.002–0.5 m");
        }
        let k = self.output_m / self.voxel_m;
        if !(k >= 1.0 && (k - k.round()).abs() < 1e-6) {
            return bad(
                "output_m",
                self.output_m,
                "expected a whole multiple of voxel_m",
            );
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return bad(
                "max_depth_m",
                self.max_depth_m,
                "expected greater than min_depth_m (≥ 0)",
            );
        }
        if !positive(self.band.1 - self.band.0) {
            return bad("band", self.band.1, "expected (min, max) with max > min");
        }
        if !(self.footprint_radius_m >= 0.0 && self.footprint_radius_m <= 2.0) {
            return bad(
                "footprint_radius_m",
                self.footprint_radius_m,
                "expected 0–2 m",
            );
        }
        if !positive(self.floor.inlier_m) {
            return bad("floor.inlier_m", self.floor.inlier_m, "expected > 0");
        }
        if !(self.floor.max_tilt_deg > 0.0 && self.floor.max_tilt_deg < 90.0) {
            return bad(
                "floor.max_tilt_deg",
                self.floor.max_tilt_deg,
                "expected degrees in (0, 90)",
            );
        }
        let st = &self.stereo;
        if !positive(st.scale - 0.05) || st.scale > 1.0 {
            return bad("stereo.scale", st.scale, "expected (0.05, 1]");
        }
        if st.hypotheses < 4 {
            return bad("stereo.hypotheses", st.hypotheses as f64, "expected ≥ 4");
        }
        if !positive(st.min_depth_m) || !positive(st.max_depth_m - st.min_depth_m) {
            return bad(
                "stereo.max_depth_m",
                st.max_depth_m,
                "expected greater than stereo.min_depth_m (> 0)",
            );
        }
        if !positive(st.live_max_depth_m - st.min_depth_m) {
            return bad(
                "stereo.live_max_depth_m",
                st.live_max_depth_m,
                "expected greater than stereo.min_depth_m",
            );
        }
        if st.neighbours == 0 || !positive(st.max_baseline_m - st.min_baseline_m) {
            return bad(
                "stereo.neighbours",
                st.neighbours as f64,
                "expected ≥ 1 neighbour and max_baseline_m > min_baseline_m",
            );
        }
        if self.floor.iterations == 0 || self.floor.sample < 3 {
            return bad(
                "floor.iterations",
                self.floor.iterations as f64,
                "expected ≥ 1 iteration and a sample of ≥ 3 points",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_cell_that_is_no_multiple_of_the_voxel_is_refused() {
        let cfg = MapperConfig {
            output_m: 0.055,
            voxel_m: 0.01,
            ..Default::default()
        };
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.contains("output_m") && err.contains("multiple"),
            "{err}"
        );
        assert_eq!(MapperConfig::default().ratio(), 5);
    }

    #[test]
    fn the_shipped_config_is_the_default() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/mapper.ron");
        assert_eq!(MapperConfig::load(&p).unwrap(), MapperConfig::default());
    }

    #[test]
    fn unknown_fields_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.ron");
        std::fs::write(&p, "(voxel_m: 0.01, voxel_size: 2)").unwrap();
        let err = MapperConfig::load(&p).unwrap_err().to_string();
        assert!(err.contains("voxel_size") && err.contains("m.ron"), "{err}");
    }
}
