//! The learner agent of SGIM-PB and its relatives (paper, sections 3 to 5), as a pure library:
//! no file system, no network, no encoding of files here. Running a learner (runs, experiments,
//! checkpoints, records, transfer files) is the `runner` crate's; the fleet's is `fleet`'s.
//!
//! Map of the crate, one module per concept of the paper:
//! - [`memory`]: every record (each step of each action, each procedure carried out), indexed by
//!   kd-trees ([`index`]) per outcome space.
//! - [`inverse_model`]: M, with perf = d gamma^n and the recursive execution of procedures.
//! - [`regression`]: the local regression of both autonomous strategies (LWLR on the k nearest).
//! - [`strategy`]: one file per kind of strategy (autonomous action and procedure exploration,
//!   mimicry of action and procedural teachers), each with the same entry point.
//! - [`competence`]: competence, progress and interest with the strategy costs K.
//! - [`interest_map`]: regions, splits and the roulette-wheel choice of (region, strategy), its
//!   wheel a [`sum_tree`] per space.
//! - [`layout`]: the depth-first layout both trees (the kd-trees, the interest map's) are given
//!   as they grow, so that a search reads neighbouring cache lines.
//! - [`learner`]: one learner's episodes (Algorithm 1: choose, build the action, execute it,
//!   learn from it), hindsight included.
//! - [`algorithm`]: RandomAction, IM-PB, SGIM-ACTS, SGIM-PB, Teachers, SGIM-TL, goal babbling, as
//!   configurations of the one learner.
//! - [`testbench`] and [`evaluation`]: the goals and the errors (coverage and execution modes).
//! - [`error`]: why a learner cannot be made, cannot go on, or cannot take a saved state.
//! - [`stats`]: the counters a learner keeps for its run's summary.
//!
//! The paper's vocabulary is re-exported here: `agents::Learner`, `agents::Memory`,
//! `agents::InterestMap`, ...

pub mod algorithm;
pub mod competence;
pub mod error;
pub mod evaluation;
pub mod index;
pub mod interest_map;
pub mod inverse_model;
pub mod layout;
pub mod learner;
pub mod memory;
pub mod perf_index;
pub mod regression;
pub mod stats;
pub mod strategy;
pub mod sum_tree;
pub mod testbench;

pub use algorithm::{AlgorithmConfig, LearnerParams};
pub use error::{LearnerError, StateError, StrategyError};
pub use evaluation::MeanErrors;
pub use interest_map::InterestMap;
pub use inverse_model::{inverse, Plan, Route};
pub use learner::{EpisodeReport, Learner, LearnerState};
pub use memory::{Memory, ProcedureRecord};
pub use stats::LearnerStats;
pub use strategy::{Strategy, StrategyKind};
pub use testbench::{Goal, Testbench, TestbenchError};
