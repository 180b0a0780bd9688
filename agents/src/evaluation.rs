//! Evaluation (paper, section 4.4) in two modes:
//! - `coverage`, the paper's: the distance from each testbench goal to the nearest outcome of its
//!   space in the learner's memory, capped at d_thres (d_thres when the space holds nothing);
//! - `execution`: execute M(goal) from the reset state and measure the distance actually reached
//!   (what a user of the learned skill gets), on a sample of the testbench.
//!
//! Also what the final inverse model uses for each goal: the route (hierarchy) and action size.

use crate::inverse_model::Route;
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
    let errs: Vec<(Space, f64)> = goals
        .into_iter()
        .map(|g| {
            let e = learner
                .inverse(g.space, &g.values)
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

/// How the final inverse model reaches each goal, counted per (space, route) and per
/// (space, action size); goals M has nothing for are left out.
#[allow(clippy::type_complexity)]
pub fn routes<'a>(
    learner: &Learner,
    goals: impl IntoIterator<Item = &'a Goal>,
) -> (
    BTreeMap<(Space, Route), usize>,
    BTreeMap<(Space, usize), usize>,
) {
    let mut hierarchy = BTreeMap::new();
    let mut sizes = BTreeMap::new();
    for g in goals {
        if let Some(plan) = learner.inverse(g.space, &g.values) {
            *hierarchy.entry((g.space, plan.route)).or_default() += 1;
            *sizes.entry((g.space, plan.action.len())).or_default() += 1;
        }
    }
    (hierarchy, sizes)
}
