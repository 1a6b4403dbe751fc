//! Writing a mapped scene: the scene folder the planner reads (`rgb.png`, `sem.png`,
//! `occ.png`, `map.ron`) and, beside it, the ROS `map_server` pair `map.pgm` + `map.yaml`
//! (free 254, occupied 0, unobserved 205; the ROS map frame has x = world X, y = −world Z).

use crate::project::Projection;
use navone_runtime::atomic_file::write_atomic;
use navone_runtime::map::OCC_FREE;
use navone_runtime::SceneError;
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
pub fn pgm(p: &Projection) -> Vec<u8> {
    let (w, h) = (p.map.width(), p.map.height());
    let mut out = format!("P5\n# NavOne mapper\n{w} {h}\n255\n").into_bytes();
    for (i, &occ) in p.map.occ.as_raw().iter().enumerate() {
        out.push(match (p.observed[i], occ == OCC_FREE) {
            (false, _) => 205,
            (true, true) => 254,
            (true, false) => 0,
        });
    }
    out
}

/// The map_server YAML: the image's lower-left corner is the origin.
pub fn yaml(p: &Projection) -> String {
    let m = &p.map.meta;
    let bottom_z = m.origin_z + m.height as f64 * m.meters_per_pixel;
    format!(
        "image: {PGM_FILE}\nmode: trinary\nresolution: {}\norigin: [{:.6}, {:.6}, 0.0]\n\
         negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        m.meters_per_pixel, m.origin_x, -bottom_z
    )
}

/// Writes the scene folder and the ROS pair into `dir` (each file atomically).
pub fn write_scene(p: &Projection, dir: &Path) -> Result<(), OutputError> {
    p.map.save(dir)?;
    for (file, bytes) in [(PGM_FILE, pgm(p)), (YAML_FILE, yaml(p).into_bytes())] {
        let path = dir.join(file);
        write_atomic(&path, &bytes).map_err(|source| OutputError::Write { path, source })?;
    }
    Ok(())
}
