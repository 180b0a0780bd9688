//! Evaluation (paper, section 4.4) in two modes:
//! - `coverage`, the paper's: the distance from each testbench goal to the nearest outcome of its
//!   space in the learner's memory, capped at d_thres (d_thres when the space holds nothing);
//! - `execution`: execute M(goal) from the reset state and measure the distance actually reached
//!   (what a user of the learned skill gets), on a sample of the testbench.
//!
//! Also what the final inverse model does with each goal: the procedural space its procedure
//! search chooses (the hierarchy), its route and its action's size.

use crate::inverse_model::{Route, Solved};
use crate::learner::Learner;
use crate::testbench::Goal;
use common::Space;
use std::collections::BTreeMap;

/// Mean errors: over every goal, and per space.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanErrors {
    pub all: f64,
    pub per_space: Vec<(Space, f64)>,
}

fn summarise(errors: &[(Space, f64)]) -> MeanErrors {
    let mut per: BTreeMap<Space, (f64, usize)> = BTreeMap::new();
    for (s, e) in errors {
        let x = per.entry(*s).or_default();
        x.0 += e;
        x.1 += 1;
    }
    let n = errors.len().max(1) as f64;
    MeanErrors {
        all: errors.iter().map(|e| e.1).sum::<f64>() / n,
        per_space: per
            .into_iter()
            .map(|(s, (sum, c))| (s, sum / c as f64))
            .collect(),
    }
}

/// The coverage error of every goal.
pub fn coverage<'a>(learner: &Learner, goals: impl IntoIterator<Item = &'a Goal>) -> MeanErrors {
    let d_thres = learner.config().params.d_thres;
    let errs: Vec<(Space, f64)> = goals
        .into_iter()
        .map(|g| {
            let d = learner.memory().nearest_distance(g.space, &g.values);
            (g.space, d.map_or(d_thres, |d| d.min(d_thres)))
        })
        .collect();
    summarise(&errs)
}

/// The execution error of every goal: M(goal) executed from the reset state, with `rng` for the
/// world's noise (kept apart from the learner's generator so that evaluating changes no run).
pub fn execution<'a>(
    learner: &Learner,
    goals: impl IntoIterator<Item = &'a Goal>,
    rng: &mut common::Rng,
) -> MeanErrors {
    let d_thres = learner.config().params.d_thres;
    let world = learner.world();
    let mut solved = Solved::default();
    let errs: Vec<(Space, f64)> = goals
        .into_iter()
        .map(|g| {
            let e = learner
                .inverse_solved(g.space, &g.values, &mut solved)
                .and_then(|plan| world.execute(&plan.action, rng).ok())
                .and_then(|ep| {
                    ep.final_outcomes()
                        .get(g.space)
                        .map(|o| world.bounds(g.space).distance(o.as_slice(), &g.values))
                })
                .map_or(d_thres, |d| d.min(d_thres));
            (g.space, e)
        })
        .collect();
    summarise(&errs)
}

/// What the final inverse model does with the testbench, goal by goal, counted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Routes {
    /// (space, procedural space M's procedure search chooses) -> goals; `None` when the memory
    /// holds no procedure for the space (the paper's hierarchy, section 5.1.1).
    pub hierarchy: BTreeMap<(Space, Option<(Space, Space)>), usize>,
    /// (space, how M reaches the goal: an action, or a procedure of a pair) -> goals.
    pub routes: BTreeMap<(Space, Route), usize>,
    /// (space, primitives of M's action) -> goals.
    pub sizes: BTreeMap<(Space, usize), usize>,
}

/// Every testbench goal through the final inverse model: the procedural space its procedure
/// search chooses, whether M then reaches the goal through a procedure or by an action, and the
/// action's size. Goals M has nothing for count in `hierarchy` only.
pub fn routes<'a>(learner: &Learner, goals: impl IntoIterator<Item = &'a Goal>) -> Routes {
    let mut out = Routes::default();
    let mut solved = Solved::default();
    for g in goals {
        let (plan, chosen) = learner.inverse_and_procedure_space(g.space, &g.values, &mut solved);
        *out.hierarchy.entry((g.space, chosen)).or_default() += 1;
        if let Some(plan) = plan {
            *out.routes.entry((g.space, plan.route)).or_default() += 1;
            *out.sizes.entry((g.space, plan.action.len())).or_default() += 1;
        }
    }
    out
}
