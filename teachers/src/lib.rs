//! The in-process teachers of SGIM-PB (paper, section 4.3; docs/design.md#teachers).
//!
//! A learner gets its teachers with [`build_teachers`] from a loaded setup, and talks to them
//! through `common::teacher::Teacher`. Every teacher is built from its `[[teachers]]` entry,
//! deterministically from its seed, in well under a second (nothing is cached on disk).
//!
//! Map of the crate:
//! - [`ik`]: damped least-squares inverse kinematics on the arm's URDF chain, and the reachable
//!   part of the table ([`ik::ReachMap`], [`reachable_table_points`]: also the testbench's).
//! - [`primitive`]: one primitive that touches a given table point from a given arm state (IK
//!   goals, then a local search in the simulator).
//! - [`placement`]: where the objects can go (the table's rules, the arm's reach) and the inverse
//!   of the burst sound.
//! - [`spread`]: farthest-point sampling, how repertoires cover their outcome spaces uniformly.
//! - [`action`]: action teachers, which build and check repertoires of whole actions.
//! - [`procedural`]: procedural teachers, by construction rule or from an action teacher's demos.
//! - [`error`]: why a teacher could not be built, naming it.

// `!(a < b)` is how input checks reject NaN along with wrong orders: keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod action;
pub mod error;
pub mod ik;
pub mod placement;
pub mod primitive;
pub mod procedural;
pub mod spread;

pub use action::{ActionDemo, ActionTeacher, Workspace};
pub use error::BuildError;
pub use ik::{reachable_table_points, ReachMap};
pub use procedural::ProceduralTeacher;

use common::teacher::{Teacher, TeacherKind};
use common::Setup;
use std::sync::Arc;

/// The teachers of a setup, built and typed: what [`build_teachers`] returns as trait objects,
/// for callers that want the action teachers' demos (their targets, their accuracy).
#[derive(Debug, Clone, Default)]
pub struct Teachers {
    /// In the setup file's order.
    pub all: Vec<Built>,
}

/// One built teacher.
#[derive(Debug, Clone)]
pub enum Built {
    Action(Arc<ActionTeacher>),
    Procedural(Arc<ProceduralTeacher>),
}

impl Built {
    pub fn as_teacher(&self) -> Arc<dyn Teacher> {
        match self {
            Built::Action(t) => t.clone(),
            Built::Procedural(t) => t.clone(),
        }
    }
}

/// Builds every teacher of `setup.config.teachers`, in the file's order (none for a setup
/// without teachers, such as the planar arm's). Action teachers first share one reach map and
/// touch planner; procedural teachers with `from` reuse the action teacher it names.
pub fn build_all(setup: &Setup) -> Result<Teachers, BuildError> {
    let specs = &setup.config.teachers;
    if specs.is_empty() {
        return Ok(Teachers::default());
    }
    // Cheap checks of every spec first: a mistake in the last entry fails at once.
    for spec in specs {
        match spec.kind {
            TeacherKind::Action => {
                action::ActionSpec::check(setup.world(), spec)?;
            }
            TeacherKind::Procedure => {
                ProceduralTeacher::check(setup.world(), spec)?;
            }
        }
    }
    let ws = Workspace::new(setup.world());
    let mut actions: Vec<(&str, Arc<ActionTeacher>)> = Vec::new();
    for spec in specs.iter().filter(|s| s.kind == TeacherKind::Action) {
        actions.push((&spec.name, Arc::new(ActionTeacher::build_in(&ws, spec)?)));
    }
    let refs: Vec<(&str, &ActionTeacher)> = actions.iter().map(|(n, t)| (*n, t.as_ref())).collect();
    let mut all = Vec::with_capacity(specs.len());
    for spec in specs {
        all.push(match spec.kind {
            TeacherKind::Action => {
                let t = actions
                    .iter()
                    .find(|(n, _)| *n == spec.name)
                    .map(|(_, t)| t.clone())
                    .ok_or_else(|| BuildError::UnknownSource {
                        teacher: spec.name.clone(),
                        from: spec.name.clone(),
                    })?;
                Built::Action(t)
            }
            TeacherKind::Procedure => {
                Built::Procedural(Arc::new(ProceduralTeacher::build_in(&ws, spec, &refs)?))
            }
        });
    }
    Ok(Teachers { all })
}

/// Every teacher of the setup, as the learner uses them.
pub fn build_teachers(setup: &Setup) -> Result<Vec<Arc<dyn Teacher>>, BuildError> {
    Ok(build_all(setup)?
        .all
        .iter()
        .map(Built::as_teacher)
        .collect())
}
