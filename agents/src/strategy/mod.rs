//! The four kinds of exploration strategy (paper, section 3.3.1), one file each, and the
//! strategies of one learner: its autonomous ones and one mimicry strategy per teacher it may ask.
//!
//! Every strategy file has the same entry point, `attempt(explorer, space, goal)`, which builds
//! the episode's [`Attempt`] (the action to execute, and the procedure behind it) from what the
//! [`Explorer`] lends it: the world, the memory (read only), the parameters, the random generator
//! and, for mimicry, the teacher to ask.
//! - [`autonomous_action`]: goal-directed action optimisation;
//! - [`autonomous_procedure`]: goal-directed procedure optimisation;
//! - [`mimic_action`]: mimicry of an action teacher;
//! - [`mimic_procedure`]: mimicry of a procedural teacher.
//!
//! What they share (random actions, carrying a procedure out through M) is [`Explorer`]'s, in
//! this file; the noise around a reused action or procedure is in [`perturbation`].

pub mod autonomous_action;
pub mod autonomous_procedure;
pub mod mimic_action;
pub mod mimic_procedure;
pub mod perturbation;

use crate::algorithm::{AlgorithmConfig, Autonomous, LearnerParams, TeacherOffer};
use crate::error::{LearnerError, StrategyError};
use crate::inverse_model::{inverse_solved, Solved};
use crate::memory::{Candidate, Memory};
use crate::regression::Sample;
use crate::stats::LearnerStats;
use common::teacher::{Demo, Procedure, Teacher, TeacherError, TeacherKind};
use common::{Action, Space, World};
use rand::Rng;
use std::sync::Arc;

/// What a strategy built for an episode.
#[derive(Debug, Clone)]
pub struct Attempt {
    pub action: Action,
    /// The procedure the action was carried out from, if it was.
    pub procedure: Option<Procedure>,
    /// The teacher whose request got no demonstration, when a mimicry strategy fell back to
    /// autonomous action exploration: what the fallback's episode teaches goes to autonomous
    /// action exploration, never to the teacher.
    pub teacher_failed: Option<String>,
    /// The teacher refused the request, the goal being outside its domain (docs/learner.md,
    /// "Teachers outside their domain"): the learner counts the teacher's strategy an episode of
    /// zero progress there, which is how it learns where each teacher pays. A teacher that
    /// failed (unreachable, a bad answer) is no such lesson: it earns nothing either way.
    pub teacher_refused: bool,
}

impl Attempt {
    fn action(action: Action) -> Attempt {
        Attempt {
            action,
            procedure: None,
            teacher_failed: None,
            teacher_refused: false,
        }
    }
}

/// What the learner lends a strategy for one episode.
pub struct Explorer<'a> {
    pub world: &'a World,
    pub memory: &'a Memory,
    pub params: &'a LearnerParams,
    pub rng: &'a mut common::Rng,
    /// Whether procedure exploration also reuses transferred procedures (SGIM-TL).
    pub use_transferred: bool,
    /// The teacher a mimicry strategy asks, and the strategy's name (for errors).
    pub teacher: Option<(&'a Arc<dyn Teacher>, &'a str)>,
    pub stats: &'a mut LearnerStats,
}

impl Explorer<'_> {
    /// The probability of exploring at random rather than around the nearest record:
    /// clamp(d_nn / p_random_distance, p_random_min, 1), 1 with no record.
    fn random_probability(&self, nearest: Option<f64>) -> f64 {
        nearest.map_or(1.0, |d| {
            (d / self.params.p_random_distance).clamp(self.params.p_random_min, 1.0)
        })
    }

    /// An action of 1..=max_len primitives, uniform in [-1, 1].
    fn random_action(&mut self, max_len: usize) -> Action {
        let dim = self.world.primitive_dim();
        let len = self.rng.random_range(1..=max_len.max(1));
        let params: Vec<f64> = (0..len * dim)
            .map(|_| self.rng.random_range(-1.0..=1.0))
            .collect();
        Action::new(dim, params).expect("random parameters are whole primitives within [-1, 1]")
    }

    /// Carries out a procedure: M(subgoal 1) then M(subgoal 2); a subgoal whose space holds
    /// nothing yet is tried with a random primitive.
    fn carry_out(&mut self, procedure: &Procedure) -> Action {
        let depth = self.params.max_depth.saturating_sub(1);
        let mut parts = Vec::with_capacity(2);
        // The two subgoals' searches often reach the same stored procedures.
        let mut solved = Solved::default();
        for (s, g) in procedure.spaces.iter().zip(&procedure.subgoals) {
            match inverse_solved(self.memory, *s, g, depth, &mut solved) {
                Some(plan) => parts.push(plan.action),
                None => parts.push(self.random_action(1)),
            }
        }
        parts[0].concat(&parts[1])
    }

    /// What the neighbours `cands` (normalised outcomes, with `outputs` what produced each) predict
    /// at `goal` around `base` ([`crate::regression`]): the local regression both autonomous
    /// strategies share.
    fn regress<'o>(
        &self,
        space: Space,
        goal: &[f64],
        cands: &[Candidate],
        outputs: impl Iterator<Item = &'o [f64]>,
        base: &[f64],
    ) -> Option<Vec<f64>> {
        let d = space.dims();
        let samples: Vec<Sample<'_>> = cands
            .iter()
            .zip(outputs)
            .map(|(c, o)| Sample {
                outcome: &c.outcome[..d],
                output: o,
            })
            .collect();
        let query = self.memory.normalise(space, goal);
        self.params.lwlr().predict(&samples, &query[..d], base)
    }

    /// A mimicry strategy's request to its teacher, counted; `Err(refused)` when it gave no
    /// demonstration, `refused` when the goal is outside the teacher's domain.
    fn ask_teacher(&mut self, space: Space, goal: &[f64]) -> Result<Demo, bool> {
        let (teacher, _) = self
            .teacher
            .expect("a mimicry strategy is given its teacher");
        let name = &teacher.info().name;
        *self.stats.teacher_requests.entry(name.clone()).or_default() += 1;
        match teacher.demonstrate(space, goal) {
            Ok(d) => Ok(d),
            Err(TeacherError::NotMyDomain { .. }) => {
                *self.stats.teacher_refusals.entry(name.clone()).or_default() += 1;
                Err(true)
            }
            Err(_) => {
                *self.stats.teacher_failures.entry(name.clone()).or_default() += 1;
                Err(false)
            }
        }
    }

    /// A mimicry strategy's episode: the teacher's demonstration imitated, or, when it gave
    /// none, autonomous action exploration with the teacher named so that it earns nothing.
    fn mimic(&mut self, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
        match self.ask_teacher(space, goal) {
            Ok(demo) => self.imitate(demo),
            Err(refused) => {
                let mut attempt = autonomous_action::attempt(self, space, goal)?;
                attempt.teacher_failed = self.teacher.map(|(t, _)| t.info().name.clone());
                attempt.teacher_refused = refused;
                Ok(attempt)
            }
        }
    }

    /// A demonstration, whatever the strategy that asked for it: an action is imitated, a
    /// procedure carried out.
    fn imitate(&mut self, demo: Demo) -> Result<Attempt, LearnerError> {
        match demo {
            Demo::Action { action, .. } => mimic_action::imitate(self, &action),
            Demo::Procedure { procedure, .. } => Ok(mimic_procedure::imitate(self, &procedure)),
        }
    }
}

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
                domains: match algorithm.teacher_offer {
                    TeacherOffer::EverySpace => None,
                    TeacherOffer::OwnDomain => Some(info.domains.clone()),
                },
            });
        }
    }
    Ok((out, chosen))
}
