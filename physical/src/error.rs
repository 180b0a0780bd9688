//! The physical crate's errors.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum PhysicalError {
    #[error(transparent)]
    Config(#[from] common::ConfigError),
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Wire(#[from] common::wire::WireError),
    #[error(transparent)]
    Name(#[from] common::wire::keys::NameError),
    #[error("{0}")]
    Setup(String),
}

impl PhysicalError {
    /// The `map_err` of an I/O failure while doing `what`.
    pub fn io_error(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> PhysicalError {
        let what = what.into();
        move |source| PhysicalError::Io { what, source }
    }

    pub fn zenoh(what: &str, e: impl std::fmt::Display) -> PhysicalError {
        PhysicalError::Zenoh(format!("{what}: {e}"))
    }
}
