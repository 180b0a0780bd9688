//! Running SGIM learners: everything around the pure learner of the `agents` crate that touches
//! files, with no network (the fleet's transport is the `fleet` crate's).
//!
//! Map of the crate:
//! - [`run`]: one run, built with [`Run`] (a transferred dataset, a recorder, checkpoints, a
//!   checkpoint to resume, a hook, an output folder), the loop that `sgim run`, `sgim experiment`,
//!   the fleet agent and the physical agent all go through.
//! - [`context`]: what a run is given ([`RunContext`]), what it is ([`RunSpec`]) and the rows it
//!   accumulates ([`context::RunRows`]).
//! - [`outputs`]: what a run produced ([`RunOutput`]), its CSV files and summary.json.
//! - [`error`]: why a run failed ([`RunError`]).
//! - [`experiment`]: experiment files, algorithms x runs in parallel.
//! - [`checkpoint`]: a run's whole state in one file, written atomically, to resume it.
//! - [`record`]: a run recorded as MCAP (episodes, evaluations, interest map, teachers, 3D
//!   replay).
//! - [`transfer`]: SGIM-TL's procedure datasets as MCAP files.
//! - [`algorithm_file`]: an algorithm by name or from its file.
//! - [`pages`]: 2 MB pages for a process's memory only once it is large.

pub mod algorithm_file;
pub mod checkpoint;
pub mod context;
pub mod error;
pub mod experiment;
pub mod outputs;
pub mod pages;
pub mod record;
pub mod run;
pub mod transfer;

pub use checkpoint::{Checkpoint, CheckpointError};
pub use context::{ContextError, RunContext, RunSpec};
pub use error::RunError;
pub use experiment::{Experiment, ExperimentError};
pub use outputs::RunOutput;
pub use record::{RecordConfig, Recorder};
pub use run::{CheckpointConfig, CheckpointStats, Finished, Run, DEFAULT_CHECKPOINT_SHARE};
