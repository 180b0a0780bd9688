//! SGIM-TL's transferred datasets: a run's procedure records as an MCAP file (one JSON message per
//! procedure on the channel `/procedures`, uncompressed chunks), written by
//! `sgim run --export-procedures` and read by `--transfer`. The channel's metadata names the setup, its spaces and its table, so that a
//! dataset from an incompatible setup is refused before any learning starts.

use agents::ProcedureRecord;
use common::panic_guard::parse_guarded;
use common::teacher::Procedure;
use common::{Outcome, Outcomes, Space, World};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const TOPIC: &str = "/procedures";
/// Bumped whenever the message layout changes.
pub const FORMAT_VERSION: u32 = 1;
/// Datasets are written with uncompressed chunks and only those are read: mcap 0.26 reserves a
/// compressed chunk's inner record lengths before checking them, so a corrupt length field in a
/// compressed chunk aborts the process for lack of memory (found by fuzzing). Uncompressed chunks
/// go through its length checks.
const COMPRESSION: Option<mcap::Compression> = None;

#[derive(Debug, Error)]
pub enum TransferError {
    #[error("{file}: {message}")]
    Io { file: PathBuf, message: String },
    #[error("{file}: not a readable MCAP file: {message}")]
    Mcap { file: PathBuf, message: String },
    #[error("{file}: message {index}: {message}")]
    Record {
        file: PathBuf,
        index: usize,
        message: String,
    },
    #[error("{file}: dataset of setup `{from}` does not fit this setup `{to}`: {message}")]
    Incompatible {
        file: PathBuf,
        from: String,
        to: String,
        message: String,
    },
    #[error("{file}: holds no procedure dataset (no {TOPIC} channel of format {FORMAT_VERSION})")]
    Empty { file: PathBuf },
}

/// One message of the dataset.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcedureMessage {
    pub spaces: [Space; 2],
    pub subgoals: [Vec<f64>; 2],
    /// Primitives of the action the procedure became.
    pub len: usize,
    /// Every outcome it reached, by space name.
    pub outcomes: BTreeMap<Space, Vec<f64>>,
}

const SCHEMA: &str = r#"{"type":"object","properties":{"spaces":{"type":"array","items":{"type":"string"}},"subgoals":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"len":{"type":"integer"},"outcomes":{"type":"object","additionalProperties":{"type":"array","items":{"type":"number"}}}},"required":["spaces","subgoals","len","outcomes"]}"#;

fn table_key(world: &World) -> String {
    let t = world.table();
    format!("{:?} {:?} {:?}", t.x, t.y, t.objects)
}

fn mcap_err(file: &Path, e: impl std::fmt::Display) -> TransferError {
    TransferError::Mcap {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes procedure records of a run of `setup_name` in `world`.
pub fn write(
    path: &Path,
    setup_name: &str,
    world: &World,
    records: &[ProcedureRecord],
) -> Result<(), TransferError> {
    let file = std::fs::File::create(path).map_err(|e| TransferError::Io {
        file: path.to_path_buf(),
        message: format!("cannot create: {e}"),
    })?;
    let mut w = mcap::WriteOptions::new()
        .compression(COMPRESSION)
        .create(BufWriter::new(file))
        .map_err(|e| mcap_err(path, e))?;
    let schema = w
        .add_schema("sgim.Procedure", "jsonschema", SCHEMA.as_bytes())
        .map_err(|e| mcap_err(path, e))?;
    let mut meta = BTreeMap::new();
    meta.insert("format".to_string(), FORMAT_VERSION.to_string());
    meta.insert("setup".to_string(), setup_name.to_string());
    meta.insert(
        "spaces".to_string(),
        world
            .spaces()
            .iter()
            .map(|s| s.name())
            .collect::<Vec<_>>()
            .join(","),
    );
    meta.insert("table".to_string(), table_key(world));
    let channel = w
        .add_channel(schema, TOPIC, "json", &meta)
        .map_err(|e| mcap_err(path, e))?;
    for (i, r) in records.iter().enumerate() {
        let msg = ProcedureMessage {
            spaces: r.procedure.spaces,
            subgoals: r.procedure.subgoals.clone(),
            len: r.len,
            outcomes: r
                .outcomes
                .iter()
                .map(|(s, o)| (s, o.as_slice().to_vec()))
                .collect(),
        };
        let data = serde_json::to_vec(&msg).map_err(|e| mcap_err(path, e))?;
        let t = i as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            },
            &data,
        )
        .map_err(|e| mcap_err(path, e))?;
    }
    w.finish().map_err(|e| mcap_err(path, e))?;
    Ok(())
}

