//! Goal-directed procedure optimisation (paper, section 3.3.1): a random procedure with
//! probability p_random, else a local regression on the k nearest procedures of the pair of
//! spaces of the procedure of least perf (the learner's own records and, for SGIM-TL, the
//! transferred ones), or, with regression off, that procedure itself; then noise on the
//! subgoals, and carried out through M.

use super::{Attempt, Explorer};
use crate::error::LearnerError;
use crate::memory::{Memory, ProcedureRecord};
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
    // The procedure of least perf, and whether it is a transferred one.
    let chosen = match (own, tr) {
        (Some(a), Some(b)) if b.perf < a.perf => Some((b, true)),
        (Some(a), _) => Some((a, false)),
        (None, Some(b)) => Some((b, true)),
        (None, None) => None,
    };
    let Some((best, transferred)) = chosen else {
        return random_procedure(x);
    };
    let record = procedure_record(memory, best.id, transferred);
    let base = if x.params.regression {
        regress(x, space, goal, &record.procedure, transferred)
            .unwrap_or_else(|| record.procedure.clone())
    } else {
        record.procedure.clone()
    };
    let noise = x.params.procedure_noise;
    x.perturb_procedure(&base, noise)
}

/// The procedure the nearest ones of `best`'s pair of spaces (from the same source: own or
/// transferred) predict at the goal around `best` ([`crate::regression`]): their normalised
/// subgoals, one vector per procedure, regressed on their outcomes, kept within the bounds.
fn regress(
    x: &Explorer<'_>,
    space: Space,
    goal: &[f64],
    best: &Procedure,
    transferred: bool,
) -> Option<Procedure> {
    let memory = x.memory;
    let spaces = &best.spaces;
    let normalised = |p: &Procedure| -> Vec<f64> {
        spaces
            .iter()
            .zip(&p.subgoals)
            .flat_map(|(s, g)| memory.normalise(*s, g)[..s.dims()].to_vec())
            .collect()
    };
    let cands = memory.nearest_procedures_of_pair(space, goal, spaces, x.params.k, transferred);
    let subgoals: Vec<Vec<f64>> = cands
        .iter()
        .map(|c| normalised(&procedure_record(memory, c.id, transferred).procedure))
        .collect();
    let outputs = subgoals.iter().map(Vec::as_slice);
    let predicted = x.regress(space, goal, &cands, outputs, &normalised(best))?;
    let (first, second) = predicted.split_at(spaces[0].dims());
    let subgoal = |s: Space, n: &[f64]| -> Vec<f64> {
        let n: Vec<f64> = n.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        memory.bounds(s).denormalise(&n)[..s.dims()].to_vec()
    };
    Some(Procedure {
        spaces: *spaces,
        subgoals: [subgoal(spaces[0], first), subgoal(spaces[1], second)],
    })
}

/// Procedure record `id`, of the learner's own or of the transferred ones.
fn procedure_record(memory: &Memory, id: u32, transferred: bool) -> &ProcedureRecord {
    if transferred {
        memory.transferred_procedure(id)
    } else {
        memory.procedure(id)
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
