//! PLY point clouds from any SLAM system (ASCII or binary, through `ply-rs-bw`): the
//! `vertex` element's `x y z` (float or double), optional `red green blue` (8-bit) and an
//! optional per-point MP3D `label`.

use crate::voxels::NO_LABEL;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property, PropertyAccess};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlyError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {problem}")]
    Format { path: PathBuf, problem: String },
}

/// One point: world position, colour, label (or [`NO_LABEL`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlyPoint {
    pub p: [f64; 3],
    pub rgb: [u8; 3],
    pub label: u8,
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

impl PropertyAccess for PlyPoint {
    fn new() -> Self {
        Self {
            p: [f64::NAN; 3],
            rgb: [128; 3],
            label: NO_LABEL,
        }
    }

    fn set_property(&mut self, key: &str, property: Property) {
        let Some(v) = scalar(&property) else {
            return;
        };
        match key {
            "x" => self.p[0] = v,
            "y" => self.p[1] = v,
            "z" => self.p[2] = v,
            "red" => self.rgb[0] = v.clamp(0.0, 255.0) as u8,
            "green" => self.rgb[1] = v.clamp(0.0, 255.0) as u8,
            "blue" => self.rgb[2] = v.clamp(0.0, 255.0) as u8,
            "label" => self.label = v.clamp(0.0, 255.0) as u8,
            _ => {}
        }
    }
}

/// Reads every vertex of `path`; points with a non-finite coordinate are refused.
pub fn read_ply(path: &Path) -> Result<Vec<PlyPoint>, PlyError> {
    let io = |source| PlyError::Io {
        path: path.into(),
        source,
    };
    let format = |problem: String| PlyError::Format {
        path: path.into(),
        problem,
    };
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let points = Parser::<PlyPoint>::new();
    let header = points
        .read_header(&mut f)
        .map_err(|e| format(format!("not a PLY header: {e}")))?;
    let vertex = header
        .elements
        .get("vertex")
        .ok_or_else(|| format("has no `vertex` element".into()))?;
    for axis in ["x", "y", "z"] {
        if !vertex.properties.contains_key(axis) {
            return Err(format(format!(
                "the vertex element has no `{axis}` property"
            )));
        }
    }
    let skip = Parser::<DefaultElement>::new();
    for element in header.elements.values() {
        if element.name == "vertex" {
            let out = points
                .read_payload_for_element(&mut f, element, &header)
                .map_err(|e| format(format!("vertex data: {e}")))?;
            if let Some(i) = out.iter().position(|p| p.p.iter().any(|v| !v.is_finite())) {
                return Err(format(format!("vertex {i} has a non-finite coordinate")));
            }
            return Ok(out);
        }
        skip.read_payload_for_element(&mut f, element, &header)
            .map_err(|e| format(format!("element `{}`: {e}", element.name)))?;
    }
    unreachable!("the vertex element was found in the header")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_cloud_with_colours_and_labels_reads() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ply");
        std::fs::write(
            &p,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
             property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
             property uchar label\nend_header\n1 2 3 10 20 30 2\n-1 0.5 4 1 2 3 1\n",
        )
        .unwrap();
        let pts = read_ply(&p).unwrap();
        assert_eq!(pts.len(), 2);
        assert_eq!(pts[0].p, [1.0, 2.0, 3.0]);
        assert_eq!(pts[0].rgb, [10, 20, 30]);
        assert_eq!(pts[1].label, 1);
    }

    #[test]
    fn a_cloud_without_z_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ply");
        std::fs::write(
            &p,
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        )
        .unwrap();
        let err = read_ply(&p).unwrap_err().to_string();
        assert!(err.contains("c.ply") && err.contains("`z`"), "{err}");
    }
}
