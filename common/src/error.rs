//! Typed errors of the world: bad files and bad actions, each naming what is wrong.

use std::path::PathBuf;
use thiserror::Error;

/// A configuration or description file that cannot be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Invalid {
        file: PathBuf,
        field: String,
        message: String,
    },
    #[error("{file}: URDF: {message}")]
    Urdf { file: PathBuf, message: String },
}

impl ConfigError {
    pub fn invalid(
        file: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ConfigError::Invalid {
            file: file.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}

/// An action (or one of its primitives) that the world refuses to execute.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WorldError {
    #[error("action has {len} parameters, not a whole number of primitives of {dim}")]
    RaggedAction { len: usize, dim: usize },
    #[error("primitive {index} has {got} parameters, expected {expected}")]
    PrimitiveSize {
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error("primitive {index}, parameter {param}: {value} is not a finite number")]
    NotFinite {
        index: usize,
        param: usize,
        value: f64,
    },
    #[error("primitive {index}, parameter {param}: {value} is outside [-1, 1]")]
    OutOfRange {
        index: usize,
        param: usize,
        value: f64,
    },
    #[error("an action needs at least one primitive")]
    Empty,
    #[error("joint state has {got} values, the chain has {expected} joints")]
    JointCount { got: usize, expected: usize },
}
