//! What can go wrong in a fleet process, with the file, key or peer it concerns.

use common::wire::keys::NameError;
use common::wire::WireError;
use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum FleetError {
    #[error("{file}: {message}")]
    Config { file: PathBuf, message: String },
    #[error("zenoh: {what}: {message}")]
    Zenoh { what: String, message: String },
    #[error(transparent)]
    Name(#[from] NameError),
    #[error("wire: {0}")]
    Wire(#[from] WireError),
    #[error("{peer} answered {what}: {message}")]
    Refused {
        peer: String,
        what: String,
        message: String,
    },
    #[error("{0}")]
    Dataset(String),
    /// The broker refused a learner's records (another run's dataset holds that name).
    #[error("the broker refused learner {learner}'s procedure records: {reason}")]
    DatasetRefused { learner: String, reason: String },
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
}

impl FleetError {
    pub(crate) fn zenoh(what: impl Into<String>, e: impl std::fmt::Display) -> FleetError {
        FleetError::Zenoh {
            what: what.into(),
            message: e.to_string(),
        }
    }
}
