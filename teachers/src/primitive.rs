//! One primitive that touches the table at a given point, from a given arm state: how an action
//! teacher makes each step of its demonstrations.
//!
//! 1. Aim: the DMP goals come from inverse kinematics, within the setup's goal ranges: the tip
//!    1 cm below the table top under the aim point, the hand vertical, seeded from a grid of such
//!    goals solved once (so that every aim lands on the same branch of the redundant arm). The
//!    table stops the arm where its path crosses the top, long before the goal, so the touch
//!    misses the aim; the aim is corrected by the miss (quasi-Newton steps, Broyden's update of
//!    d touch / d aim) until the touch is within 1 mm of the target.
//! 2. Lift: every DMP starts towards its goal, so from a rest on the table (every primitive after
//!    a touch) a straight path in joint space would cross the top again at once. The forcing
//!    weights give each joint its own timing: +1 (early) for joints whose travel raises the tip,
//!    -1 (late) for those that lower it, so that the tip lifts first. Where that first-order rule
//!    fails, every sign pattern of the weights is tried and the best few are aimed again.
//! 3. Polish: a seeded (1+1) evolution strategy over all the normalised parameters, in the
//!    simulator itself, from the best primitive found.
//!
//! Each simulated primitive costs 3 to 14 us (a touch ends it early); a touch takes 5 to 300.

use crate::ik::{Ik, IkTarget};
use common::embodiment::{Embodiment, PrimitiveEnd, YumiArm};
use common::Rng;
use nalgebra::{Matrix2, Vector2, Vector3};
use rand_distr::{Distribution, StandardNormal};

/// Tuning of the search for one touch primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchOptions {
    /// How far below the table top the DMP goal puts the tip (m).
    pub depth: f64,
    /// Simulated primitives allowed for one touch.
    pub budget: usize,
    /// Stop searching once the touch is this close to the target (m).
    pub good_enough: f64,
    /// Initial step of the evolution strategy, in normalised parameter units.
    pub sigma: f64,
    /// Above this error (m) after the lifting rule, every sign pattern of the weights is tried.
    pub retry_above: f64,
}

impl Default for TouchOptions {
    fn default() -> Self {
        TouchOptions {
            depth: 0.01,
            budget: 300,
            good_enough: 0.001,
            sigma: 0.05,
            retry_above: 0.003,
        }
    }
}

/// A primitive found for a touch, with where it really touches and where it leaves the arm.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchPrimitive {
    pub params: Vec<f64>,
    pub touch: [f64; 2],
    /// Distance from the touch to the target (m).
    pub error: f64,
    /// The arm's joint angles when the primitive ends (the start of the next one).
    pub end_state: Vec<f64>,
    /// Primitives simulated to find it.
    pub evaluations: usize,
}

/// Aiming strategies tried in turn: (depth of the goal below the top (m), size of the lifting
/// weights, IK seeded from the goal grid (else from the arm's current state)).
const AIMS: [(f64, f64, bool); 5] = [
    (0.01, 1.0, true),
    (0.01, 1.0, false),
    (0.01, 0.5, true),
    (0.01, 0.0, true),
    (0.02, 1.0, true),
];

/// Re-aims per aiming strategy.
const AIM_STEPS: usize = 8;

/// Largest correction of the aim in one step (m).
const MAX_AIM_STEP: f64 = 0.1;

/// Makes touch primitives for one arm. Holds its IK solver (within the DMP goal ranges, so that
/// every IK answer is a goal a primitive can have).
#[derive(Debug, Clone)]
pub struct TouchPlanner<'a> {
    arm: &'a YumiArm,
    ik: Ik<'a>,
    /// Axis of each movable joint in its own frame, with its index in the chain's joints.
    axes: Vec<(usize, Vector3<f64>)>,
    /// IK goals (within the goal ranges, hand vertical, `depth` below the top) on a grid of the
    /// table: seeds on a consistent branch of the redundant arm for every aim.
    goal_grid: Vec<Vec<Option<Vec<f64>>>>,
    grid_origin: [f64; 2],
    grid_step: f64,
    pub options: TouchOptions,
}

