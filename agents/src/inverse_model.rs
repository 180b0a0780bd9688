//! The inverse model M (paper, section 3.2): for a goal, the better of the stored action of least
//! perf and the stored procedure of least perf (both exactly, over the whole memory of the
//! goal's space: [`crate::perf_index`]), the procedure's subgoals solved again by M, recursively
//! (bounded depth), and judged by the action it becomes now. The result is always a flat
//! sequence of primitives.

use crate::memory::{Candidate, Memory};
use common::{Action, Space};
use foldhash::HashMap;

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

/// The subgoals M has solved, for one state of the memory: a stored procedure's subgoals are
/// fixed, so M(subgoal) at a depth is the same plan for every goal whose search reaches that
/// procedure while nothing is stored. Solving the testbench, most goals reach the same few
/// procedures. A memory that has grown since empties it (it is keyed by the memory's size).
#[derive(Debug, Default)]
pub struct Solved {
    /// (episodes, procedures) stored when the plans below were made.
    stamp: (usize, usize),
    plans: HashMap<(u32, u8, usize), Option<Plan>>,
}

impl Solved {
    fn check(&mut self, memory: &Memory) {
        let stamp = (memory.episodes(), memory.procedures().len());
        if stamp != self.stamp {
            self.plans.clear();
            self.stamp = stamp;
        }
    }
}

/// M(goal): `None` when the memory holds nothing for the goal's space.
pub fn inverse(memory: &Memory, space: Space, goal: &[f64], max_depth: usize) -> Option<Plan> {
    inverse_solved(memory, space, goal, max_depth, &mut Solved::default())
}

/// M(goal), reusing and adding to the subgoals already solved.
pub fn inverse_solved(
    memory: &Memory,
    space: Space,
    goal: &[f64],
    max_depth: usize,
    solved: &mut Solved,
) -> Option<Plan> {
    solved.check(memory);
    let procedure = if max_depth > 0 {
        memory.best_procedure(space, goal)
    } else {
        None
    };
    inverse_with(memory, space, goal, max_depth, procedure, solved)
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
    solved: &mut Solved,
) -> (Option<Plan>, Option<(Space, Space)>) {
    solved.check(memory);
    let best = memory.best_procedure(space, goal);
    let chosen = best.map(|p| {
        let [s1, s2] = memory.procedure(p.id).procedure.spaces;
        (s1, s2)
    });
    let procedure = if max_depth > 0 { best } else { None };
    (
        inverse_with(memory, space, goal, max_depth, procedure, solved),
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
    solved: &mut Solved,
) -> Option<Plan> {
    let act = memory.best_action(space, goal).map(|a| Plan {
        action: memory.action_of(memory.record(a.id)),
        route: Route::Action,
        perf: a.perf,
    });
    let to_beat = act.as_ref().map(|a| a.perf);
    let procedure = procedure.and_then(|p| procedure_plan(memory, p, max_depth, to_beat, solved));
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
    solved: &mut Solved,
) -> Option<Plan> {
    let gamma = memory.gamma();
    if gamma >= 1.0 && to_beat.is_some_and(|b| p.distance * gamma * gamma >= b) {
        return None;
    }
    let rec = memory.procedure(p.id);
    let [s1, s2] = rec.procedure.spaces;
    let [g1, g2] = &rec.procedure.subgoals;
    let mut subgoal = |which: u8, s: Space, g: &[f64]| {
        let key = (p.id, which, depth - 1);
        if let Some(plan) = solved.plans.get(&key) {
            return plan.clone();
        }
        let plan = inverse_solved(memory, s, g, depth - 1, solved);
        solved.plans.insert(key, plan.clone());
        plan
    };
    let a1 = subgoal(0, s1, g1)?;
    let a2 = subgoal(1, s2, g2)?;
    let action = a1.action.concat(&a2.action);
    let perf = p.distance * gamma.powf(action.len() as f64);
    Some(Plan {
        action,
        route: Route::Procedure(s1, s2),
        perf,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Subgoals solved once answer every later goal as solving them again would, and a memory
    /// that has grown since is not answered from them.
    #[test]
    fn solved_subgoals_serve_as_solving_them_again() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../configs/setups/simulation.toml");
        let setup = common::Setup::load(&path).unwrap();
        let teachers = teachers::build_teachers(&setup).unwrap();
        let config = crate::AlgorithmConfig::shipped("SGIM-PB").unwrap();
        let mut l = crate::learner::Learner::new(setup.world().clone(), config, &teachers, None, 3)
            .unwrap();
        let bench = crate::testbench::Testbench::build(&setup, &[]).unwrap();
        let goals: Vec<_> = bench.goals.iter().step_by(40).collect();
        let same = |a: &Option<Plan>, b: &Option<Plan>| match (a, b) {
            (Some(a), Some(b)) => {
                a.action == b.action && a.route == b.route && a.perf.to_bits() == b.perf.to_bits()
            }
            (None, None) => true,
            _ => false,
        };
        let mut solved = Solved::default();
        let mut reused_plans = 0;
        for round in 0..3 {
            for _ in 0..600 {
                l.step().unwrap();
            }
            for g in &goals {
                let fresh = l.inverse(g.space, &g.values);
                let reused = l.inverse_solved(g.space, &g.values, &mut solved);
                assert!(same(&fresh, &reused), "round {round}, goal {:?}", g.values);
                let (planned, _) = l.inverse_and_procedure_space(g.space, &g.values, &mut solved);
                assert!(same(&fresh, &planned), "round {round}, goal {:?}", g.values);
            }
            // Every plan kept is M(subgoal) of the memory as it is now.
            let memory = l.memory();
            for (&(id, which, depth), plan) in &solved.plans {
                let rec = &memory.procedure(id).procedure;
                let (s, g) = (rec.spaces[which as usize], &rec.subgoals[which as usize]);
                assert!(
                    same(plan, &inverse(memory, s, g, depth)),
                    "round {round}: procedure {id}'s subgoal {which} at depth {depth}"
                );
            }
            reused_plans += solved.plans.len();
        }
        assert!(reused_plans > 100, "{reused_plans} subgoal plans kept");
    }
}
