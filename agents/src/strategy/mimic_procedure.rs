//! Mimicry of a procedural teacher (paper, section 3.3.1): the teacher's demonstrated procedure
//! for the goal, its subgoals moved by a little noise, carried out through M. A failed request
//! falls back to autonomous action exploration.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use common::teacher::Procedure;
use common::Space;

pub fn attempt(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
    x.mimic(space, goal)
}

/// A demonstrated procedure, its subgoals made this learner's by noise, carried out.
pub(super) fn imitate(x: &mut Explorer<'_>, procedure: &Procedure) -> Attempt {
    let noise = x.params.mimic_procedure_noise;
    let noisy = x.perturb_procedure(procedure, noise);
    let action = x.carry_out(&noisy);
    Attempt {
        action,
        procedure: Some(noisy),
        teacher_failed: None,
        teacher_refused: false,
    }
}
