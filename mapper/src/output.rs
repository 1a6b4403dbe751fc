//! Writing a mapped scene: the scene folder the planner reads (`rgb.png`, `sem.png`,
//! `occ.png`, `map.ron`) and, beside it, the ROS `map_server` pair `map.pgm` + `map.yaml`
//! (free 254, occupied 0, unknown 205 as in `occ.png`; the ROS map frame has x = world X,
//! y = −world Z).

use navone_runtime::atomic_file::write_atomic;
use navone_runtime::map::{OCC_FREE, OCC_UNKNOWN};
use navone_runtime::{SceneError, TopDownMap};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum OutputError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub const PGM_FILE: &str = "map.pgm";
pub const YAML_FILE: &str = "map.yaml";

/// The PGM bytes of the occupancy layer.
pub fn pgm(map: &TopDownMap) -> Vec<u8> {
    let (w, h) = (map.width(), map.height());
    let mut out = format!("P5\n# NavOne mapper\n{w} {h}\n255\n").into_bytes();
    out.extend(map.occ.as_raw().iter().map(|&occ| match occ {
        OCC_FREE => 254,
        OCC_UNKNOWN => 205,
        _ => 0,
    }));
    out
}

/// The map_server YAML: the image's lower-left corner is the origin.
pub fn yaml(map: &TopDownMap) -> String {
    let m = &map.meta;
    let bottom_z = m.origin_z + m.height as f64 * m.meters_per_pixel;
    format!(
        "image: {PGM_FILE}\nmode: trinary\nresolution: {}\norigin: [{:.6}, {:.6}, 0.0]\n\
         negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        m.meters_per_pixel, m.origin_x, -bottom_z
    )
}

/// Writes the scene folder and the ROS pair into `dir` (each file atomically).
pub fn write_scene(map: &TopDownMap, dir: &Path) -> Result<(), OutputError> {
    map.save(dir)?;
    for (file, bytes) in [(PGM_FILE, pgm(map)), (YAML_FILE, yaml(map).into_bytes())] {
        let path = dir.join(file);
        write_atomic(&path, &bytes).map_err(|source| OutputError::Write { path, source })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, RgbImage};
    use navone_runtime::map::OCC_OBSTACLE;
    use navone_runtime::{MapMeta, Pixel};

    #[test]
    fn the_three_occupancy_states_reach_occ_png_and_the_ros_pgm() {
        let meta = MapMeta::at_origin(3, 1, 0.05);
        let values = [OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN];
        let occ = GrayImage::from_fn(3, 1, |x, _| Luma([values[x as usize]]));
        let map = TopDownMap::new(meta, RgbImage::new(3, 1), GrayImage::new(3, 1), occ).unwrap();
        let dir = tempfile::tempdir().unwrap();
        write_scene(&map, dir.path()).unwrap();
        let back = TopDownMap::load(dir.path()).unwrap();
        assert_eq!(back.occ.as_raw(), &values);
        assert!(!back.is_observed(Pixel::new(0, 2)));
        let pgm = std::fs::read(dir.path().join(PGM_FILE)).unwrap();
        assert_eq!(&pgm[pgm.len() - 3..], &[254, 0, 205]);
    }
}
