//! The dataset store: every learner's procedure records as they arrive, one MCAP file per
//! learner dataset (`STORE/LEARNER.mcap`, channel `/procedures`, one JSON message per record,
//! uncompressed chunks), and the answers to dataset queries.
//!
//! A dataset is always the prefix 0..n of its learner's records: a duplicate is skipped, a
//! record after a gap is refused and counted, and the broker's acknowledgement (DatasetAck)
//! tells the learner where to resend from.
//!
//! Durability: each batch is written as one MCAP chunk, flushed and fsynced (`sync_data`) before
//! it is acknowledged, so an acknowledged record survives a SIGKILL or a power cut. The file is
//! finished (summary, footer) when the broker stops. At start the store reads its folder back; a
//! file torn by a crash (a chunk half written, no footer) gives the records of its whole chunks,
//! and is rewritten into `LEARNER.mcap.tmp`, fsynced and renamed over the original (then the
//! folder fsynced), so that a crash during recovery loses nothing either.

use common::wire::{ProcedureRecordMsg, ProcedureRecords, MAX_FRAME_BYTES};
use common::Space;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const TOPIC: &str = "/procedures";
pub const FORMAT: &str = "sgim.fleet.dataset/1";
/// A record encodes to at most about 400 bytes: 2,000 keep a reply well below the frame limit.
pub const MAX_REPLY_RECORDS: usize = 2000;
const _: () = assert!(MAX_REPLY_RECORDS * 450 < MAX_FRAME_BYTES);

const SCHEMA: &str = r#"{"type":"object","properties":{"seq":{"type":"integer"},"spaces":{"type":"array","items":{"type":"string"}},"subgoals":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"len":{"type":"integer"},"outcomes":{"type":"array","items":{"type":"array"}}},"required":["seq","spaces","subgoals","len","outcomes"]}"#;

#[derive(Debug, Error)]
pub enum StoreError {
    #[error("{file}: {message}")]
    File { file: PathBuf, message: String },
}

fn file_err(file: &Path, e: impl std::fmt::Display) -> StoreError {
    StoreError::File {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// What the store did with a batch.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Appended {
    pub stored: u64,
    pub duplicates: u64,
    pub refused: u64,
}

struct DatasetFile {
    writer: mcap::Writer<BufWriter<File>>,
    /// The same file, to fsync it under the writer.
    sync: File,
    channel: u16,
}

/// One learner's dataset.
pub struct Dataset {
    pub learner: String,
    pub setup: String,
    pub records: Vec<ProcedureRecordMsg>,
    pub totals: Appended,
    path: PathBuf,
    file: Option<DatasetFile>,
}

impl Dataset {
    /// Creates the dataset's file at `at` (its path, or a temporary one to rename).
    fn open_file(&mut self, at: &Path) -> Result<(), StoreError> {
        let path = at;
        let f = File::create(path).map_err(|e| file_err(path, format!("cannot create: {e}")))?;
        let sync = f
            .try_clone()
            .map_err(|e| file_err(path, format!("cannot reopen: {e}")))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(None)
            .create(BufWriter::new(f))
            .map_err(|e| file_err(path, e))?;
        let schema = writer
            .add_schema("sgim.ProcedureRecord", "jsonschema", SCHEMA.as_bytes())
            .map_err(|e| file_err(path, e))?;
        let meta = BTreeMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("learner".to_string(), self.learner.clone()),
            ("setup".to_string(), self.setup.clone()),
        ]);
        let channel = writer
            .add_channel(schema, TOPIC, "json", &meta)
            .map_err(|e| file_err(path, e))?;
        self.file = Some(DatasetFile {
            writer,
            sync,
            channel,
        });
        Ok(())
    }

    fn write(&mut self, from: usize) -> Result<(), StoreError> {
        let path = self.path.clone();
        let f = self.file.as_mut().expect("the dataset's file is open");
        for r in &self.records[from..] {
            let data = serde_json::to_vec(r).map_err(|e| file_err(&path, e))?;
            f.writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: f.channel,
                        sequence: r.seq as u32,
                        log_time: r.seq,
                        publish_time: r.seq,
                    },
                    &data,
                )
                .map_err(|e| file_err(&path, e))?;
        }
        // The batch's chunk goes to the file and to the disk before it is acknowledged.
        f.writer.flush().map_err(|e| file_err(&path, e))?;
        f.sync.sync_data().map_err(|e| file_err(&path, e))
    }

    /// Appends a batch (records must continue the dataset), writing what it stores.
    pub fn append(&mut self, batch: ProcedureRecords) -> Result<Appended, StoreError> {
        let mut a = Appended::default();
        let from = self.records.len();
        for r in batch.records {
            let next = self.records.len() as u64;
            if r.seq < next {
                a.duplicates += 1;
            } else if r.seq > next {
                a.refused += 1;
            } else {
                self.records.push(r);
                a.stored += 1;
            }
        }
        if a.refused > 0 {
            tracing::warn!(
                "dataset {}: {} records after a gap refused (expected seq {})",
                self.learner,
                a.refused,
                self.records.len()
            );
        }
        if a.stored > 0 {
            self.write(from)?;
        }
        self.totals.stored += a.stored;
        self.totals.duplicates += a.duplicates;
        self.totals.refused += a.refused;
        Ok(a)
    }

    /// At most `max` records from `from_seq` on.
    pub fn batch(&self, from_seq: u64, max: usize) -> &[ProcedureRecordMsg] {
        let from = (from_seq as usize).min(self.records.len());
        let to = (from + max.min(MAX_REPLY_RECORDS)).min(self.records.len());
        &self.records[from..to]
    }

    /// Writes the file's indexes and footer.
    pub fn finish(&mut self) -> Result<(), StoreError> {
        if let Some(mut f) = self.file.take() {
            f.writer.finish().map_err(|e| file_err(&self.path, e))?;
        }
        Ok(())
    }
}

