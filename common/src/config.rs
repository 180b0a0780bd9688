//! Loading TOML configuration files: errors name the file, the line and the field.

use crate::error::ConfigError;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Largest configuration file read: TOML setups, algorithms, experiments and fleets, zenoh json5
/// files (1 MiB; the shipped ones are under 5 KiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Largest URDF read (16 MiB; configs/robots/yumi.urdf is 6 KiB, a meshed robot's some MiB).
pub const MAX_URDF_BYTES: u64 = 16 << 20;
/// Largest action file read (16 MiB: some 50,000 YuMi primitives).
pub const MAX_ACTION_FILE_BYTES: u64 = 16 << 20;
/// Largest procedure dataset read whole (SGIM-TL's MCAP files and the broker's): 1 GiB, some
/// 3 million records.
pub const MAX_DATASET_BYTES: u64 = 1 << 30;

/// Reads a file of at most `limit` bytes. A bigger file is refused before it is read (by its
/// size), and so is one that grows past the limit while read (a device, a pipe).
pub fn read_limited(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let too_big = |n: u64| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{n} bytes or more, over the limit of {limit} bytes"),
        )
    };
    let f = std::fs::File::open(path)?;
    let size = f.metadata()?.len();
    if size > limit {
        return Err(too_big(size));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    f.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// [`read_limited`] for a UTF-8 text file.
pub fn read_text_limited(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_limited(path, limit)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text: {e}"),
        )
    })
}

/// Reads and deserialises a TOML file of at most [`MAX_CONFIG_BYTES`]; unknown fields are
/// refused by the types themselves.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = read_text_limited(path, MAX_CONFIG_BYTES).map_err(|source| ConfigError::Read {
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
