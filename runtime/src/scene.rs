//! A scene folder on disk: `rgb.png` (RGB8), `sem.png` (L8 class ids), `occ.png` (L8, 255
//! free, 0 obstacle) and `map.ron`. The mapper writes it, the planner and the simulator read
//! it. Every file is written atomically; every problem names the file.

use crate::atomic_file::write_atomic_with;
use crate::map::{MapError, MapMeta, TopDownMap};
use crate::ron_file::{read_ron, write_ron, RonFileError};
use image::{DynamicImage, ImageFormat};
use std::io;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const RGB_FILE: &str = "rgb.png";
pub const SEM_FILE: &str = "sem.png";
pub const OCC_FILE: &str = "occ.png";
pub const META_FILE: &str = "map.ron";

#[derive(Debug, Error)]
pub enum SceneError {
    #[error(transparent)]
    Meta(#[from] RonFileError),
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: io::Error },
    #[error("{path} is not a readable PNG: {source}")]
    Png {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("{path} is {found}; expected {expected}")]
    PixelFormat {
        path: PathBuf,
        found: String,
        expected: &'static str,
    },
    #[error("{path}: {source}")]
    Invalid { path: PathBuf, source: MapError },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: io::Error },
}

fn read_png(path: &Path) -> Result<DynamicImage, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Read {
        path: path.to_owned(),
        source,
    })?;
    image::load_from_memory_with_format(&bytes, ImageFormat::Png).map_err(|source| {
        SceneError::Png {
            path: path.to_owned(),
            source,
        }
    })
}

fn read_gray(path: &Path) -> Result<image::GrayImage, SceneError> {
    match read_png(path)? {
        DynamicImage::ImageLuma8(img) => Ok(img),
        other => Err(SceneError::PixelFormat {
            path: path.to_owned(),
            found: format!("{:?}", other.color()),
            expected: "8-bit greyscale (L8)",
        }),
    }
}

/// Which layer file a validation error points at.
fn offending_file(dir: &Path, err: &MapError) -> PathBuf {
    dir.join(match err {
        MapError::ClassOutOfRange { .. } => SEM_FILE,
        MapError::OccupancyValue { .. } => OCC_FILE,
        MapError::SizeMismatch { layer: "rgb", .. } => RGB_FILE,
        MapError::SizeMismatch { layer: "sem", .. } => SEM_FILE,
        MapError::SizeMismatch { .. } => OCC_FILE,
        _ => META_FILE,
    })
}

impl TopDownMap {
    /// Loads and validates a scene folder.
    pub fn load(dir: &Path) -> Result<Self, SceneError> {
        let meta: MapMeta = read_ron(&dir.join(META_FILE))?;
        let rgb_path = dir.join(RGB_FILE);
        let rgb = match read_png(&rgb_path)? {
            DynamicImage::ImageRgb8(img) => img,
            other => {
                return Err(SceneError::PixelFormat {
                    path: rgb_path,
                    found: format!("{:?}", other.color()),
                    expected: "8-bit RGB (RGB8)",
                })
            }
        };
        let sem = read_gray(&dir.join(SEM_FILE))?;
        let occ = read_gray(&dir.join(OCC_FILE))?;
        let map = TopDownMap {
            meta,
            rgb,
            sem,
            occ,
        };
        map.validate().map_err(|source| SceneError::Invalid {
            path: offending_file(dir, &source),
            source,
        })?;
        Ok(map)
    }

