//! The inverse model M (paper, section 3.2): for a goal, the best of the stored action with the
//! lowest perf and the stored procedure with the lowest perf, whose subgoals are solved again by
//! M, recursively (bounded depth). The result is always a flat sequence of primitives.

use crate::memory::{best, Memory};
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
pub fn inverse(
    memory: &Memory,
    space: Space,
    goal: &[f64],
    k: usize,
    max_depth: usize,
) -> Option<Plan> {
    solve(memory, space, goal, k, max_depth)
}

fn solve(memory: &Memory, space: Space, goal: &[f64], k: usize, depth: usize) -> Option<Plan> {
    let act = best(&memory.nearest_actions(space, goal, k));
    let proc_ = if depth > 0 {
        best(&memory.nearest_procedures(space, goal, k))
    } else {
        None
    };
    // Ties go to the stored action: carrying out a procedure stores both its record and the
    // action it became, with the same outcome and length, and the stored action replays exactly
    // while the procedure's subgoals, solved again by today's memory, may land elsewhere.
    if let Some(p) = proc_ {
        if act.is_none_or(|a| p.perf < a.perf) {
            let rec = memory.procedure(p.id);
            let [s1, s2] = rec.procedure.spaces;
            let [g1, g2] = &rec.procedure.subgoals;
            if let (Some(a1), Some(a2)) = (
                solve(memory, s1, g1, k, depth - 1),
                solve(memory, s2, g2, k, depth - 1),
            ) {
                // The procedure's perf with the length of the action it becomes now (its
                // subgoals' plans may be shorter or longer than when it was recorded).
                let action = a1.action.concat(&a2.action);
                let perf = p.distance * memory.gamma().powf(action.len() as f64);
                if act.is_none_or(|a| perf < a.perf) {
                    return Some(Plan {
                        action,
                        route: Route::Procedure(s1, s2),
                        perf,
                    });
                }
            }
        }
    }
    act.map(|a| Plan {
        action: memory.action_of(memory.record(a.id)),
        route: Route::Action,
        perf: a.perf,
    })
}
