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

/// How many joints one lane holds: four f64, two SSE2 registers. A primitive's per-joint
/// arithmetic is written lane by lane so that the compiler makes vector instructions of it; the
/// operations on each joint are the same, in the same order, as one joint at a time.
pub const LANES: usize = 4;

/// Four joints' values of one quantity.
pub type Lane = [f64; LANES];

/// The joints of `values` in lanes, the last padded with `pad`.
pub fn to_lanes(values: impl IntoIterator<Item = f64>, dof: usize, pad: f64) -> Vec<Lane> {
    let mut lanes = vec![[pad; LANES]; dof.div_ceil(LANES)];
    for (slot, v) in lanes.as_flattened_mut().iter_mut().zip(values) {
        *slot = v;
    }
    lanes
}

/// Four joints' speeds, and their constants for the primitive: where each started, its goal and
/// forcing weight, and its range (a joint that leaves it stops at the limit and loses its speed).
#[derive(Debug, Clone, Copy, Default)]
struct Joints {
    v: Lane,
    x0: Lane,
    g: Lane,
    w: Lane,
    lower: Lane,
    upper: Lane,
}

/// The DMPs of a primitive's joints, integrated together (they share the phase s), with the
/// positions of the step before kept for the caller.
#[derive(Debug, Clone)]
pub struct Dmps {
    k: f64,
    damping: f64,
    /// exp(-alpha dt / tau): the exact phase decay over one step.
    decay: f64,
    /// dt / tau, so that the inner loop multiplies instead of dividing.
    dt_tau: f64,
    s: f64,
    dof: usize,
    x: Vec<Lane>,
    prev_x: Vec<Lane>,
    joints: Vec<Joints>,
}

impl Dmps {
    /// Joint j's DMP from angle `x0[j]` at rest towards goal `g[j]` with forcing weight
    /// `w[j]`, kept within `[lower[j], upper[j]]`. The padding joints start, aim and stay at 0.
    pub fn new(
        params: &DmpParams,
        x0: &[f64],
        g: &[f64],
        w: &[f64],
        limits: &[(f64, f64)],
    ) -> Self {
        let dof = x0.len();
        let x = to_lanes(x0.iter().copied(), dof, 0.0);
        let mut joints = vec![Joints::default(); x.len()];
        let each = x0.iter().zip(g).zip(w).zip(limits);
        for (j, (((&x0, &g), &w), &(lower, upper))) in each.enumerate() {
            let (lane, l) = (&mut joints[j / LANES], j % LANES);
            (lane.x0[l], lane.g[l], lane.w[l]) = (x0, g, w);
            (lane.lower[l], lane.upper[l]) = (lower, upper);
        }
        Dmps {
            k: params.k,
            damping: params.damping(),
            decay: (-params.alpha * params.dt / params.tau).exp(),
            dt_tau: params.dt / params.tau,
            s: 1.0,
            dof,
            prev_x: x.clone(),
            x,
            joints,
        }
    }

    /// Advances every joint's DMP by one step dt (semi-implicit Euler; exact phase decay); a
    /// joint past a limit is put back on it, at rest.
    #[inline(always)]
    pub fn step(&mut self) {
        std::mem::swap(&mut self.x, &mut self.prev_x);
        let (k, damping, dt_tau, s) = (self.k, self.damping, self.dt_tau, self.s);
        for ((x, px), j) in self.x.iter_mut().zip(&self.prev_x).zip(&mut self.joints) {
            // Copies, so that the compiler sees that nothing aliases (and makes vector
            // instructions of the lanes).
            let (px, mut joint) = (*px, *j);
            let mut nx = [0.0; LANES];
            for l in 0..LANES {
                let f = joint.w[l] * s;
                // tau v' = K (g - x) - D v + (g - x0) f;  tau x' = v.
                let v = joint.v[l]
                    + (k * (joint.g[l] - px[l]) - damping * joint.v[l]
                        + (joint.g[l] - joint.x0[l]) * f)
                        * dt_tau;
                let x = px[l] + v * dt_tau;
                // Selects, not branches (vector instructions) nor min and max (which may differ
                // on a zero's sign): the clamp of a range whose lower end is not above the upper.
                let (lo, hi) = (joint.lower[l], joint.upper[l]);
                let (below, above) = (x < lo, x > hi);
                nx[l] = if below { lo } else { x };
                nx[l] = if above { hi } else { nx[l] };
                joint.v[l] = if below | above { 0.0 } else { v };
            }
            *x = nx;
            j.v = joint.v;
        }
        self.s *= self.decay;
    }