    /// Writes the scene folder (creating it). Each file is replaced atomically; the map is
    /// validated first so that nothing invalid is written.
    pub fn save(&self, dir: &Path) -> Result<(), SceneError> {
        self.validate().map_err(|source| SceneError::Invalid {
            path: offending_file(dir, &source),
            source,
        })?;
        std::fs::create_dir_all(dir).map_err(|source| SceneError::Write {
            path: dir.to_owned(),
            source,
        })?;
        let png = |name: &str, img: DynamicImage| {
            let path = dir.join(name);
            write_atomic_with(&path, |w| {
                img.write_to(w, ImageFormat::Png).map_err(io::Error::other)
            })
            .map_err(|source| SceneError::Write { path, source })
        };
        png(RGB_FILE, DynamicImage::ImageRgb8(self.rgb.clone()))?;
        png(SEM_FILE, DynamicImage::ImageLuma8(self.sem.clone()))?;
        png(OCC_FILE, DynamicImage::ImageLuma8(self.occ.clone()))?;
        write_ron(&dir.join(META_FILE), &self.meta)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::tests::sample_map;
    use image::Luma;

    #[test]
    fn scene_folder_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = sample_map(33, 21);
        m.occ.put_pixel(4, 5, Luma([crate::map::OCC_UNKNOWN]));
        m.save(dir.path()).unwrap();
        let back = TopDownMap::load(dir.path()).unwrap();
        assert_eq!(back, m);
    }

    fn saved(dir: &Path) -> TopDownMap {
        let m = sample_map(16, 12);
        m.save(dir).unwrap();
        m
    }

    fn load_err(dir: &Path) -> String {
        TopDownMap::load(dir).unwrap_err().to_string()
    }

    #[test]
    fn bad_files_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let m = saved(d);

        // Truncated PNG.
        let bytes = std::fs::read(d.join(SEM_FILE)).unwrap();
        std::fs::write(d.join(SEM_FILE), &bytes[..bytes.len() / 2]).unwrap();
        let e = load_err(d);
        assert!(
            e.contains("sem.png") && e.contains("not a readable PNG"),
            "{e}"
        );

        // Class id above 40.
        let mut bad = m.sem.clone();
        bad.put_pixel(2, 3, Luma([57]));
        bad.save(d.join(SEM_FILE)).unwrap();
        let e = load_err(d);
        assert!(
            e.contains("sem.png") && e.contains("class 57") && e.contains("row 3"),
            "{e}"
        );
        m.sem.save(d.join(SEM_FILE)).unwrap();

        // Occupancy other than 0/255.
        let mut bad = m.occ.clone();
        bad.put_pixel(1, 1, Luma([7]));
        bad.save(d.join(OCC_FILE)).unwrap();
        let e = load_err(d);
        assert!(
            e.contains("occ.png") && e.contains("occupancy value 7"),
            "{e}"
        );

        // Sizes disagree.
        image::GrayImage::new(16, 13)
            .save(d.join(OCC_FILE))
            .unwrap();
        let e = load_err(d);
        assert!(
            e.contains("occ.png") && e.contains("16×13") && e.contains("16×12"),
            "{e}"
        );
        m.occ.save(d.join(OCC_FILE)).unwrap();

        // Wrong pixel format.
        image::RgbImage::new(16, 12).save(d.join(SEM_FILE)).unwrap();
        let e = load_err(d);
        assert!(e.contains("sem.png") && e.contains("greyscale"), "{e}");
        m.sem.save(d.join(SEM_FILE)).unwrap();

        // Bad scale, and an unknown field in map.ron.
        let meta = std::fs::read_to_string(d.join(META_FILE)).unwrap();
        std::fs::write(d.join(META_FILE), meta.replace("0.05", "-0.05")).unwrap();
        let e = load_err(d);
        assert!(
            e.contains("map.ron") && e.contains("meters_per_pixel is -0.05"),
            "{e}"
        );
        std::fs::write(d.join(META_FILE), meta.replace("width", "widht")).unwrap();
        let e = load_err(d);
        assert!(e.contains("map.ron:") && e.contains("widht"), "{e}");
        std::fs::write(d.join(META_FILE), meta.replace("0.05", "inf")).unwrap();
        assert!(load_err(d).contains("meters_per_pixel is inf"));

        // A missing file.
        std::fs::remove_file(d.join(RGB_FILE)).unwrap();
        let e = load_err(d);
        assert!(e.contains("rgb.png"), "{e}");
    }

    #[test]
    fn saving_an_invalid_map_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = sample_map(8, 8);
        m.occ.put_pixel(0, 0, Luma([3]));
        assert!(m.save(dir.path()).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
