//! Goal-directed procedure optimisation (paper, section 3.3.1): a random procedure with
//! probability p_random, else the best nearby procedure's subgoals plus noise (the learner's own
//! records and, for SGIM-TL, the transferred ones), carried out through M.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use common::teacher::Procedure;
use common::Space;
use rand::Rng;

pub fn attempt(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Result<Attempt, LearnerError> {
    let procedure = choose(x, space, goal);
    let action = x.carry_out(&procedure);
    Ok(Attempt {
        action,
        procedure: Some(procedure),
        teacher_failed: None,
        teacher_refused: false,
    })
}

fn choose(x: &mut Explorer<'_>, space: Space, goal: &[f64]) -> Procedure {
    let use_tr = x.use_transferred;
    let memory = x.memory;
    let p_random = x.random_probability(memory.nearest_procedure_distance(space, goal, use_tr));
    if x.rng.random::<f64>() < p_random {
        return random_procedure(x);
    }
    let own = memory.best_procedure(space, goal);
    let tr = if use_tr {
        memory.best_transferred(space, goal)
    } else {
        None
    };
    let chosen = match (own, tr) {
        (Some(a), Some(b)) if b.perf < a.perf => {
            Some(memory.transferred_procedure(b.id).procedure.clone())
        }
        (Some(a), _) => Some(memory.procedure(a.id).procedure.clone()),
        (None, Some(b)) => Some(memory.transferred_procedure(b.id).procedure.clone()),
        (None, None) => None,
    };
    match chosen {
        Some(pr) => {
            let noise = x.params.procedure_noise;
            x.perturb_procedure(&pr, noise)
        }
        None => random_procedure(x),
    }
}

/// Two spaces of the world drawn uniformly, and a subgoal uniform within each one's bounds.
fn random_procedure(x: &mut Explorer<'_>) -> Procedure {
    let spaces = x.world.spaces();
    let s1 = spaces[x.rng.random_range(0..spaces.len())];
    let s2 = spaces[x.rng.random_range(0..spaces.len())];
    let mut goal_in = |s: Space| -> Vec<f64> {
        let n: Vec<f64> = (0..s.dims())
            .map(|_| x.rng.random_range(0.0..1.0))
            .collect();
        x.world.bounds(s).denormalise(&n)[..s.dims()].to_vec()
    };
    let g1 = goal_in(s1);
    let g2 = goal_in(s2);
    Procedure {
        spaces: [s1, s2],
        subgoals: [g1, g2],
    }
}
