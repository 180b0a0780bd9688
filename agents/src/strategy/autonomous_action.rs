//! Goal-directed action optimisation (paper, section 3.3.1): a random action with probability
//! p_random, else a local regression on the k nearest actions of the length of M's best action
//! (or that best action itself), plus noise.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use crate::memory::Candidate;
use common::{Action, Space};
use nalgebra::{DMatrix, DVector};
use rand::Rng;

pub fn attempt(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
    let p_random = x.random_probability(x.memory.nearest_distance(space, goal));
    if x.rng.random::<f64>() < p_random {
        return Ok(Attempt::action(x.random_action(x.params.random_length_max)));
    }
    let memory = x.memory;
    let Some(b) = memory.best_action(space, goal) else {
        return Ok(Attempt::action(x.random_action(x.params.random_length_max)));
    };
    let same = memory.nearest_actions_of_length(space, goal, b.len, x.params.k);
    let base = if x.params.regression && same.len() > space.dims() + 1 {
        regress(x, space, goal, &same).unwrap_or_else(|| memory.action_of(memory.record(b.id)))
    } else {
        memory.action_of(memory.record(b.id))
    };
    let noise = x.params.action_noise;
    Ok(Attempt::action(x.perturb_action(&base, noise)))
}

/// Weighted linear regression from the neighbours' normalised outcomes to their parameters,
/// evaluated at the goal (weights 1 / (d + 0.01)).
fn regress(x: &Explorer<'_>, space: Space, goal: &[f64], cands: &[Candidate]) -> Option<Action> {
    let memory = x.memory;
    let d = space.dims();
    let rec0 = memory.record(cands[0].id);
    let a0 = memory.action_of(rec0);
    let (n, m) = (cands.len(), a0.params().len());
    let mut xs = DMatrix::<f64>::zeros(n, d + 1);
    let mut ys = DMatrix::<f64>::zeros(n, m);
    for (i, c) in cands.iter().enumerate() {
        let r = memory.record(c.id);
        let on = c.outcome;
        let w = (1.0 / (c.distance + 0.01)).sqrt();
        xs[(i, 0)] = w;
        for j in 0..d {
            xs[(i, j + 1)] = w * on[j];
        }
        let a = memory.action_of(r);
        for (k, v) in a.params().iter().enumerate() {
            ys[(i, k)] = w * v;
        }
    }
    // Ridge-regularised normal equations: neighbours often lie on a line.
    let xt = xs.transpose();
    let mut xtx = &xt * &xs;
    for j in 0..=d {
        xtx[(j, j)] += 1e-3;
    }
    let beta = xtx.cholesky()?.solve(&(&xt * &ys));
    let gn = memory.normalise(space, goal);
    let mut q = DVector::<f64>::zeros(d + 1);
    q[0] = 1.0;
    for j in 0..d {
        q[j + 1] = gn[j];
    }
    let pred = beta.transpose() * q;
    let params: Vec<f64> = pred
        .iter()
        .map(|v| {
            if v.is_finite() {
                super::perturbation::clamp_unit(*v)
            } else {
                0.0
            }
        })
        .collect();
    Action::new(a0.dim(), params).ok()
}
