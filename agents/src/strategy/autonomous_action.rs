//! Goal-directed action optimisation (paper, section 3.3.1): a random action with probability
//! p_random, else a local regression on the k nearest actions of the length of M's best action
//! (neighbours of one length share a parameter vector's layout), or, with regression off, that
//! best action itself; then noise.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use crate::memory::Candidate;
use common::{Action, Space};
use rand::Rng;

pub fn attempt(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
    let memory = x.memory;
    // While every action has one length (goal babbling's single primitives), M's best is the
    // nearest action and the regression's neighbours are the k nearest: searched first, they
    // answer the nearest distance and M without another search (the same answers).
    let one_length = memory
        .one_action_length(space)
        .filter(|_| x.params.regression);
    let neighbours =
        one_length.map(|len| memory.nearest_actions_of_length(space, goal, len, x.params.k));
    let p_random = x.random_probability(memory.nearest_distance(space, goal));
    if x.rng.random::<f64>() < p_random {
        return Ok(Attempt::action(x.random_action(x.params.random_length_max)));
    }
    let Some(b) = memory.best_action(space, goal) else {
        return Ok(Attempt::action(x.random_action(x.params.random_length_max)));
    };
    let record = memory.record(b.id);
    let regressed = x.params.regression.then(|| {
        let same = match neighbours {
            Some(same) if one_length == Some(b.len) => same,
            _ => memory.nearest_actions_of_length(space, goal, b.len, x.params.k),
        };
        regress(x, space, goal, &same, memory.action_params_of(record))
    });
    let base = regressed
        .flatten()
        .unwrap_or_else(|| memory.action_of(record));
    let noise = x.params.action_noise;
    Ok(Attempt::action(x.perturb_action(base, noise)))
}

/// The action the neighbours (all of the length of `best`, M's best action's parameters)
/// predict at the goal around `best` ([`crate::regression`]), its parameters kept within
/// [-1, 1].
fn regress(
    x: &Explorer<'_>,
    space: Space,
    goal: &[f64],
    cands: &[Candidate],
    best: &[f64],
) -> Option<Action> {
    let memory = x.memory;
    let outputs = cands
        .iter()
        .map(|c| memory.action_params_of(memory.record(c.id)));
    let predicted = x.regress(space, goal, cands, outputs, best)?;
    let params = predicted
        .into_iter()
        .map(super::perturbation::clamp_unit)
        .collect();
    Action::new(x.world.primitive_dim(), params).ok()
}
