//! The dataset store: every learner's procedure records as they arrive, one MCAP file per
//! learner dataset (`STORE/LEARNER.mcap`, channel `/procedures`, one JSON message per record,
//! uncompressed chunks), and the answers to dataset queries.
//!
//! A dataset is always the prefix 0..n of its learner's records: a duplicate is skipped, a
//! record after a gap is refused and counted, and the broker's acknowledgement (DatasetAck)
//! tells the learner where to resend from.
//!
//! A dataset is one run's: its file keeps the run's identity (`run` in the channel's metadata).
//! A batch of another run under the same learner name, or a record that repeats a stored
//! sequence number with other content, is refused whole ([`StoreError::Conflict`], counted in
//! `conflicts`): never taken for a duplicate, so a new run never passes off the old run's
//! records as its own. A file written before runs were named has an unknown run (empty):
//! only the content check applies to it.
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
    /// A batch refused whole: another run's, or contradicting a stored record.
    #[error("dataset {learner}: {message}")]
    Conflict { learner: String, message: String },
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
    /// Records of batches refused whole (another run's, or contradicting a stored record).
    pub conflicts: u64,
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
    /// The identity of the run whose records these are (empty: unknown, an older file).
    pub run: String,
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
            ("run".to_string(), self.run.clone()),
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

    /// Why the batch cannot be this dataset's, if it cannot: another run's, or a record with a
    /// stored sequence number and other content.
    fn conflict(&self, batch: &ProcedureRecords) -> Option<String> {
        if !self.run.is_empty() && batch.run != self.run {
            return Some(format!(
                "it holds the records of run `{}`, these are of run `{}`: start the broker on \
                 another folder, or give this learner another name",
                self.run, batch.run
            ));
        }
        batch.records.iter().find_map(|r| {
            let stored = self.records.get(r.seq as usize)?;
            (stored != r).then(|| {
                format!(
                    "record {} differs from the one stored under that number: another run's \
                     records under the same name (start the broker on another folder, or give \
                     this learner another name)",
                    r.seq
                )
            })
        })
    }

    /// Appends a batch (records must continue the dataset), writing what it stores; a batch
    /// that conflicts with the dataset is refused whole.
    pub fn append(&mut self, batch: ProcedureRecords) -> Result<Appended, StoreError> {
        if let Some(message) = self.conflict(&batch) {
            self.totals.conflicts += batch.records.len() as u64;
            return Err(StoreError::Conflict {
                learner: self.learner.clone(),
                message,
            });
        }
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
            let (learner, setup, run, records) = read_dataset(&path)?;
            if store.datasets.contains_key(&learner) {
                return Err(file_err(&path, format!("a second dataset of {learner}")));
            }
            tracing::info!(
                "dataset {learner}: {} records from {}",
                records.len(),
                path.display()
            );
            let tmp = path.with_extension("mcap.tmp");
            store.create(&learner, &setup, &run, &tmp)?;
            store.append(ProcedureRecords {
                learner: learner.clone(),
                setup,
                run,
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

    fn create(
        &mut self,
        learner: &str,
        setup: &str,
        run: &str,
        at: &Path,
    ) -> Result<(), StoreError> {
        let mut d = Dataset {
            learner: learner.to_string(),
            setup: setup.to_string(),
            run: run.to_string(),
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
            self.create(&learner, &batch.setup, &batch.run, &path)?;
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

/// A dataset file's learner, setup, run and records.
pub type DatasetContents = (String, String, String, Vec<ProcedureRecordMsg>);

/// A dataset file's learner, setup, run and records, up to a tear if the file was not finished.
pub fn read_dataset(path: &Path) -> Result<DatasetContents, StoreError> {
    let bytes = common::config::read_limited(path, common::config::MAX_DATASET_BYTES)
        .map_err(|e| file_err(path, format!("cannot read: {e}")))?;
    let mut learner = None;
    let mut setup = String::new();
    let mut run = String::new();
    let mut records = Vec::new();
    // The mcap crate can panic on some corrupt files (found by the fuzz job): the records read
    // before are kept, like those before a tear.
    let parsed = common::panic_guard::parse_guarded(path, || {
        read_records(
            path,
            &bytes,
            &mut learner,
            &mut setup,
            &mut run,
            &mut records,
        )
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
        run: run.clone(),
        records: records.clone(),
    })
    .validate()
    .map_err(|e| file_err(path, e))?;
    Ok((learner, setup, run, records))
}

/// The records of a dataset file's bytes into `records`, up to a tear.
fn read_records(
    path: &Path,
    bytes: &[u8],
    learner: &mut Option<String>,
    setup: &mut String,
    run: &mut String,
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
            *run = meta.get("run").cloned().unwrap_or_default();
        }
        let r: ProcedureRecordMsg = serde_json::from_slice(&m.data)
            .map_err(|e| file_err(path, format!("record {}: {e}", records.len())))?;
        records.push(r);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seq: u64, x: f64) -> ProcedureRecordMsg {
        ProcedureRecordMsg {
            seq,
            spaces: [Space::Omega0, Space::Omega0],
            subgoals: [vec![0.25, -0.1], vec![x, 0.2]],
            len: 2,
            outcomes: vec![(Space::Omega0, vec![x, 0.2])],
        }
    }

    fn batch(run: &str, records: Vec<ProcedureRecordMsg>) -> ProcedureRecords {
        ProcedureRecords {
            learner: "right".into(),
            setup: "simulation".into(),
            run: run.into(),
            records,
        }
    }

    fn folder(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sgim-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Issue 16, item 1: a broker started on a folder that holds an earlier run's dataset
    /// refuses the new run's records, and keeps the old ones as they were.
    #[test]
    fn another_run_under_the_same_name_is_refused_and_the_stored_run_kept() {
        let dir = folder("other-run");
        let mut s = Store::open(&dir).unwrap();
        s.append(batch("run A", vec![record(0, 0.3), record(1, 0.4)]))
            .unwrap();
        s.finish().unwrap();
        drop(s);
        let mut s = Store::open(&dir).unwrap();
        assert_eq!(s.datasets["right"].run, "run A");
        // The new run's records are the same numbers with other content.
        let e = s
            .append(batch(
                "run B",
                vec![record(0, 0.5), record(1, 0.6), record(2, 0.7)],
            ))
            .unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, StoreError::Conflict { .. }), "{text}");
        assert!(text.contains("run A") && text.contains("run B"), "{text}");
        let d = &s.datasets["right"];
        assert_eq!(d.records, [record(0, 0.3), record(1, 0.4)]);
        assert_eq!(d.totals.conflicts, 3);
        // The run that made it goes on as before: duplicates skipped, the next one stored.
        let a = s
            .append(batch("run A", vec![record(1, 0.4), record(2, 0.8)]))
            .unwrap();
        assert_eq!((a.stored, a.duplicates), (1, 1));
        s.finish().unwrap();
        let (_, _, run, on_disk) = read_dataset(&dir.join("right.mcap")).unwrap();
        assert_eq!(run, "run A");
        assert_eq!(on_disk, [record(0, 0.3), record(1, 0.4), record(2, 0.8)]);
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// A record that repeats a stored sequence number with other content is refused, never
    /// acknowledged as a duplicate, even when the dataset's run is unknown (an older file).
    #[test]
    fn a_repeated_number_with_other_content_is_refused_not_a_duplicate() {
        let dir = folder("conflict");
        let mut s = Store::open(&dir).unwrap();
        s.append(batch("", vec![record(0, 0.3)])).unwrap();
        let e = s
            .append(batch("anyone", vec![record(0, 0.9), record(1, 0.4)]))
            .unwrap_err();
        assert!(e.to_string().contains("record 0 differs"), "{e}");
        assert_eq!(s.datasets["right"].records, [record(0, 0.3)]);
        let a = s
            .append(batch("anyone", vec![record(0, 0.3), record(1, 0.4)]))
            .unwrap();
        assert_eq!((a.stored, a.duplicates), (1, 1));
        s.finish().unwrap();
        std::fs::remove_dir_all(dir).unwrap();
    }
}