    /// The joints' positions, in lanes (the padding at 0).
    pub fn lanes(&self) -> &[Lane] {
        &self.x
    }

    /// Their positions the step before, in lanes.
    pub fn prev_lanes(&self) -> &[Lane] {
        &self.prev_x
    }

    /// The joints' positions.
    pub fn position(&self) -> &[f64] {
        &self.x.as_flattened()[..self.dof]
    }

    /// Their positions the step before.
    pub fn prev_position(&self) -> &[f64] {
        &self.prev_x.as_flattened()[..self.dof]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FREE: (f64, f64) = (-10.0, 10.0);

    #[test]
    fn converges_towards_goal_without_forcing() {
        let params = DmpParams::default();
        let mut d = Dmps::new(&params, &[0.0], &[1.0], &[0.0], &[FREE]);
        for _ in 0..params.steps() {
            d.step();
        }
        assert!(
            (d.position()[0] - 1.0).abs() < 0.01,
            "x = {}",
            d.position()[0]
        );
    }

    #[test]
    fn forcing_weight_shapes_the_path() {
        let params = DmpParams::default();
        let run = |w: f64| {
            let mut d = Dmps::new(&params, &[0.0], &[1.0], &[w], &[FREE]);
            let mut peak: f64 = 0.0;
            for _ in 0..params.steps() {
                d.step();
                peak = peak.max(d.position()[0]);
            }
            peak
        };
        assert!(run(100.0) > run(0.0) + 0.05);
    }

    /// The lanes compute what one joint at a time does, bit for bit, limits included, for
    /// chains that fill their last lane and chains that do not.
    #[test]
    fn the_lanes_are_each_joint_alone() {
        let params = DmpParams::default();
        let mut z: f64 = 0.3;
        let mut next = || {
            z = (z * 12.9898 + 0.233).sin() * 43758.5453;
            z -= z.floor();
            2.0 * z - 1.0
        };
        for dof in [1, 4, 7, 9] {
            let x0: Vec<f64> = (0..dof).map(|_| next()).collect();
            let g: Vec<f64> = (0..dof).map(|_| 2.0 * next()).collect();
            let w: Vec<f64> = (0..dof).map(|_| 100.0 * next()).collect();
            let limits: Vec<(f64, f64)> = (0..dof).map(|_| (-1.0 + 0.2 * next(), 1.0)).collect();
            let mut all = Dmps::new(&params, &x0, &g, &w, &limits);
            let mut alone: Vec<Dmps> = (0..dof)
                .map(|j| Dmps::new(&params, &x0[j..=j], &g[j..=j], &w[j..=j], &limits[j..=j]))
                .collect();
            let (dt_tau, damping) = (params.dt / params.tau, params.damping());
            let (mut x, mut v, mut s) = (x0.clone(), vec![0.0; dof], 1.0f64);
            let mut clamped = 0;
            for _ in 0..params.steps() {
                all.step();
                alone.iter_mut().for_each(Dmps::step);
                // The scalar integration the lanes replace.
                for j in 0..dof {
                    let f = w[j] * s;
                    v[j] +=
                        (params.k * (g[j] - x[j]) - damping * v[j] + (g[j] - x0[j]) * f) * dt_tau;
                    x[j] += v[j] * dt_tau;
                    if x[j] < limits[j].0 || x[j] > limits[j].1 {
                        x[j] = x[j].clamp(limits[j].0, limits[j].1);
                        v[j] = 0.0;
                        clamped += 1;
                    }
                }
                s *= (-params.alpha * params.dt / params.tau).exp();
                for j in 0..dof {
                    assert_eq!(
                        all.position()[j].to_bits(),
                        x[j].to_bits(),
                        "dof {dof}, joint {j}"
                    );
                    assert_eq!(alone[j].position()[0].to_bits(), x[j].to_bits());
                }
                assert_eq!(
                    all.lanes().as_flattened()[dof..]
                        .iter()
                        .filter(|p| **p != 0.0)
                        .count(),
                    0
                );
            }
            assert!(clamped > 0, "dof {dof}: some joint reached a limit");
        }
    }
}