/// Flat coordinates of a space's outcomes, and the (learner id, record index) of each.
pub type SpacePoints = (Vec<f64>, Vec<(u32, u32)>);

/// Every learner's dataset, by learner name.
pub struct Store {
    dir: PathBuf,
    pub datasets: BTreeMap<String, Dataset>,
    /// Per outcome space, every stored outcome (flat coordinates) and (learner, record) it
    /// belongs to: what the live-transfer teacher searches.
    pub points: BTreeMap<Space, SpacePoints>,
    learner_ids: Vec<String>,
}

impl Store {
    /// The store of folder `dir`, read back from its files.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        std::fs::create_dir_all(dir).map_err(|e| file_err(dir, format!("cannot create: {e}")))?;
        let mut store = Store {
            dir: dir.to_path_buf(),
            datasets: BTreeMap::new(),
            points: BTreeMap::new(),
            learner_ids: Vec::new(),
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| file_err(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        // A temporary file is a recovery a crash interrupted: its original is still whole.
        for e in std::fs::read_dir(dir)
            .map_err(|e| file_err(dir, e))?
            .flatten()
        {
            if e.path().to_string_lossy().ends_with(".mcap.tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
        files.sort();
        for path in files {
            let (learner, setup, records) = read_dataset(&path)?;
            if store.datasets.contains_key(&learner) {
                return Err(file_err(&path, format!("a second dataset of {learner}")));
            }
            tracing::info!(
                "dataset {learner}: {} records from {}",
                records.len(),
                path.display()
            );
            let tmp = path.with_extension("mcap.tmp");
            store.create(&learner, &setup, &tmp)?;
            store.append(ProcedureRecords {
                learner: learner.clone(),
                setup,
                records,
            })?;
            let target = dir.join(format!("{learner}.mcap"));
            std::fs::rename(&tmp, &target).map_err(|e| file_err(&tmp, e))?;
            if target != path {
                std::fs::remove_file(&path).map_err(|e| file_err(&path, e))?;
            }
            sync_dir(dir)?;
        }
        Ok(store)
    }

    fn create(&mut self, learner: &str, setup: &str, at: &Path) -> Result<(), StoreError> {
        let mut d = Dataset {
            learner: learner.to_string(),
            setup: setup.to_string(),
            records: Vec::new(),
            totals: Appended::default(),
            path: self.dir.join(format!("{learner}.mcap")),
            file: None,
        };
        d.open_file(at)?;
        self.datasets.insert(learner.to_string(), d);
        self.learner_ids.push(learner.to_string());
        Ok(())
    }

    /// Appends a batch of a learner's records (its dataset is created by its first batch).
    pub fn append(&mut self, batch: ProcedureRecords) -> Result<Appended, StoreError> {
        let learner = batch.learner.clone();
        if !self.datasets.contains_key(&learner) {
            let path = self.dir.join(format!("{learner}.mcap"));
            self.create(&learner, &batch.setup, &path)?;
            sync_dir(&self.dir)?;
        }
        let id = self
            .learner_ids
            .iter()
            .position(|l| *l == learner)
            .unwrap_or(0) as u32;
        let d = self.datasets.get_mut(&learner).expect("inserted above");
        let from = d.records.len();
        let a = d.append(batch)?;
        for (i, r) in d.records[from..].iter().enumerate() {
            for (s, v) in &r.outcomes {
                let (coords, owners) = self.points.entry(*s).or_default();
                coords.extend_from_slice(v);
                owners.push((id, (from + i) as u32));
            }
        }
        Ok(a)
    }

    /// The learner a point's owner id stands for.
    pub fn learner(&self, id: u32) -> &str {
        &self.learner_ids[id as usize]
    }

    /// Finishes every file.
    pub fn finish(&mut self) -> Result<(), StoreError> {
        for d in self.datasets.values_mut() {
            d.finish()?;
        }
        Ok(())
    }
}

/// Makes a folder's entries (a new or renamed file) durable.
fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| file_err(dir, format!("cannot sync the folder: {e}")))
}

/// A dataset file's learner, setup and records, up to a tear if the file was not finished.
pub fn read_dataset(path: &Path) -> Result<(String, String, Vec<ProcedureRecordMsg>), StoreError> {
    let bytes = common::config::read_limited(path, common::config::MAX_DATASET_BYTES)
        .map_err(|e| file_err(path, format!("cannot read: {e}")))?;
    let mut learner = None;
    let mut setup = String::new();
    let mut records = Vec::new();
    // The mcap crate can panic on some corrupt files (found by the fuzz job): the records read
    // before are kept, like those before a tear.
    let parsed = common::panic_guard::parse_guarded(path, || {
        read_records(path, &bytes, &mut learner, &mut setup, &mut records)
    });
    match parsed {
        Ok(r) => r?,
        Err(why) => tracing::warn!(
            "{}: {why} after {} records: keeping those",
            path.display(),
            records.len()
        ),
    }
    let learner = match learner {
        Some(l) => l,
        None => path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
    };
    common::wire::keys::check_name(&learner).map_err(|e| file_err(path, e))?;
    // Validated like a message from the network.
    common::wire::Message::ProcedureRecords(ProcedureRecords {
        learner: learner.clone(),
        setup: setup.clone(),
        records: records.clone(),
    })
    .validate()
    .map_err(|e| file_err(path, e))?;
    Ok((learner, setup, records))
}

/// The records of a dataset file's bytes into `records`, up to a tear.
fn read_records(
    path: &Path,
    bytes: &[u8],
    learner: &mut Option<String>,
    setup: &mut String,
    records: &mut Vec<ProcedureRecordMsg>,
) -> Result<(), StoreError> {
    // Chunks unopened first: the store writes uncompressed ones, and mcap 0.26 may abort on a
    // corrupt compressed chunk. A tear ends the pass (the records before it are kept below).
    if let Ok(reader) = mcap::read::LinearReader::new(bytes) {
        for rec in reader {
            match rec {
                Ok(mcap::records::Record::Chunk { header, .. })
                    if !header.compression.is_empty() =>
                {
                    return Err(file_err(
                        path,
                        format!(
                            "a chunk is compressed ({}): datasets are uncompressed",
                            header.compression
                        ),
                    ))
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    let stream = mcap::MessageStream::new(bytes).map_err(|e| file_err(path, e))?;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!(
                    "{}: torn after {} records ({e}): keeping those",
                    path.display(),
                    records.len()
                );
                break;
            }
        };
        if m.channel.topic != TOPIC {
            continue;
        }
        if learner.is_none() {
            let meta = &m.channel.metadata;
            if meta.get("format").map(String::as_str) != Some(FORMAT) {
                return Err(file_err(path, format!("not a {FORMAT} file")));
            }
            *learner = meta.get("learner").cloned();
            *setup = meta.get("setup").cloned().unwrap_or_default();
        }
        let r: ProcedureRecordMsg = serde_json::from_slice(&m.data)
            .map_err(|e| file_err(path, format!("record {}: {e}", records.len())))?;
        records.push(r);
    }
    Ok(())
}
