//! Typed RON files: parse with serde and report a bad file by its path, line, column and
//! the field that is wrong; write with a stable pretty layout, atomically.

use crate::atomic_file::write_atomic;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RonFileError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}:{col}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot serialise {path}: {message}")]
    Serialise { path: PathBuf, message: String },
}

/// Parses RON text; `path` is only used in the error.
pub fn parse_ron<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, RonFileError> {
    ron::from_str(text).map_err(|e| RonFileError::Parse {
        path: path.to_owned(),
        line: e.position.line,
        col: e.position.col,
        message: e.code.to_string(),
    })
}

/// Reads a RON file's text, for a caller that parses it more than once ([`parse_ron`]).
pub fn read_text(path: &Path) -> Result<String, RonFileError> {
    std::fs::read_to_string(path).map_err(|source| RonFileError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Reads and parses a RON file.
pub fn read_ron<T: DeserializeOwned>(path: &Path) -> Result<T, RonFileError> {
    parse_ron(&read_text(path)?, path)
}

/// Serialises to pretty RON and writes it atomically.
pub fn write_ron<T: Serialize>(path: &Path, value: &T) -> Result<(), RonFileError> {
    let text =
        ron::ser::to_string_pretty(value, ron::ser::PrettyConfig::default()).map_err(|e| {
            RonFileError::Serialise {
                path: path.to_owned(),
                message: e.to_string(),
            }
        })?;
    write_atomic(path, text.as_bytes()).map_err(|source| RonFileError::Write {
        path: path.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Cfg {
        rate_hz: f64,
        name: String,
    }

    #[test]
    fn unknown_field_is_refused_with_position() {
        let text = "(\n  rate_hz: 20.0,\n  nmae: \"x\",\n)";
        let err = parse_ron::<Cfg>(text, Path::new("configs/a.ron")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("configs/a.ron:3:"), "{msg}");
        assert!(msg.contains("nmae"), "{msg}");
        let err = parse_ron::<Cfg>("(rate_hz: 2.0)", Path::new("b.ron")).unwrap_err();
        assert!(err.to_string().contains("name"), "{err}");
    }
}
