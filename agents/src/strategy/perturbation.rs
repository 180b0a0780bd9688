//! The noise around what a strategy reuses: Gaussian on an action's normalised parameters
//! (clamped to [-1, 1]) and on a procedure's normalised subgoals (clamped to [0, 1]).

use super::Explorer;
use common::teacher::Procedure;
use common::Action;
use rand_distr::{Distribution, Normal};

/// A parameter kept within the normalised range of primitives.
pub(crate) fn clamp_unit(v: f64) -> f64 {
    v.clamp(-1.0, 1.0)
}

impl Explorer<'_> {
    /// `action` with N(0, sigma) added to each parameter; itself when sigma is 0.
    pub(super) fn perturb_action(&mut self, action: Action, sigma: f64) -> Action {
        if sigma <= 0.0 {
            return action;
        }
        let n = Normal::new(0.0, sigma).expect("sigma is validated finite and > 0");
        action
            .map_params(|v| clamp_unit(v + n.sample(self.rng)))
            .expect("clamped parameters stay valid")
    }

    /// `procedure` with N(0, sigma) added to each normalised subgoal coordinate; itself when
    /// sigma is 0.
    pub(super) fn perturb_procedure(&mut self, procedure: &Procedure, sigma: f64) -> Procedure {
        let mut out = procedure.clone();
        if sigma <= 0.0 {
            return out;
        }
        let n = Normal::new(0.0, sigma).expect("sigma is validated finite and > 0");
        for (s, g) in out.spaces.iter().zip(out.subgoals.iter_mut()) {
            let b = self.world.bounds(*s);
            let mut gn = b.normalise(g);
            for v in gn[..s.dims()].iter_mut() {
                *v = (*v + n.sample(self.rng)).clamp(0.0, 1.0);
            }
            *g = b.denormalise(&gn)[..s.dims()].to_vec();
        }
        out
    }
}
