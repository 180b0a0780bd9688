//! Procedural teachers (paper, section 4.3; docs/design.md#teachers): experts of one outcome space
//! that answer a goal with a procedure, a pair of subgoals in simpler spaces, which the learner
//! carries out with its own inverse model.
//!
//! Construction rules (simulation and left-arm setups):
//! - ProceduralTeacher1, Omega1 -> (Omega0, Omega0): touch the blue object's initial place, then
//!   the goal. ProceduralTeacher2: the same for green.
//! - ProceduralTeacher3, Omega3 -> (Omega1, Omega2): the goal's two halves.
//! - ProceduralTeacher4, Omega4 -> (Omega1, Omega2): object positions that make that sound (the
//!   sound formulas inverted, [`Placements::invert_sound`]).
//!
//! A place the arm cannot reach, or that breaks the table's rules (blue overlapping green's
//! start, green overlapping blue), is answered with the nearest place that works (among the
//! reach map's nodes and the goal's projections onto the forbidden disks' edges). A sound is
//! answered exactly with reachable positions when it can be, else exactly with positions merely
//! on the table, else with the reachable positions whose sound is nearest. Either way the demo's
//! outcome is what the procedure reaches when its subgoals are, so a learner can tell.
//!
//! Limited repertoire (physical setup, `demos = N` and `from = "ActionTeacherK"`): the subgoals
//! reached by that action teacher's demos' primitives: for Omega1 and Omega2 the two touches as
//! Omega0 subgoals, for Omega3 and Omega4 the blue and green positions reached. The answer is
//! the demo whose outcome is nearest to the goal. With `demos = N` and no `from`, the repertoire
//! is the rule's answers to N seeded goals.

use crate::action::{parse_domains, teacher_seed, ActionTeacher, Workspace};
use crate::error::BuildError;
use crate::placement::Placements;
use common::outcome::Bounds;
use common::setup::TeacherSpec;
use common::teacher::{check_request, Demo, Procedure, Teacher, TeacherInfo, TeacherKind};
use common::{Rng, Space, World};
use rand::Rng as _;

/// Answers listed by `repertoire()` of a construction-rule teacher, per domain.
pub const SAMPLE_SIZE: usize = 20;

/// How a procedural teacher answers.
#[derive(Debug, Clone)]
enum Answers {
    /// By its construction rule, on the fly.
    Rule(Box<Placements>),
    /// From a fixed list of demos, the nearest.
    Limited(Vec<Demo>),
}

/// A procedural teacher.
#[derive(Debug, Clone)]
pub struct ProceduralTeacher {
    info: TeacherInfo,
    bounds: Vec<(Space, Bounds)>,
    answers: Answers,
    /// What `repertoire()` lists.
    sample: Vec<Demo>,
}