/// Reads a dataset for a learner of `setup_name` in `world`, checking every record.
pub fn read(
    path: &Path,
    setup_name: &str,
    world: &World,
) -> Result<Vec<ProcedureRecord>, TransferError> {
    let bytes =
        common::config::read_limited(path, common::config::MAX_DATASET_BYTES).map_err(|e| {
            TransferError::Io {
                file: path.to_path_buf(),
                message: format!("cannot read: {e}"),
            }
        })?;
    // The mcap crate can panic on some corrupt files (an index out of range, found by the fuzz
    // job): such a file is refused like any other corrupt one.
    parse_guarded(path, || parse(path, setup_name, world, &bytes))
        .unwrap_or_else(|message| Err(mcap_err(path, message)))
}

fn parse(
    path: &Path,
    setup_name: &str,
    world: &World,
    bytes: &[u8],
) -> Result<Vec<ProcedureRecord>, TransferError> {
    // A first pass over the records, chunks unopened: only uncompressed chunks are read.
    for rec in mcap::read::LinearReader::new(bytes).map_err(|e| mcap_err(path, e))? {
        if let mcap::records::Record::Chunk { header, .. } = rec.map_err(|e| mcap_err(path, e))? {
            if !header.compression.is_empty() {
                return Err(mcap_err(
                    path,
                    format!(
                        "a chunk is compressed ({}): datasets are read uncompressed only",
                        header.compression
                    ),
                ));
            }
        }
    }
    let stream = mcap::MessageStream::new(bytes).map_err(|e| mcap_err(path, e))?;
    let mut out = Vec::new();
    let mut checked_channel = false;
    for (index, m) in stream.enumerate() {
        let m = m.map_err(|e| mcap_err(path, e))?;
        if m.channel.topic != TOPIC {
            continue;
        }
        if !checked_channel {
            let meta = &m.channel.metadata;
            let from = meta.get("setup").cloned().unwrap_or_default();
            let incompatible = |message: String| TransferError::Incompatible {
                file: path.to_path_buf(),
                from: from.clone(),
                to: setup_name.to_string(),
                message,
            };
            if meta.get("format").map(String::as_str) != Some(&FORMAT_VERSION.to_string()) {
                return Err(incompatible(format!(
                    "format {:?}, this program reads {FORMAT_VERSION}",
                    meta.get("format")
                )));
            }
            if meta.get("table") != Some(&table_key(world)) {
                return Err(incompatible(format!(
                    "another table (theirs {:?}, ours {})",
                    meta.get("table"),
                    table_key(world)
                )));
            }
            checked_channel = true;
        }
        let msg: ProcedureMessage =
            serde_json::from_slice(&m.data).map_err(|e| TransferError::Record {
                file: path.to_path_buf(),
                index,
                message: e.to_string(),
            })?;
        out.push(check(path, index, world, msg)?);
    }
    if !checked_channel {
        return Err(TransferError::Empty {
            file: path.to_path_buf(),
        });
    }
    Ok(out)
}

fn check(
    path: &Path,
    index: usize,
    world: &World,
    m: ProcedureMessage,
) -> Result<ProcedureRecord, TransferError> {
    let bad = |message: String| TransferError::Record {
        file: path.to_path_buf(),
        index,
        message,
    };
    let values_ok = |s: Space, v: &[f64], what: &str| -> Result<(), TransferError> {
        if !world.has_space(s) {
            return Err(bad(format!(
                "{what} is in {s}, which this setup does not have"
            )));
        }
        if v.len() != s.dims() {
            return Err(bad(format!(
                "{what} in {s} has {} values, {s} has {} dimensions",
                v.len(),
                s.dims()
            )));
        }
        if !v.iter().all(|x| x.is_finite()) {
            return Err(bad(format!(
                "{what} has a value that is not a finite number"
            )));
        }
        Ok(())
    };
    for (k, (s, g)) in m.spaces.iter().zip(&m.subgoals).enumerate() {
        values_ok(*s, g, &format!("subgoal {k}"))?;
    }
    if m.len == 0 || m.len > u32::MAX as usize {
        return Err(bad(format!(
            "a procedure's action has 1 to {} primitives, not {}",
            u32::MAX,
            m.len
        )));
    }
    let mut outcomes = Outcomes::default();
    for (s, v) in &m.outcomes {
        values_ok(*s, v, "an outcome")?;
        outcomes.set(*s, Some(Outcome::new(v)));
    }
    Ok(ProcedureRecord {
        procedure: Procedure {
            spaces: m.spaces,
            subgoals: m.subgoals,
        },
        len: m.len,
        outcomes,
    })
}
