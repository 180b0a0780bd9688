//! The MCAP file itself: its schemas, channels and metadata, and the summary of what it holds.

use super::{messages, scene, LiveServer, RecordError};
use common::Space;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Bumped whenever a channel's message layout changes. 2: schemas that Foxglove's parser reads
/// (Foxglove's own for the 3D channels; no null, no array of arrays, maps keyed by space or
/// strategy declared), optional fields absent rather than null, primitives as
/// `{"parameters"}` objects and procedures as `{"subgoals": [{"space", "goal"}]}`.
pub const FORMAT_VERSION: u32 = 2;

/// What a finished record holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    pub path: PathBuf,
    pub bytes: u64,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    pub traced_episodes: usize,
    /// CPU time of the writer thread (Linux; `None` elsewhere): what recording costs a machine
    /// whose cores are all busy.
    pub writer_cpu_seconds: Option<f64>,
    /// Time the learner's thread spent handing items to the recorder, waits on a full queue
    /// included: what recording costs a run when a core is free for the writer.
    pub learner_seconds: f64,
}

/// This thread's CPU time from /proc (Linux), in seconds.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the command name (which may hold spaces) : state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux this project runs on.
    Some(ticks / 100.0)
}

fn mcap_err(file: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError::Mcap {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// One channel of the file: messages need its id and their count as their sequence number.
struct Channel {
    topic: &'static str,
    id: u16,
    written: u32,
    /// Its id on the live server, when there is one.
    live: Option<u32>,
}

/// The MCAP file and its channels: the one place that writes into a record.
pub(super) struct McapFile {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    path: PathBuf,
    channels: Vec<Channel>,
    /// The world's spaces, which the schemas of outcomes and errors declare.
    spaces: Vec<Space>,
    /// Reused for every message encoded here, so that writing allocates nothing.
    scratch: Vec<u8>,
    /// Where every channel and message also goes (`--live`): teed here, the one place every
    /// message of a record passes, so that the live view is the file's own bytes.
    live: Option<LiveServer>,
}

impl McapFile {
    /// Creates `path` with a channel per topic and the `sgim.run` metadata record, the format's
    /// version included. `/interest_map` is not among `topics`: its schema names the learner's
    /// strategies, so its channel is added by [`McapFile::add_interest_map`]. With `live`,
    /// every channel and message is also published there.
    pub(super) fn create(
        path: &Path,
        topics: &[&'static str],
        spaces: &[Space],
        mut metadata: BTreeMap<String, String>,
        live: Option<LiveServer>,
    ) -> Result<McapFile, RecordError> {
        metadata.insert("format".into(), FORMAT_VERSION.to_string());
        let file = std::fs::File::create(path).map_err(|source| RecordError::Create {
            file: path.to_path_buf(),
            source,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // One thread per record: zstd's own workers would take the cores the runs use.
            .compression_threads(0)
            .compression_level(1)
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "sgim.run".into(),
                metadata,
            })
            .map_err(|e| mcap_err(path, e))?;
        let mut file = McapFile {
            writer,
            path: path.to_path_buf(),
            channels: Vec::new(),
            spaces: spaces.to_vec(),
            scratch: Vec::with_capacity(4096),
            live,
        };
        for &topic in topics {
            file.add_channel(topic, &[])?;
        }
        Ok(file)
    }

    /// Adds the channel of `topic`, its schema made for the file's spaces and `strategies`.
    fn add_channel(
        &mut self,
        topic: &'static str,
        strategies: &[String],
    ) -> Result<(), RecordError> {
        let path = &self.path;
        let keys = messages::SchemaKeys {
            spaces: &self.spaces,
            strategies,
        };
        let (name, text) = match messages::schema(topic, keys) {
            Some((name, schema)) => (
                name,
                serde_json::to_vec(&schema).map_err(|e| mcap_err(path, e))?,
            ),
            None => {
                let (name, published) = scene::schema(topic)
                    .ok_or_else(|| mcap_err(path, format!("no schema for {topic}")))?;
                // Compact: the published files are indented, and each record repeats its
                // schemas in its summary.
                let v: serde_json::Value =
                    serde_json::from_str(published).map_err(|e| mcap_err(path, e))?;
                (name, serde_json::to_vec(&v).map_err(|e| mcap_err(path, e))?)
            }
        };
        let schema_id = self
            .writer
            .add_schema(name, "jsonschema", &text)
            .map_err(|e| mcap_err(path, e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| mcap_err(path, e))?;
        let live = self.live.as_ref().map(|l| l.advertise(topic, name, &text));
        self.channels.push(Channel {
            topic,
            id,
            written: 0,
            live,
        });
        Ok(())
    }

    /// Adds the `/interest_map` channel for the learner's `strategies`, once: its schema declares
    /// `mean_interest` with a property per strategy, so that a plot path names one.
    pub(super) fn add_interest_map(&mut self, strategies: &[String]) -> Result<(), RecordError> {
        if self
            .channels
            .iter()
            .any(|c| c.topic == messages::INTEREST_MAP)
        {
            return Ok(());
        }
        self.add_channel(messages::INTEREST_MAP, strategies)
    }

    /// Writes a message already encoded as JSON (a topic without a channel is skipped).
    pub(super) fn write_encoded(
        &mut self,
        topic: &str,
        t_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let Some(channel) = self.channels.iter_mut().find(|c| c.topic == topic) else {
            return Ok(());
        };
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel.id,
                    sequence: channel.written,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                data,
            )
            .map_err(|e| mcap_err(&self.path, e))?;
        channel.written += 1;
        if let (Some(live), Some(id)) = (&self.live, channel.live) {
            live.publish(id, t_ns, data);
        }
        Ok(())
    }

    /// Writes a message: coordinates to five decimals (`five_decimals`, the 3D channels), or
    /// every number in full (evaluations).
    pub(super) fn write<T: Serialize>(
        &mut self,
        topic: &str,
        t_ns: u64,
        msg: &T,
        five_decimals: bool,
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let encoded = if five_decimals {
            messages::to_writer(&mut buf, msg)
        } else {
            serde_json::to_writer(&mut buf, msg)
        };
        let r = encoded
            .map_err(|e| mcap_err(&self.path, e))
            .and_then(|()| self.write_encoded(topic, t_ns, &buf));
        self.scratch = buf;
        r
    }

    /// Closes the file. Called on the thread that wrote it, whose CPU time the summary holds.
    pub(super) fn finish(mut self, traced_episodes: usize) -> Result<RecordSummary, RecordError> {
        self.writer.finish().map_err(|e| mcap_err(&self.path, e))?;
        drop(self.writer);
        let bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(RecordSummary {
            path: self.path,
            bytes,
            messages: self
                .channels
                .iter()
                .map(|c| (c.topic.to_string(), c.written as u64))
                .collect(),
            traced_episodes,
            writer_cpu_seconds: thread_cpu_seconds(),
            learner_seconds: 0.0,
        })
    }
}