impl ProceduralTeacher {
    /// Builds the teacher of `spec`. `action_teachers` are the setup's action teachers, for a
    /// limited repertoire (`from`).
    pub fn build_in(
        ws: &Workspace<'_>,
        spec: &TeacherSpec,
        action_teachers: &[(&str, &ActionTeacher)],
    ) -> Result<ProceduralTeacher, BuildError> {
        let name = spec.name.clone();
        let world = ws.world();
        let domains = ProceduralTeacher::check(world, spec)?;
        let bounds: Vec<(Space, Bounds)> = domains.iter().map(|s| (*s, world.bounds(*s))).collect();
        let seed = teacher_seed(spec);
        let mut placements = Placements::new(world.table(), ws.targets().clone(), 0.0);
        if domains.contains(&Space::Omega4) {
            placements = placements.with_sound_pool(seed);
        }
        let info = TeacherInfo {
            name: name.clone(),
            kind: TeacherKind::Procedure,
            domains: domains.clone(),
        };
        let mut teacher = ProceduralTeacher {
            info,
            bounds,
            answers: Answers::Rule(Box::new(placements)),
            sample: Vec::new(),
        };
        let mut rng = common::seeded_rng(seed);
        match (&spec.from, spec.demos) {
            (Some(from), demos) => {
                let source = action_teachers
                    .iter()
                    .find(|(n, _)| *n == from.as_str())
                    .map(|(_, t)| *t)
                    .ok_or_else(|| BuildError::UnknownSource {
                        teacher: name.clone(),
                        from: from.clone(),
                    })?;
                let mut list = Vec::new();
                for s in &domains {
                    let from_demos = subgoal_demos(source, *s);
                    if from_demos.is_empty() {
                        return Err(BuildError::SourceDomain {
                            teacher: name.clone(),
                            from: from.clone(),
                            space: *s,
                        });
                    }
                    let wanted = demos.unwrap_or(from_demos.len());
                    if from_demos.len() < wanted {
                        return Err(BuildError::SourceTooSmall {
                            teacher: name.clone(),
                            from: from.clone(),
                            space: *s,
                            available: from_demos.len(),
                            wanted,
                        });
                    }
                    list.extend(from_demos.into_iter().take(wanted));
                }
                teacher.sample = list.clone();
                teacher.answers = Answers::Limited(list);
            }
            (None, Some(n)) => {
                let list = teacher.sample_answers(n, &mut rng);
                teacher.sample = list.clone();
                teacher.answers = Answers::Limited(list);
            }
            (None, None) => {
                teacher.sample = teacher.sample_answers(SAMPLE_SIZE, &mut rng);
            }
        }
        Ok(teacher)
    }

    /// Checks a spec for a procedural teacher (cheap: what [`crate::build_all`] does for every
    /// teacher before building any), returning its domains.
    pub fn check(world: &World, spec: &TeacherSpec) -> Result<Vec<Space>, BuildError> {
        let domains = parse_domains(spec)?;
        for s in &domains {
            if matches!(s, Space::Omega0 | Space::Omega5) {
                return Err(BuildError::UnsupportedDomain {
                    teacher: spec.name.clone(),
                    kind: "procedural",
                    space: *s,
                });
            }
            if world.table().objects.len() != 2 {
                return Err(BuildError::NoObjects {
                    teacher: spec.name.clone(),
                    space: *s,
                });
            }
        }
        Ok(domains)
    }

    /// Whether it answers by its construction rule (else from a limited repertoire).
    pub fn is_rule(&self) -> bool {
        matches!(self.answers, Answers::Rule(_))
    }

    /// The rule's answers to `n` goals per domain, uniform within each space's bounds.
    fn sample_answers(&self, n: usize, rng: &mut Rng) -> Vec<Demo> {
        let mut out = Vec::new();
        for (s, b) in &self.bounds {
            for _ in 0..n {
                let goal: Vec<f64> = (0..s.dims())
                    .map(|i| rng.random_range(b.low[i]..=b.high[i]))
                    .collect();
                if let Ok(d) = self.rule(*s, &goal) {
                    out.push(d);
                }
            }
        }
        out
    }

    /// The construction rule's answer (goal already checked).
    fn rule(&self, space: Space, goal: &[f64]) -> Result<Demo, common::teacher::TeacherError> {
        let Answers::Rule(p) = &self.answers else {
            return Err(self.unavailable("it has no construction rule"));
        };
        let infeasible = || self.unavailable("no feasible place on the table");
        let start = |i: usize| {
            p.start(i)
                .ok_or_else(|| self.unavailable("the table has no objects"))
        };
        let (procedure, outcome) = match space {
            Space::Omega1 | Space::Omega2 => {
                let i = if space == Space::Omega1 { 0 } else { 1 };
                let g = p
                    .project([goal[0], goal[1]], &[start(1 - i)?])
                    .ok_or_else(infeasible)?;
                (
                    Procedure {
                        spaces: [Space::Omega0, Space::Omega0],
                        subgoals: [start(i)?.to_vec(), g.to_vec()],
                    },
                    g.to_vec(),
                )
            }
            Space::Omega3 => {
                let b = p
                    .project([goal[0], goal[1]], &[start(1)?])
                    .ok_or_else(infeasible)?;
                let g = p.project([goal[2], goal[3]], &[b]).ok_or_else(infeasible)?;
                (
                    Procedure {
                        spaces: [Space::Omega1, Space::Omega2],
                        subgoals: [b.to_vec(), g.to_vec()],
                    },
                    vec![b[0], b[1], g[0], g[1]],
                )
            }
            Space::Omega4 => {
                let (b, g, _) = p
                    .invert_sound([goal[0], goal[1], goal[2]])
                    .ok_or_else(infeasible)?;
                (
                    Procedure {
                        spaces: [Space::Omega1, Space::Omega2],
                        subgoals: [b.to_vec(), g.to_vec()],
                    },
                    p.table().burst_sound(b, g).to_vec(),
                )
            }
            Space::Omega0 | Space::Omega5 => {
                return Err(common::teacher::TeacherError::NotMyDomain {
                    teacher: self.info.name.clone(),
                    space,
                })
            }
        };
        Ok(Demo::Procedure {
            space,
            outcome,
            procedure,
        })
    }