/// The cost of a primitive's end for a target: metres for a touch, and a penalty above any touch
/// for ending in the air or colliding (the air is better: a little more reach finds the table).
fn cost(end: &PrimitiveEnd, tip: [f64; 3], target: [f64; 2], table_z: f64) -> f64 {
    match end {
        PrimitiveEnd::Touch(p) => (p[0] - target[0]).hypot(p[1] - target[1]),
        PrimitiveEnd::Air => {
            1.0 + (tip[0] - target[0]).hypot(tip[1] - target[1]) + (tip[2] - table_z).max(0.0)
        }
        PrimitiveEnd::Collision => 10.0,
    }
}

impl<'a> TouchPlanner<'a> {
    pub fn new(arm: &'a YumiArm) -> Self {
        let pm = arm.param_map();
        // The goal ranges are validated intervals within the URDF limits at load.
        let ik = Ik::with_bounds(arm.chain(), &pm.goal_low, &pm.goal_high)
            .unwrap_or_else(|_| Ik::new(arm.chain()));
        let axes = arm.chain().movable_axes();
        let options = TouchOptions::default();
        let grid_step = 0.02;
        let table = arm.table();
        let grid = crate::ik::table_grid(table, grid_step);
        let mut gik = ik.clone();
        let goal_grid = crate::ik::solve_grid(
            arm,
            &mut gik,
            &grid,
            table.z - options.depth,
            false,
            &arm.start_state(),
        );
        TouchPlanner {
            arm,
            ik,
            axes,
            goal_grid,
            grid_origin: [table.x[0], table.y[0]],
            grid_step,
            options,
        }
    }

