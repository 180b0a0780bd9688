//! The four kinds of exploration strategy (paper, section 3.3.1), and the strategies of one
//! learner: its autonomous ones and one mimicry strategy per teacher it may ask.

use crate::algorithm::{AlgorithmConfig, Autonomous};
use common::teacher::{Teacher, TeacherKind};
use common::Space;
use std::sync::Arc;
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrategyKind {
    AutonomousAction,
    AutonomousProcedure,
    /// Mimicry of the learner's teacher number `.0`.
    MimicAction(usize),
    MimicProcedure(usize),
}

/// One strategy of a learner: its name (as written in choices.csv), cost and the spaces it serves.
#[derive(Debug, Clone)]
pub struct Strategy {
    pub name: String,
    pub kind: StrategyKind,
    pub cost: f64,
    /// `None`: every space.
    pub domains: Option<Vec<Space>>,
}

impl Strategy {
    pub fn serves(&self, s: Space) -> bool {
        self.domains.as_ref().is_none_or(|d| d.contains(&s))
    }
}

#[derive(Debug, Error)]
pub enum StrategyError {
    #[error("algorithm {algorithm} asks for teacher `{name}`, which this setup does not have (it has: {have})")]
    UnknownTeacher {
        algorithm: String,
        name: String,
        have: String,
    },
}

/// The strategies and the teachers (by index) of a learner running `algorithm` with the setup's
/// `teachers`.
/// A learner's strategies, and the teachers its mimicry strategies ask (by index).
pub type StrategySet = (Vec<Strategy>, Vec<Arc<dyn Teacher>>);

pub fn strategies(
    algorithm: &AlgorithmConfig,
    teachers: &[Arc<dyn Teacher>],
) -> Result<StrategySet, StrategyError> {
    let c = &algorithm.params.costs;
    let mut out = Vec::new();
    for a in &algorithm.autonomous {
        out.push(match a {
            Autonomous::Action => Strategy {
                name: "autonomous_action".into(),
                kind: StrategyKind::AutonomousAction,
                cost: c.autonomous,
                domains: None,
            },
            Autonomous::Procedure => Strategy {
                name: "autonomous_procedure".into(),
                kind: StrategyKind::AutonomousProcedure,
                cost: c.autonomous,
                domains: None,
            },
        });
    }
    for name in &algorithm.teacher_names {
        if !teachers.iter().any(|t| &t.info().name == name) {
            return Err(StrategyError::UnknownTeacher {
                algorithm: algorithm.name.clone(),
                name: name.clone(),
                have: teachers
                    .iter()
                    .map(|t| t.info().name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
    }
    let mut chosen: Vec<Arc<dyn Teacher>> = Vec::new();
    for t in teachers {
        let info = t.info();
        if algorithm.teacher_kinds.contains(&info.kind)
            || algorithm.teacher_names.contains(&info.name)
        {
            let i = chosen.len();
            chosen.push(t.clone());
            out.push(Strategy {
                name: info.name.clone(),
                kind: match info.kind {
                    TeacherKind::Action => StrategyKind::MimicAction(i),
                    TeacherKind::Procedure => StrategyKind::MimicProcedure(i),
                },
                cost: match (algorithm.teacher_costs.get(&info.name), info.kind) {
                    (Some(c), _) => *c,
                    (None, TeacherKind::Action) => c.action_teacher,
                    (None, TeacherKind::Procedure) => c.procedure_teacher,
                },
                domains: Some(info.domains.clone()),
            });
        }
    }
    Ok((out, chosen))
}