    fn unavailable(&self, reason: &str) -> common::teacher::TeacherError {
        common::teacher::TeacherError::Unavailable {
            teacher: self.info.name.clone(),
            reason: reason.to_string(),
        }
    }
}

/// The procedures that an action teacher's demos carry out, for `space`: for Omega1 and Omega2,
/// the last two touches (pick, place) as Omega0 subgoals; for Omega3 and Omega4, the blue and
/// green positions reached as Omega1 and Omega2 subgoals. Each with the demo's outcome.
pub fn subgoal_demos(source: &ActionTeacher, space: Space) -> Vec<Demo> {
    let mut out = Vec::new();
    for d in source.demos() {
        let Some(outcome) = d.outcomes.get(space) else {
            continue;
        };
        let procedure = match space {
            Space::Omega1 | Space::Omega2 => {
                let k = d.steps.len();
                if k < 2 {
                    continue;
                }
                let touch = |i: usize| d.steps[i].get(Space::Omega0).map(|o| o.as_slice().to_vec());
                let (Some(a), Some(b)) = (touch(k - 2), touch(k - 1)) else {
                    continue;
                };
                Procedure {
                    spaces: [Space::Omega0, Space::Omega0],
                    subgoals: [a, b],
                }
            }
            Space::Omega3 | Space::Omega4 => {
                let pos = |s: Space| d.outcomes.get(s).map(|o| o.as_slice().to_vec());
                let (Some(a), Some(b)) = (pos(Space::Omega1), pos(Space::Omega2)) else {
                    continue;
                };
                Procedure {
                    spaces: [Space::Omega1, Space::Omega2],
                    subgoals: [a, b],
                }
            }
            Space::Omega0 | Space::Omega5 => continue,
        };
        out.push(Demo::Procedure {
            space,
            outcome: outcome.as_slice().to_vec(),
            procedure,
        });
    }
    out
}

impl Teacher for ProceduralTeacher {
    fn info(&self) -> &TeacherInfo {
        &self.info
    }

    fn demonstrate(
        &self,
        space: Space,
        goal: &[f64],
    ) -> Result<Demo, common::teacher::TeacherError> {
        check_request(&self.info, space, goal)?;
        match &self.answers {
            Answers::Rule(_) => self.rule(space, goal),
            Answers::Limited(list) => {
                let bounds = self
                    .bounds
                    .iter()
                    .find(|(s, _)| *s == space)
                    .map(|(_, b)| b)
                    .ok_or_else(|| self.unavailable("no bounds for the space"))?;
                list.iter()
                    .filter(|d| d.space() == space)
                    .min_by(|a, b| {
                        bounds
                            .distance(a.outcome(), goal)
                            .total_cmp(&bounds.distance(b.outcome(), goal))
                    })
                    .cloned()
                    .ok_or_else(|| self.unavailable("its repertoire is empty"))
            }
        }
    }

    fn repertoire(&self) -> Vec<Demo> {
        self.sample.clone()
    }
}
