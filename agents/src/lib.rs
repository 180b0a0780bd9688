//! The learner agents: SGIM-PB and its relatives (paper, sections 3 to 5), in one process.
//!
//! Map of the crate, one module per concept of the paper:
//! - [`memory`]: every record (each step of each action, each procedure carried out), indexed by
//!   kd-trees ([`index`]) per outcome space.
//! - [`inverse_model`]: M, with perf = d gamma^n and the recursive execution of procedures.
//! - [`strategy`]: autonomous action and procedure exploration, mimicry of action and procedural
//!   teachers.
//! - [`competence`]: competence, progress and interest with the strategy costs K.
//! - [`interest_map`]: regions, splits and the roulette-wheel choice of (region, strategy).
//! - [`learner`]: one learner's episodes (Algorithm 1), hindsight included.
//! - [`algorithm`]: RandomAction, IM-PB, SGIM-ACTS, SGIM-PB, Teachers, SGIM-TL, goal babbling, as
//!   configurations of the one learner.
//! - [`testbench`] and [`evaluation`]: the goals and the errors (coverage and execution modes).
//! - [`transfer`]: SGIM-TL's procedure datasets as MCAP files.
//! - [`run`] and [`experiment`]: a run's outputs (CSV, JSON) and experiments of many runs.
//! - [`checkpoint`]: a run's whole state in one file, written atomically, to resume it.
//! - [`record`]: a run recorded as MCAP (episodes, evaluations, interest map, teachers, 3D replay).

pub mod algorithm;
pub mod checkpoint;
pub mod competence;
pub mod evaluation;
pub mod experiment;
pub mod index;
pub mod interest_map;
pub mod inverse_model;
pub mod learner;
pub mod memory;
pub mod record;
pub mod run;
pub mod strategy;
pub mod testbench;
pub mod transfer;
