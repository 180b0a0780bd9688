//! A run's record: `run.mcap` beside its CSV files, for looking at a learning run in Foxglove
//! rather than reading it.
//!
//! Channels (JSON messages, a jsonschema per channel, zstd chunks):
//! - `/episodes`: every episode's goal, space, strategy, teacher, primitives, procedure, every
//!   step's touch, effect and the outcomes it reached or changed, and what the action reached;
//! - `/evaluation`: the coverage and execution errors at every evaluation, overall and per space;
//! - `/interest_map`: a snapshot of the interest map at every evaluation (regions, their bounds
//!   and their interest per strategy);
//! - `/teachers/requests` and `/teachers/answers`: every demonstration request and its answer;
//! - for a YuMi setup, on a subset of the episodes ([`RecordConfig::trace_every`]), the 3D replay
//!   channels of [`scene`] (`/scene/arm`, `/scene/table`, `/tf`).
//!
//! Log times are simulated time: an episode takes one second, and an episode replayed in 3D
//! takes one DMP duration per primitive (1 s in the setups) plus a second, its trajectory
//! steps `dt` apart (0.01 s), so that Foxglove plays the replays at real speed. Times start at
//! 0 and never come from the clock: one seed gives one file.
//!
//! The learner's loop does no I/O here. [`Recorder`] encodes each episode's JSON into an
//! in-memory batch while the episode is still in the learner's cache, and hands full batches to
//! a writer thread that compresses, writes and replays the traced episodes in 3D (the designs
//! tried and their costs: docs/records.md). Teacher exchanges are caught by wrapping the run's
//! teachers ([`Recorder::teachers`]), so the learner knows nothing of the record.
//!
//! The folder, one concern a file, in the order an episode goes through them:
//! - `config`: [`RecordConfig`], whether and how runs are recorded;
//! - `error`: [`RecordError`];
//! - `recording_teacher`: the teacher wrapper that notes every demonstration request and answer;
//! - `recorder`: [`Recorder`], the learner's handle on a record, and [`RunMeta`];
//! - `encoder`: the learner's side, the simulated clock and each episode's encoding;
//! - `batch`: what the learner's side hands to the writer thread at once;
//! - `writer`: the writer thread, which writes batches and replays episodes in 3D;
//! - `mcap_file`: the MCAP file and its channels, and [`RecordSummary`];
//! - `snapshot`: the interest map as the `/interest_map` channel's message;
//! - [`live`]: [`LiveServer`], the record's messages served to Foxglove while the run learns;
//! - `action`: [`record_action`], one given action's record (`sgim record`);
//! - [`messages`] and [`scene`]: the channels' messages and schemas.

mod action;
mod batch;
mod config;
mod encoder;
mod error;
pub mod live;
mod mcap_file;
pub mod messages;
mod recorder;
mod recording_teacher;
pub mod scene;
mod snapshot;
mod writer;

pub use action::record_action;
pub use config::{RecordConfig, DEFAULT_TRACE_EVERY};
pub use error::RecordError;
pub use live::{LiveError, LiveServer, LiveStats};
pub use mcap_file::{RecordSummary, FORMAT_VERSION};
pub use recorder::{Recorder, RunMeta};
pub use snapshot::interest_map_snapshot;
