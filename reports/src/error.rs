//! What can go wrong making a report.

use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ReportError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}, line {line}: {message}")]
    Csv {
        file: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{dir}: holds no evaluation.csv: not the folder of a run or an experiment")]
    NotAResult { dir: PathBuf },
    #[error("{file}: cannot draw: {message}")]
    Draw { file: PathBuf, message: String },
    #[error("{file}: cannot write: {source}")]
    Write {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("the embedded font cannot be loaded")]
    Font,
}
