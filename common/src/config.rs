//! Loading TOML configuration files: errors name the file, the line and the field.

use crate::error::ConfigError;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Reads and deserialises a TOML file; unknown fields are refused by the types themselves.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: path.to_path_buf(),
        source,
    })?;
    parse_toml(path, &text)
}

/// Deserialises TOML text that came from `path` (used for error messages only).
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Resolves a path written in a config file relative to that file's folder.
pub fn relative_to(config_file: &Path, written: &Path) -> PathBuf {
    if written.is_absolute() {
        written.to_path_buf()
    } else {
        config_file
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(written)
    }
}

/// Checks that a number is finite, naming the field otherwise.
pub fn finite(file: &Path, field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ConfigError::invalid(
            file,
            field,
            format!("{v} is not a finite number"),
        ))
    }
}

/// Checks that a number is finite and strictly positive.
pub fn positive(file: &Path, field: &str, v: f64) -> Result<f64, ConfigError> {
    finite(file, field, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::invalid(
            file,
            field,
            format!("{v} must be > 0"),
        ))
    }
}

/// Checks that `[lo, hi]` is a finite interval with lo < hi.
pub fn interval(file: &Path, field: &str, v: [f64; 2]) -> Result<[f64; 2], ConfigError> {
    finite(file, field, v[0])?;
    finite(file, field, v[1])?;
    if v[0] < v[1] {
        Ok(v)
    } else {
        Err(ConfigError::invalid(
            file,
            field,
            format!("[{}, {}] is not an interval with low < high", v[0], v[1]),
        ))
    }
}
