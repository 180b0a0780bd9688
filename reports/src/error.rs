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
    #[error("{dir}: not a shard of an experiment (no `shard` in its summary.json: made without `sgim experiment --shard`); several folders are read together only as the shards of one experiment")]
    NotAShard { dir: PathBuf },
    #[error("{dir} and {other}: {message}")]
    Shards {
        dir: PathBuf,
        other: PathBuf,
        message: String,
    },
    #[error("shards of {count}: {missing} missing (given: {given}); report every shard's folder")]
    MissingShards {
        count: usize,
        missing: String,
        given: String,
    },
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
