//! Dense probability maps (path and goal): row-major `f32` in [0, 1], stored as 16-bit
//! greyscale PNGs with 0..65535 ↦ 0..1.

use image::{ImageBuffer, Luma};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ProbMapError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("{path} is {found}; expected a 16-bit greyscale PNG (L16)")]
    Format { path: PathBuf, found: String },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A probability map.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbMap {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl ProbMap {
    pub fn zeros(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    pub fn read_png(path: &Path) -> Result<Self, ProbMapError> {
        let img = image::open(path).map_err(|source| ProbMapError::Read {
            path: path.to_owned(),
            source,
        })?;
        let image::DynamicImage::ImageLuma16(img) = img else {
            return Err(ProbMapError::Format {
                path: path.to_owned(),
                found: format!("{:?}", img.color()),
            });
        };
        let (w, h) = img.dimensions();
        Ok(Self {
            width: w as usize,
            height: h as usize,
            data: img.pixels().map(|p| p.0[0] as f32 / 65535.0).collect(),
        })
    }

    /// Writes the map as a 16-bit PNG (values clamped to [0, 1]), atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), ProbMapError> {
        let img: ImageBuffer<Luma<u16>, Vec<u16>> =
            ImageBuffer::from_fn(self.width as u32, self.height as u32, |x, y| {
                let v = self.data[y as usize * self.width + x as usize];
                Luma([(v.clamp(0.0, 1.0) * 65535.0).round() as u16])
            });
        navone_runtime::atomic_file::write_atomic_with(path, |w| {
            image::DynamicImage::ImageLuma16(img)
                .write_to(w, image::ImageFormat::Png)
                .map_err(std::io::Error::other)
        })
        .map_err(|source| ProbMapError::Write {
            path: path.to_owned(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_wrong_format() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = ProbMap::zeros(7, 5);
        m.data[3] = 1.0;
        m.data[10] = 0.25;
        let p = dir.path().join("p.png");
        m.write_png(&p).unwrap();
        let back = ProbMap::read_png(&p).unwrap();
        assert_eq!((back.width, back.height), (7, 5));
        for (a, b) in m.data.iter().zip(&back.data) {
            assert!((a - b).abs() < 1.0 / 65535.0);
        }
        image::GrayImage::new(3, 3).save(&p).unwrap();
        let e = ProbMap::read_png(&p).unwrap_err().to_string();
        assert!(e.contains("p.png") && e.contains("16-bit"), "{e}");
    }
}
