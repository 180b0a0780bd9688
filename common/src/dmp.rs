//! The paper's action primitive: one dynamic movement primitive (DMP) per joint, each with a goal
//! angle g and a single forcing weight w (one basis function, so the forcing term is f(s) = w s).
//!
//! tau v' = K (g - x) - D v + (g - x0) f(s);  tau x' = v;  tau s' = -alpha s.

use serde::{Deserialize, Serialize};

/// Constants shared by every primitive of an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpParams {
    /// Temporal scaling: the primitive's duration in seconds.
    #[serde(default = "DmpParams::default_tau")]
    pub tau: f64,
    /// Integration step in seconds.
    #[serde(default = "DmpParams::default_dt")]
    pub dt: f64,
    /// Spring constant K.
    #[serde(default = "DmpParams::default_k")]
    pub k: f64,
    /// Damping D; 2 sqrt(K) (critical damping) when absent.
    #[serde(default)]
    pub d: Option<f64>,
    /// Phase decay alpha.
    #[serde(default = "DmpParams::default_alpha")]
    pub alpha: f64,
}

impl Default for DmpParams {
    fn default() -> Self {
        DmpParams {
            tau: 1.0,
            dt: 0.01,
            k: 150.0,
            d: None,
            alpha: 4.0,
        }
    }
}

impl DmpParams {
    fn default_tau() -> f64 {
        1.0
    }
    fn default_dt() -> f64 {
        0.01
    }
    fn default_k() -> f64 {
        150.0
    }
    fn default_alpha() -> f64 {
        4.0
    }

    pub fn damping(&self) -> f64 {
        self.d.unwrap_or_else(|| 2.0 * self.k.sqrt())
    }

    /// Number of integration steps in one primitive (tau / dt, rounded).
    pub fn steps(&self) -> usize {
        ((self.tau / self.dt).round() as usize).max(1)
    }
}

/// The state of one joint's DMP during a primitive.
#[derive(Debug, Clone, Copy)]
pub struct Dmp {
    pub x: f64,
    pub v: f64,
    x0: f64,
    g: f64,
    w: f64,
}

/// Integrates a set of joint DMPs together, one per joint, sharing the phase s.
#[derive(Debug, Clone)]
pub struct DmpIntegrator {
    params: DmpParams,
    damping: f64,
    /// exp(-alpha dt / tau): the exact phase decay over one step.
    decay: f64,
    /// dt / tau, so that the inner loop multiplies instead of dividing.
    dt_tau: f64,
    s: f64,
}

impl DmpIntegrator {
    pub fn new(params: DmpParams) -> Self {
        DmpIntegrator {
            damping: params.damping(),
            decay: (-params.alpha * params.dt / params.tau).exp(),
            dt_tau: params.dt / params.tau,
            params,
            s: 1.0,
        }
    }

    /// Starts a primitive: phase back to 1.
    pub fn reset(&mut self) {
        self.s = 1.0;
    }

    pub fn params(&self) -> &DmpParams {
        &self.params
    }

    /// Advances every joint's DMP by one step dt (semi-implicit Euler; exact phase decay).
    #[inline]
    pub fn step(&mut self, dmps: &mut [Dmp]) {
        let p = &self.params;
        for j in dmps.iter_mut() {
            let f = j.w * self.s;
            // tau v' = K (g - x) - D v + (g - x0) f;  tau x' = v.
            j.v += (p.k * (j.g - j.x) - self.damping * j.v + (j.g - j.x0) * f) * self.dt_tau;
            j.x += j.v * self.dt_tau;
        }
        self.s *= self.decay;
    }
}

impl Dmp {
    /// A DMP from joint angle `x0` at rest towards goal `g` with forcing weight `w`.
    pub fn new(x0: f64, g: f64, w: f64) -> Self {
        Dmp {
            x: x0,
            v: 0.0,
            x0,
            g,
            w,
        }
    }

    pub fn goal(&self) -> f64 {
        self.g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_towards_goal_without_forcing() {
        let mut integ = DmpIntegrator::new(DmpParams::default());
        let mut d = [Dmp::new(0.0, 1.0, 0.0)];
        for _ in 0..integ.params().steps() {
            integ.step(&mut d);
        }
        assert!((d[0].x - 1.0).abs() < 0.01, "x = {}", d[0].x);
    }

    #[test]
    fn forcing_weight_shapes_the_path() {
        let params = DmpParams::default();
        let run = |w: f64| {
            let mut integ = DmpIntegrator::new(params);
            let mut d = [Dmp::new(0.0, 1.0, w)];
            let mut peak: f64 = 0.0;
            for _ in 0..params.steps() {
                integ.step(&mut d);
                peak = peak.max(d[0].x);
            }
            peak
        };
        assert!(run(100.0) > run(0.0) + 0.05);
    }
}
