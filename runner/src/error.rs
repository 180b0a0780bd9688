//! Why a run failed: its learner, its record, its checkpoint, or its files.

use crate::checkpoint::CheckpointError;
use crate::record::RecordError;
use agents::LearnerError;
use std::path::PathBuf;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Learner(#[from] LearnerError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("a run recorded into its folder needs a folder (Run::into_folder)")]
    RecordWithoutFolder,
}

impl From<common::DriverError> for RunError {
    fn from(e: common::DriverError) -> Self {
        RunError::Learner(e.into())
    }
}
