//! What a teacher is to a learner (paper, section 4.3): an expert of some outcome spaces that,
//! asked for a goal, demonstrates an action (action teacher) or a procedure (procedural teacher).
//!
//! Learners call teachers through [`Teacher`]; the in-process teachers live in the `teachers`
//! crate, and the fleet adds implementations that go through the network.

use crate::action::Action;
use crate::outcome::Space;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Action teachers demonstrate actions; procedural teachers demonstrate procedures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TeacherKind {
    Action,
    Procedure,
}

/// A procedure (paper, section 3.2): a pair of subgoals in a pair of outcome spaces. Carrying it out
/// means executing M(`subgoals[0]`) then M(`subgoals[1]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Procedure {
    pub spaces: [Space; 2],
    pub subgoals: [Vec<f64>; 2],
}

/// A demonstration, with the outcome it reaches in `space`.
#[derive(Debug, Clone, PartialEq)]
pub enum Demo {
    Action {
        space: Space,
        outcome: Vec<f64>,
        action: Action,
    },
    Procedure {
        space: Space,
        outcome: Vec<f64>,
        procedure: Procedure,
    },
}

impl Demo {
    pub fn space(&self) -> Space {
        match self {
            Demo::Action { space, .. } | Demo::Procedure { space, .. } => *space,
        }
    }

    pub fn outcome(&self) -> &[f64] {
        match self {
            Demo::Action { outcome, .. } | Demo::Procedure { outcome, .. } => outcome,
        }
    }
}

/// Who a teacher is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherInfo {
    pub name: String,
    pub kind: TeacherKind,
    /// The outcome spaces it is an expert of.
    pub domains: Vec<Space>,
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum TeacherError {
    #[error("teacher {teacher} does not teach {space}")]
    NotMyDomain { teacher: String, space: Space },
    #[error("goal for {space} has {got} values, expected {expected}")]
    GoalSize {
        space: Space,
        got: usize,
        expected: usize,
    },
    #[error("goal has a value that is not a finite number")]
    NotFinite,
    #[error("teacher {teacher} is unavailable: {reason}")]
    Unavailable { teacher: String, reason: String },
}

/// An expert that answers demonstration requests.
pub trait Teacher: Send + Sync {
    fn info(&self) -> &TeacherInfo;

    /// The demonstration for `goal` (a point of `space`): the demo of the teacher's repertoire whose
    /// outcome is closest to the goal, or the answer of its construction rule.
    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError>;

    /// Every demonstration of its repertoire; a construction-rule teacher lists a sample of its
    /// answers.
    fn repertoire(&self) -> Vec<Demo>;
}

/// Checks a request against a teacher's domains and the space's size: what every teacher does first.
pub fn check_request(info: &TeacherInfo, space: Space, goal: &[f64]) -> Result<(), TeacherError> {
    if !info.domains.contains(&space) {
        return Err(TeacherError::NotMyDomain {
            teacher: info.name.clone(),
            space,
        });
    }
    if goal.len() != space.dims() {
        return Err(TeacherError::GoalSize {
            space,
            got: goal.len(),
            expected: space.dims(),
        });
    }
    if !goal.iter().all(|v| v.is_finite()) {
        return Err(TeacherError::NotFinite);
    }
    Ok(())
}