    /// The goal-grid pose nearest to `p`, if any point near it was solved.
    fn grid_seed(&self, p: [f64; 2]) -> Option<&[f64]> {
        let i = ((p[0] - self.grid_origin[0]) / self.grid_step).round();
        let k = ((p[1] - self.grid_origin[1]) / self.grid_step).round();
        let (ni, nk) = (
            self.goal_grid.len() as isize,
            self.goal_grid.first()?.len() as isize,
        );
        let (i, k) = ((i as isize).clamp(0, ni - 1), (k as isize).clamp(0, nk - 1));
        // The nearest solved point within two cells.
        let mut best: Option<(isize, &[f64])> = None;
        for di in -2..=2isize {
            for dk in -2..=2isize {
                let (a, b) = (i + di, k + dk);
                if a < 0 || b < 0 || a >= ni || b >= nk {
                    continue;
                }
                if let Some(q) = &self.goal_grid[a as usize][b as usize] {
                    let d = di * di + dk * dk;
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, q));
                    }
                }
            }
        }
        best.map(|(_, q)| q)
    }

    pub fn arm(&self) -> &YumiArm {
        self.arm
    }

    /// Whether the goal grid has an IK goal at the node nearest `p`: a point where no goal within
    /// the setup's goal ranges puts the tip is one no primitive is likely to touch.
    pub fn can_aim(&self, p: [f64; 2]) -> bool {
        let i = ((p[0] - self.grid_origin[0]) / self.grid_step).round();
        let k = ((p[1] - self.grid_origin[1]) / self.grid_step).round();
        if i < 0.0 || k < 0.0 {
            return false;
        }
        self.goal_grid
            .get(i as usize)
            .and_then(|r| r.get(k as usize))
            .is_some_and(|q| q.is_some())
    }

    /// Runs a primitive from `state`: its end, the arm's final state and its cost for `target`.
    fn evaluate(
        &self,
        state: &[f64],
        params: &[f64],
        target: [f64; 2],
        rng: &mut Rng,
    ) -> (f64, PrimitiveEnd, Vec<f64>) {
        let mut q = state.to_vec();
        let end = self.arm.run_primitive(&mut q, params, rng, None);
        let tip = self.arm.tip_position(&q);
        let c = cost(&end, tip, target, self.arm.table().z);
        (c, end, q)
    }

    /// Parameters aiming at `aim` (the tip `depth` below the table top there, hand vertical),
    /// with the given forcing weights, and the IK goal pose.
    fn aimed(
        &mut self,
        state: &[f64],
        seed: &[f64],
        aim: [f64; 2],
        depth: f64,
        weights: &Weights,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let table_z = self.arm.table().z;
        let goal = IkTarget {
            position: [aim[0], aim[1], table_z - depth],
            vertical: true,
        };
        let sol = self.ik.solve(&goal, seed).ok()?;
        if !sol.within(0.01) {
            return None;
        }
        let pm = self.arm.param_map();
        let n = state.len();
        let mut params = vec![0.0; 2 * n];
        for j in 0..n {
            params[2 * j + 1] = pm.goal_param(j, sol.q[j]);
        }
        match weights {
            Weights::Lift(lift) => {
                // Vertical effect of each joint's travel towards its goal: the z row of the
                // Jacobian at the start times the travel.
                let mut frames = self.arm.chain().frames_buf();
                self.arm.chain().link_poses(state, &mut frames);
                let tip = frames.last().map(|f| f.pos).unwrap_or_default();
                for (j, (k, axis)) in self.axes.iter().enumerate() {
                    let f = &frames[*k];
                    let dz = (f.rot * axis).cross(&(tip - f.pos)).z * (sol.q[j] - state[j]);
                    if dz.abs() > 1e-4 && *lift != 0.0 {
                        params[2 * j] = lift * dz.signum();
                    }
                }
            }
            Weights::Fixed(w) => {
                for (j, w) in w.iter().enumerate().take(n) {
                    params[2 * j] = *w;
                }
            }
        }
        Some((params, sol.q))
    }

    /// Aims again and again at the target, correcting the aim by the touch's error (a
    /// quasi-Newton step with Broyden's update of d touch / d aim, starting from the identity).
    /// Returns the number of primitives simulated; `best` keeps the best one met.
    #[allow(clippy::too_many_arguments)]
    fn aim_loop(
        &mut self,
        state: &[f64],
        target: [f64; 2],
        depth: f64,
        weights: &Weights,
        from_grid: bool,
        budget: usize,
        rng: &mut Rng,
        best: &mut Option<Candidate>,
    ) -> usize {
        let mut aim = target;
        let mut seed = state.to_vec();
        let mut b = Matrix2::<f64>::identity();
        let mut last: Option<([f64; 2], [f64; 2])> = None;
        let mut evaluations = 0;
        while evaluations < budget.min(AIM_STEPS) {
            let grid_seed = if from_grid {
                self.grid_seed(aim).map(|q| q.to_vec())
            } else {
                None
            };
            let seed_now = grid_seed.unwrap_or_else(|| seed.clone());
            let Some((params, q_goal)) = self.aimed(state, &seed_now, aim, depth, weights) else {
                break;
            };
            seed = q_goal;
            let (c, end, q) = self.evaluate(state, &params, target, rng);
            evaluations += 1;
            if best.as_ref().is_none_or(|b| c < b.cost) {
                *best = Some(Candidate {
                    cost: c,
                    params,
                    end,
                    end_state: q,
                });
            }
            let PrimitiveEnd::Touch(p) = end else { break };
            let e = Vector2::new(p[0] - target[0], p[1] - target[1]);
            if e.norm() <= self.options.good_enough {
                break;
            }
            if let Some((pa, pp)) = last {
                let da = Vector2::new(aim[0] - pa[0], aim[1] - pa[1]);
                let dp = Vector2::new(p[0] - pp[0], p[1] - pp[1]);
                if da.norm_squared() > 1e-12 {
                    b += (dp - b * da) * da.transpose() / da.norm_squared();
                }
            }
            last = Some((aim, p));
            let mut step = b.try_inverse().map(|bi| bi * e).unwrap_or(e);
            if step.norm() > MAX_AIM_STEP {
                step *= MAX_AIM_STEP / step.norm();
            }
            aim = [aim[0] - step[0], aim[1] - step[1]];
        }
        evaluations
    }

    /// Forcing-weight sign patterns at full size, every joint but the last (which only turns
    /// the hand about its axis), for the aim at the target: the few whose touches land nearest.
    fn best_patterns(
        &mut self,
        state: &[f64],
        target: [f64; 2],
        count: usize,
        rng: &mut Rng,
        best: &mut Option<Candidate>,
    ) -> (Vec<Vec<f64>>, usize) {
        let n = state.len();
        let free = n.saturating_sub(1).min(10);
        let seed = self
            .grid_seed(target)
            .map(|q| q.to_vec())
            .unwrap_or_else(|| state.to_vec());
        let Some((base, _)) = self.aimed(state, &seed, target, 0.01, &Weights::Lift(0.0)) else {
            return (Vec::new(), 0);
        };
        let mut scored: Vec<(f64, Vec<f64>)> = Vec::with_capacity(1 << free);
        for mask in 0..(1usize << free) {
            let w: Vec<f64> = (0..n)
                .map(|j| {
                    if j >= free {
                        0.0
                    } else if mask >> j & 1 == 1 {
                        1.0
                    } else {
                        -1.0
                    }
                })
                .collect();
            let mut params = base.clone();
            for j in 0..n {
                params[2 * j] = w[j];
            }
            let (c, end, q) = self.evaluate(state, &params, target, rng);
            if best.as_ref().is_none_or(|b| c < b.cost) {
                *best = Some(Candidate {
                    cost: c,
                    params,
                    end,
                    end_state: q,
                });
            }
            scored.push((c, w));
        }
        let evaluations = scored.len();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        (
            scored.into_iter().take(count).map(|(_, w)| w).collect(),
            evaluations,
        )
    }

    /// A primitive from `state` that touches the table as near `target` as the search gets, or
    /// `None` when nothing it tried touched the table (or for a state of the wrong size, or a
    /// target that is not finite).
    pub fn plan(
        &mut self,
        state: &[f64],
        target: [f64; 2],
        rng: &mut Rng,
    ) -> Option<TouchPrimitive> {
        if state.len() != self.arm.chain().dof()
            || !state.iter().chain(&target).all(|v| v.is_finite())
        {
            return None;
        }
        let o = self.options;
        let mut evaluations = 0;
        let mut best: Option<Candidate> = None;
        let done =
            |best: &Option<Candidate>| best.as_ref().is_some_and(|b| b.cost <= o.good_enough);
        for &(depth, lift, from_grid) in &AIMS {
            if done(&best) || evaluations >= o.budget {
                break;
            }
            evaluations += self.aim_loop(
                state,
                target,
                depth,
                &Weights::Lift(lift),
                from_grid,
                o.budget - evaluations,
                rng,
                &mut best,
            );
        }
        // The lifting rule is a first-order guess; where it fails (the tip meets the table again
        // near where it starts) try every sign pattern of the weights.
        if !best.as_ref().is_some_and(|b| b.cost <= o.retry_above) && evaluations < o.budget {
            let (patterns, used) = self.best_patterns(state, target, 3, rng, &mut best);
            evaluations += used;
            for w in patterns {
                if done(&best) || evaluations >= o.budget {
                    break;
                }
                evaluations += self.aim_loop(
                    state,
                    target,
                    0.01,
                    &Weights::Fixed(w),
                    true,
                    o.budget - evaluations,
                    rng,
                    &mut best,
                );
            }
        }
        let Candidate {
            cost: mut best_cost,
            params: mut best_p,
            end: mut best_end,
            end_state: mut best_q,
        } = best?;
        // A (1+1) evolution strategy polishes the best primitive found, in all its parameters.
        let mut sigma = o.sigma;
        let mut cand = best_p.clone();
        while evaluations < o.budget && best_cost > o.good_enough {
            for (c, b) in cand.iter_mut().zip(&best_p) {
                let z: f64 = StandardNormal.sample(rng);
                *c = (b + sigma * z).clamp(-1.0, 1.0);
            }
            let (c, end, q) = self.evaluate(state, &cand, target, rng);
            evaluations += 1;
            // The 1/5 success rule: grow on success, shrink on failure, in balance at 1/5.
            if c < best_cost {
                std::mem::swap(&mut best_p, &mut cand);
                best_cost = c;
                best_end = end;
                best_q = q;
                sigma *= 1.5;
            } else {
                sigma *= 1.5f64.powf(-0.25);
            }
            sigma = sigma.clamp(1e-4, 0.5);
        }
        match best_end {
            PrimitiveEnd::Touch(p) => Some(TouchPrimitive {
                params: best_p,
                touch: p,
                error: best_cost,
                end_state: best_q,
                evaluations,
            }),
            _ => None,
        }
    }
}

/// Forcing weights of an aim: the lifting rule at some size, or given ones.
#[derive(Debug, Clone)]
enum Weights {
    Lift(f64),
    Fixed(Vec<f64>),
}

/// The best primitive met during a search.
#[derive(Debug, Clone)]
struct Candidate {
    cost: f64,
    params: Vec<f64>,
    end: PrimitiveEnd,
    end_state: Vec<f64>,
}
