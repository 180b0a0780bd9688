//! What can go wrong while recording.

use common::WorldError;
use std::path::PathBuf;
use thiserror::Error;

/// Why a record could not be written.
#[derive(Debug, Error)]
pub enum RecordError {
    #[error("{file}: cannot create: {source}")]
    Create {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: cannot write the MCAP record: {message}")]
    Mcap { file: PathBuf, message: String },
    #[error("{file}: the recording thread stopped: {message}")]
    Thread { file: PathBuf, message: String },
    #[error("the recorded action: {0}")]
    World(#[from] WorldError),
}
