//! Whether and how runs are recorded.

use serde::{Deserialize, Serialize};

/// The 3D replay's default: one episode in 1,000 (25 of a 25,000-iteration run, 10 of each
/// quickstart run), so that replays stay a small part of a record (sizes: docs/records.md).
pub const DEFAULT_TRACE_EVERY: usize = 1000;

/// Whether and how runs are recorded: the `[record]` table of an experiment file, or the flags
/// `--no-record` and `--trace-every` of `sgim run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Write run.mcap in each run's folder.
    pub enabled: bool,
    /// The 3D replay channels for every Nth episode (iterations 0, N, 2N, ...); 0: none.
    pub trace_every: usize,
    /// Also publishes every message written to this live server (`--live`); never from a
    /// file: a server is a process's, not an experiment's.
    #[serde(skip)]
    pub live: Option<super::LiveServer>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            enabled: true,
            trace_every: DEFAULT_TRACE_EVERY,
            live: None,
        }
    }
}
