//! Mimicry of an action teacher (paper, section 3.3.1): the teacher's demonstrated action for
//! the goal, plus a little noise. A failed request falls back to autonomous action exploration.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use common::teacher::TeacherError;
use common::{Action, Space};

pub fn attempt(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
    x.mimic(space, goal)
}

/// A demonstrated action, made this learner's by noise; refused when its primitives are not
/// this robot's.
pub(super) fn imitate(x: &mut Explorer<'_>, action: &Action) -> Result<Attempt, LearnerError> {
    if action.dim() != x.world.primitive_dim() {
        let name = x.teacher.map_or("", |(_, n)| n).to_string();
        return Err(LearnerError::Teacher {
            teacher: name.clone(),
            source: TeacherError::Unavailable {
                teacher: name,
                reason: format!(
                    "demonstrated primitives of {} parameters, this robot's have {}",
                    action.dim(),
                    x.world.primitive_dim()
                ),
            },
        });
    }
    let noise = x.params.mimic_action_noise;
    Ok(Attempt::action(x.perturb_action(action.clone(), noise)))
}
