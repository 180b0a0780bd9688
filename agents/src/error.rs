//! Why a learner cannot be made or cannot go on: [`LearnerError`], [`StrategyError`] for the
//! strategies an algorithm asks of a setup, and [`StateError`] for a saved state (a checkpoint's)
//! that does not fit the learner it is restored into: every check of [`crate::Learner::restore`],
//! [`crate::Memory::restore`] and [`crate::InterestMap::restore`], so that a bad file is an error
//! that says what is wrong.

use common::driver::DriverError;
use common::teacher::TeacherError;
use common::{Space, WorldError};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StrategyError {
    #[error("algorithm {algorithm} asks for teacher `{name}`, which this setup does not have (it has: {have})")]
    UnknownTeacher {
        algorithm: String,
        name: String,
        have: String,
    },
}

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error(transparent)]
    Strategy(#[from] StrategyError),
    #[error("algorithm {0} needs a transferred procedure dataset")]
    TransferMissing(String),
    #[error("algorithm {0} does not use a transferred dataset (only SGIM-TL-like algorithms do)")]
    TransferUnused(String),
    #[error("the world refused an action: {0}")]
    World(#[from] WorldError),
    #[error("teacher {teacher}: {source}")]
    Teacher {
        teacher: String,
        #[source]
        source: TeacherError,
    },
    #[error("algorithm {0} has no strategy for any of this setup's spaces")]
    NoStrategy(String),
    #[error("robot driver: {0}")]
    Driver(DriverError),
}

/// A driver's world refusal is the world's (as when the learner called the world itself); any
/// other driver error is the driver's.
impl From<DriverError> for LearnerError {
    fn from(e: DriverError) -> Self {
        match e {
            DriverError::World(w) => LearnerError::World(w),
            other => LearnerError::Driver(other),
        }
    }
}

/// Why a saved learner state does not fit this learner.
#[derive(Debug, Error, PartialEq)]
pub enum StateError {
    #[error("it was given {saved} transferred procedures, this run {this}")]
    TransferredCount { saved: usize, this: usize },
    #[error(
        "episode {episode}'s primitives have {found} parameters, this robot's have {expected}"
    )]
    PrimitiveSize {
        episode: usize,
        found: usize,
        expected: usize,
    },
    #[error("episode {episode}: {source}")]
    Action {
        episode: usize,
        #[source]
        source: WorldError,
    },
    #[error("record {record} is step {step} of episode {episode}, which does not exist")]
    MissingStep {
        record: usize,
        step: u32,
        episode: u32,
    },
    #[error("{found} {what} indexes, {expected} expected")]
    IndexCount {
        what: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("the {what} index of {space} has {found} dimensions, {expected} expected")]
    IndexDims {
        what: &'static str,
        space: Space,
        found: usize,
        expected: usize,
    },
    #[error("the {what} index of {space} names a record beyond the {stored} stored")]
    IndexBeyond {
        what: &'static str,
        space: Space,
        stored: usize,
    },
    #[error("its strategies per space differ from this learner's")]
    Strategies,
    #[error("its window, split or uniform parameters differ from this learner's")]
    MapParameters,
    #[error("its spaces differ from this learner's")]
    Spaces,
    #[error("the interest map of {space}: {problem}")]
    Regions { space: Space, problem: &'static str },
}
