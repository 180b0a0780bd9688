//! Why a teacher could not be built. Every error names the teacher (the setup file's `name`), so
//! that a learner's start-up failure points at the `[[teachers]]` entry to fix.
//!
//! Errors of a request to a built teacher are `common::teacher::TeacherError`: they travel to
//! learners, in process or over the network.

use common::{Space, WorldError};
use thiserror::Error;

#[derive(Debug, Clone, Error, PartialEq)]
pub enum BuildError {
    #[error("teacher {teacher}: unknown outcome space `{name}`")]
    UnknownDomain { teacher: String, name: String },
    #[error("teacher {teacher}: no {kind} teacher can teach {space}")]
    UnsupportedDomain {
        teacher: String,
        kind: &'static str,
        space: Space,
    },
    #[error("teacher {teacher}: action teachers need a YuMi arm (the planar arm has no teachers)")]
    NeedsYumi { teacher: String },
    #[error("teacher {teacher}: {space} needs the table's two objects")]
    NoObjects { teacher: String, space: Space },
    #[error("teacher {teacher}: an action teacher needs `demos`, the size of its repertoire")]
    MissingDemos { teacher: String },
    #[error(
        "teacher {teacher}: {primitives} primitives per action, but {space} needs at least {needed}"
    )]
    TooFewPrimitives {
        teacher: String,
        space: Space,
        primitives: usize,
        needed: usize,
    },
    #[error(
        "teacher {teacher}: built {built} of its {wanted} demonstrations after trying {tried} \
         targets (too few reachable targets?)"
    )]
    NotEnoughDemos {
        teacher: String,
        built: usize,
        wanted: usize,
        tried: usize,
    },
    #[error("teacher {teacher}: `from = \"{from}\"` names no action teacher of this setup")]
    UnknownSource { teacher: String, from: String },
    #[error("teacher {teacher}: `from = \"{from}\"` does not teach {space}")]
    SourceDomain {
        teacher: String,
        from: String,
        space: Space,
    },
    #[error(
        "teacher {teacher}: {from} has {available} demonstrations for {space}, {wanted} wanted"
    )]
    SourceTooSmall {
        teacher: String,
        from: String,
        space: Space,
        available: usize,
        wanted: usize,
    },
    #[error("teacher {teacher}: a demonstration was refused by the world: {source}")]
    World {
        teacher: String,
        #[source]
        source: WorldError,
    },
}
