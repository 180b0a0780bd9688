//! The inverse model M (paper, section 3.2): for a goal, the better of the stored action of least
//! perf and the stored procedure of least perf (both exactly, over the whole memory of the
//! goal's space: [`crate::perf_index`]), the procedure's subgoals solved again by M, recursively
//! (bounded depth), and judged by the action it becomes now. The result is always a flat
//! sequence of primitives.

use crate::memory::{Candidate, Memory};
use common::{Action, Space};

/// How M reached a goal at its top level: by an action, or by a procedure of a pair of spaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Route {
    Action,
    Procedure(Space, Space),
}

impl Route {
    /// As written in hierarchy.csv: `action` or `omegaI,omegaJ`.
    pub fn label(&self) -> String {
        match self {
            Route::Action => "action".into(),
            Route::Procedure(a, b) => format!("{a},{b}"),
        }
    }
}

/// M's answer: the action to execute and how it was found.
#[derive(Debug, Clone)]
pub struct Plan {
    pub action: Action,
    pub route: Route,
    /// perf of the stored candidate M chose.
    pub perf: f64,
}

/// M(goal): `None` when the memory holds nothing for the goal's space.
pub fn inverse(memory: &Memory, space: Space, goal: &[f64], max_depth: usize) -> Option<Plan> {
    let procedure = if max_depth > 0 {
        memory.best_procedure(space, goal)
    } else {
        None
    };
    inverse_with(memory, space, goal, max_depth, procedure)
}

/// M(goal), and the procedural space M's procedure search chooses for it: the pair of spaces of
/// the own procedure record of least perf (the paper's hierarchy measure, section 5.1.1), whether
/// or not M then prefers an action. One search of the procedures serves both: the evaluation of
/// routes asks them of every testbench goal.
pub fn inverse_and_procedure_space(
    memory: &Memory,
    space: Space,
    goal: &[f64],
    max_depth: usize,
) -> (Option<Plan>, Option<(Space, Space)>) {
    let best = memory.best_procedure(space, goal);
    let chosen = best.map(|p| {
        let [s1, s2] = memory.procedure(p.id).procedure.spaces;
        (s1, s2)
    });
    let procedure = if max_depth > 0 { best } else { None };
    (
        inverse_with(memory, space, goal, max_depth, procedure),
        chosen,
    )
}

/// M(goal) given the own procedure record of least perf for it (`None` at depth 0).
fn inverse_with(
    memory: &Memory,
    space: Space,
    goal: &[f64],
    max_depth: usize,
    procedure: Option<Candidate>,
) -> Option<Plan> {
    let act = memory.best_action(space, goal).map(|a| Plan {
        action: memory.action_of(memory.record(a.id)),
        route: Route::Action,
        perf: a.perf,
    });
    let procedure =
        procedure.and_then(|p| procedure_plan(memory, p, max_depth, act.as_ref().map(|a| a.perf)));
    match (act, procedure) {
        // On a tie the action: carrying a procedure out also stores the action it became, with
        // the same outcome and length, and that action replays exactly, while the procedure's
        // subgoals solved again may make another, never executed one. Measured (seed 1 and 2,
        // 25,000 iterations): ties to the procedure raised both errors
        // (docs/learner.md#departures-and-readings).
        (Some(a), Some(p)) => Some(if p.perf < a.perf { p } else { a }),
        (a, p) => a.or(p),
    }
}

/// The own procedure record of least perf `p`, its subgoals solved again by M (one level less),
/// as the action it becomes now: perf = d * gamma^n with the recorded distance d and the length
/// n of today's action (its subgoals' plans may be shorter or longer than when it was recorded).
/// Not solved when it cannot beat `to_beat` whatever it becomes: its action has at least one
/// primitive per subgoal, so its perf is at least d * gamma^2 (gamma >= 1), and the recursion,
/// M's costliest part, is skipped for most goals.
fn procedure_plan(
    memory: &Memory,
    p: Candidate,
    depth: usize,
    to_beat: Option<f64>,
) -> Option<Plan> {
    let gamma = memory.gamma();
    if gamma >= 1.0 && to_beat.is_some_and(|b| p.distance * gamma * gamma >= b) {
        return None;
    }
    let rec = memory.procedure(p.id);
    let [s1, s2] = rec.procedure.spaces;
    let [g1, g2] = &rec.procedure.subgoals;
    let a1 = inverse(memory, s1, g1, depth - 1)?;
    let a2 = inverse(memory, s2, g2, depth - 1)?;
    let action = a1.action.concat(&a2.action);
    let perf = p.distance * gamma.powf(action.len() as f64);
    Some(Plan {
        action,
        route: Route::Procedure(s1, s2),
        perf,
    })
}
