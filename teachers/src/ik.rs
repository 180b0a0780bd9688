//! Damped least-squares inverse kinematics on a serial chain (the YuMi arm's, read from its URDF),
//! and which table points an arm can touch with its hand held vertical.
//!
//! Action teachers need joint angles for "the tip on this table point": the goals of their
//! primitives' DMPs. The task is the tip's position, plus optionally the tip's z axis pointing
//! straight down (the hand vertical, so that the fingertip meets the table before the hand's box
//! does). The position comes first, the hand's axis is corrected in the null space of the
//! position task (task-priority damped least squares), so that where joint bounds forbid a
//! vertical hand the tip still gets there. Joint bounds are box constraints: a joint at a bound
//! that the step would push further out drops out of that step, and every step is clamped. The
//! seven joints leave the rotation about the hand's axis free.
//!
//! Jacobian of a revolute joint i with axis a_i through p_i: position column a_i x (p_tip - p_i),
//! and for the hand's axis z_tip, d z_tip = (a_i x z_tip) dq_i.

use common::embodiment::{Embodiment, PlanarArm, YumiArm};
use common::robot::kinematics::{Chain, Frame};
use common::World;
use nalgebra::{Matrix3, Vector3};
use thiserror::Error;

/// What the IK is asked to reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    /// The tip's position in the chain's base frame (m).
    pub position: [f64; 3],
    /// Whether the tip's z axis must point straight down (-z of the base frame).
    pub vertical: bool,
}

/// Tuning of the solver. The defaults converge in 10 to 30 iterations on the YuMi arm's table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    pub max_iterations: usize,
    /// Stop once the position error is below this (m) and the hand's axis within `tolerance / 0.1` rad.
    pub tolerance: f64,
    /// Damping lambda of the least squares (m): keeps steps bounded near singularities.
    pub damping: f64,
    /// Metres per unit of hand-axis error: the orientation task's damping is `damping /
    /// orientation_scale`.
    pub orientation_scale: f64,
    /// Largest change of any joint in one iteration (rad).
    pub max_step: f64,
    /// Give up after this many iterations without progress.
    pub patience: usize,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            max_iterations: 100,
            tolerance: 1e-4,
            damping: 0.02,
            orientation_scale: 0.1,
            max_step: 0.3,
            patience: 8,
        }
    }
}

/// The solver's answer: the best joint angles found and how far they are from the target.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    pub q: Vec<f64>,
    /// Distance from the tip to the target position (m).
    pub position_error: f64,
    /// Angle between the tip's z axis and straight down (rad); 0 when not asked for.
    pub orientation_error: f64,
    pub iterations: usize,
}

impl IkSolution {
    /// Whether the tip is within `tol` metres of the target and the hand within `tol / 0.1` rad of
    /// vertical (a few mm and a few degrees is what a touch needs).
    pub fn within(&self, tol: f64) -> bool {
        self.position_error <= tol && self.orientation_error <= tol / 0.1
    }
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum IkError {
    #[error("seed has {got} joint angles, the chain has {expected}")]
    SeedSize { got: usize, expected: usize },
    #[error("joint bounds have {got} entries, the chain has {expected} joints")]
    BoundsSize { got: usize, expected: usize },
    #[error("joint {joint}: bounds [{lower}, {upper}] are not an interval")]
    BadBounds {
        joint: usize,
        lower: f64,
        upper: f64,
    },
    #[error("target or seed has a value that is not a finite number")]
    NotFinite,
}

/// A solver for one chain and one set of joint bounds, with its buffers (no allocation per
/// iteration). Deterministic: the same seed gives the same answer.
#[derive(Debug, Clone)]
pub struct Ik<'a> {
    chain: &'a Chain,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// For each movable joint, its index in `chain.joints()` and its axis in its own frame.
    movable: Vec<(usize, Vector3<f64>)>,
    frames: Vec<Frame>,
    pub options: IkOptions,
}

impl<'a> Ik<'a> {
    /// A solver within the chain's URDF limits.
    pub fn new(chain: &'a Chain) -> Ik<'a> {
        let limits = chain.limits();
        let lower = limits.iter().map(|l| l.lower).collect();
        let upper = limits.iter().map(|l| l.upper).collect();
        Ik::build(chain, lower, upper)
    }

    /// A solver within tighter bounds (e.g. the setup's DMP goal ranges, so that the answer is a
    /// goal a primitive can have).
    pub fn with_bounds(chain: &'a Chain, lower: &[f64], upper: &[f64]) -> Result<Ik<'a>, IkError> {
        let n = chain.dof();
        for b in [lower, upper] {
            if b.len() != n {
                return Err(IkError::BoundsSize {
                    got: b.len(),
                    expected: n,
                });
            }
        }
        for j in 0..n {
            if !(lower[j] <= upper[j]) {
                return Err(IkError::BadBounds {
                    joint: j,
                    lower: lower[j],
                    upper: upper[j],
                });
            }
        }
        Ok(Ik::build(chain, lower.to_vec(), upper.to_vec()))
    }

    fn build(chain: &'a Chain, lower: Vec<f64>, upper: Vec<f64>) -> Ik<'a> {
        let movable = chain.movable_axes();
        Ik {
            chain,
            lower,
            upper,
            movable,
            frames: chain.frames_buf(),
            options: IkOptions::default(),
        }
    }

    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Errors of the pose in `self.frames`: position (m) and the hand's axis (rad), with the
    /// error vectors (target - tip, down - z_tip).
    fn errors(&self, target: &IkTarget) -> (f64, f64, Vector3<f64>, Vector3<f64>) {
        let tip = self.frames.last().copied().unwrap_or_else(Frame::identity);
        let ep = Vector3::from(target.position) - tip.pos;
        if !target.vertical {
            return (ep.norm(), 0.0, ep, Vector3::zeros());
        }
        let z = tip.rot.column(2).into_owned();
        let down = -Vector3::z();
        let angle = z.dot(&down).clamp(-1.0, 1.0).acos();
        (ep.norm(), angle, ep, down - z)
    }

    /// Solves from `seed`, returning the best pose met, converged or not: callers decide with
    /// [`IkSolution::within`] whether it is close enough.
    ///
    /// The position comes first: the hand's axis is corrected only in the null space of the
    /// position task (task-priority damped least squares), so that where the joint bounds forbid
    /// a vertical hand the tip still reaches its target, with the hand as vertical as the bounds
    /// allow. "Best" is the lowest position error, then the lowest tilt.
    pub fn solve(&mut self, target: &IkTarget, seed: &[f64]) -> Result<IkSolution, IkError> {
        let n = self.chain.dof();
        if seed.len() != n {
            return Err(IkError::SeedSize {
                got: seed.len(),
                expected: n,
            });
        }
        if !seed.iter().chain(&target.position).all(|v| v.is_finite()) {
            return Err(IkError::NotFinite);
        }
        let o = self.options;
        let mut q: Vec<f64> = seed
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
            .collect();
        let mut best = IkSolution {
            q: q.clone(),
            position_error: f64::INFINITY,
            orientation_error: f64::INFINITY,
            iterations: 0,
        };
        // Position error counts in tenths of millimetres before the tilt is compared.
        let score = |pe: f64, oe: f64| (pe / 1e-4).floor() + oe.min(3.2) / 3.2;
        let mut best_score = f64::INFINITY;
        let mut last_gain = 0;
        let mut pcols = vec![Vector3::<f64>::zeros(); n];
        let mut ocols = vec![Vector3::<f64>::zeros(); n];
        let mut active = vec![true; n];
        let mut dq = vec![0.0; n];
        let lambda2 = o.damping * o.damping;
        let mu2 = (o.damping / o.orientation_scale).powi(2);
        for it in 0..=o.max_iterations {
            self.chain.link_poses(&q, &mut self.frames);
            let (pe, oe, e1, e2) = self.errors(target);
            let sc = score(pe, oe);
            if sc < best_score - 1e-3 {
                last_gain = it;
            }
            if sc < best_score {
                best_score = sc;
                best.q.copy_from_slice(&q);
                best.position_error = pe;
                best.orientation_error = oe;
                best.iterations = it;
            }
            let done = pe <= o.tolerance && (!target.vertical || oe <= o.tolerance / 0.1);
            // An answer that has not improved for a while is a local minimum (or a bound):
            // more iterations would not help, and failing fast keeps the grids cheap.
            if done || it == o.max_iterations || it - last_gain > o.patience {
                break;
            }
            let tip = self.frames.last().copied().unwrap_or_else(Frame::identity);
            let z_tip = tip.rot.column(2).into_owned();
            for (j, (k, axis)) in self.movable.iter().enumerate() {
                let f = &self.frames[*k];
                let a = f.rot * axis;
                pcols[j] = a.cross(&(tip.pos - f.pos));
                ocols[j] = if target.vertical {
                    a.cross(&z_tip)
                } else {
                    Vector3::zeros()
                };
            }
            // A joint at a bound whose step would push it further out is left out (active set):
            // the others then make up for it, instead of the clamp eating the step.
            active.iter_mut().for_each(|a| *a = true);
            for _pass in 0..3 {
                self.priority_step(&pcols, &ocols, &active, &e1, &e2, lambda2, mu2, &mut dq);
                let mut changed = false;
                for j in 0..n {
                    let out = (q[j] <= self.lower[j] && dq[j] < 0.0)
                        || (q[j] >= self.upper[j] && dq[j] > 0.0);
                    if active[j] && out {
                        active[j] = false;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            let largest = dq.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            let s = if largest > o.max_step {
                o.max_step / largest
            } else {
                1.0
            };
            for j in 0..n {
                q[j] = (q[j] + s * dq[j]).clamp(self.lower[j], self.upper[j]);
            }
        }
        Ok(best)
    }

    /// One task-priority step: dq1 = J1+ e1 (damped), then the hand's axis within the null
    /// space of J1: dq2 = (J2 N1)+ (e2 - J2 dq1). Only 3x3 systems, no allocation.
    #[allow(clippy::too_many_arguments)]
    fn priority_step(
        &self,
        pcols: &[Vector3<f64>],
        ocols: &[Vector3<f64>],
        active: &[bool],
        e1: &Vector3<f64>,
        e2: &Vector3<f64>,
        lambda2: f64,
        mu2: f64,
        dq: &mut [f64],
    ) {
        let mut a1 = Matrix3::identity() * lambda2;
        for (p, _) in pcols.iter().zip(active).filter(|(_, a)| **a) {
            a1 += p * p.transpose();
        }
        let Some(a1) = a1.cholesky() else {
            dq.iter_mut().for_each(|d| *d = 0.0);
            return;
        };
        let y1 = a1.solve(e1);
        let mut r2 = *e2;
        for j in 0..dq.len() {
            dq[j] = if active[j] { pcols[j].dot(&y1) } else { 0.0 };
            r2 -= ocols[j] * dq[j];
        }
        if e2.norm_squared() == 0.0 {
            return;
        }
        // Columns of J2 N1: o_i - (J2 J1^T) A1^-1 p_i = o_i - J2 (J1^T A1^-1 p_i).
        let mut a2 = Matrix3::identity() * mu2;
        let mut o2 = [Vector3::zeros(); 16];
        let mut o2_vec;
        let cols: &mut [Vector3<f64>] = if dq.len() <= o2.len() {
            &mut o2[..dq.len()]
        } else {
            o2_vec = vec![Vector3::zeros(); dq.len()];
            &mut o2_vec
        };
        for i in 0..dq.len() {
            if !active[i] {
                continue;
            }
            let w = a1.solve(&pcols[i]);
            let mut c = ocols[i];
            for j in 0..dq.len() {
                if active[j] {
                    c -= ocols[j] * pcols[j].dot(&w);
                }
            }
            cols[i] = c;
            a2 += c * c.transpose();
        }
        let Some(a2) = a2.cholesky() else { return };
        let y2 = a2.solve(&r2);
        for j in 0..dq.len() {
            if active[j] {
                dq[j] += cols[j].dot(&y2);
            }
        }
    }
}

/// How close (m) the IK must bring the tip to a table point for the point to count as reachable.
pub const REACH_TOLERANCE: f64 = 0.003;

/// Height (m) above the table top at which reachability is tested: the tip exactly on the top
/// would count as inside the table for the collision test, by rounding.
const REACH_LIFT: f64 = 0.002;

/// The most points a table grid may have (a 1 mm grid of a 1 m x 1 m table).
pub const MAX_GRID_POINTS: usize = 1_000_000;

/// The grid of table points with spacing `step` (from the low corner, both edges included when
/// the spacing divides the table), in rows of constant x.
/// Empty for a step that is not a positive number, or so small that the grid would exceed
/// [`MAX_GRID_POINTS`].
pub fn table_grid(table: &common::table::TableConfig, step: f64) -> Vec<Vec<[f64; 2]>> {
    if !(step > 0.0) || !step.is_finite() {
        return Vec::new();
    }
    let count = |lo: f64, hi: f64| ((hi - lo) / step + 1e-9).floor().max(0.0) + 1.0;
    let (nx, ny) = (count(table.x[0], table.x[1]), count(table.y[0], table.y[1]));
    if !(nx * ny <= MAX_GRID_POINTS as f64) {
        return Vec::new();
    }
    let (nx, ny) = (nx as usize, ny as usize);
    (0..nx)
        .map(|i| {
            let x = table.x[0] + i as f64 * step;
            (0..ny).map(|k| [x, table.y[0] + k as f64 * step]).collect()
        })
        .collect()
}

/// Random seeds tried, per point, for the points that no neighbour's pose leads to.
const RANDOM_SEEDS: usize = 8;

/// Hand-vertical IK answers for every point of a table grid at height `z`: per point, the pose
/// (within the solver's bounds) that puts the tip there, or `None`. With `check`, a pose that
/// collides does not count. Each IK starts from a neighbour's answer (fast, and neighbours get
/// similar poses, on the same branch of the redundant arm): first in a serpentine order from
/// `start`, then spreading from solved points to their unsolved neighbours; points no neighbour
/// leads to get a few seeded random seeds within the bounds, and their answers spread again.
/// Deterministic.
pub fn solve_grid(
    arm: &YumiArm,
    ik: &mut Ik<'_>,
    grid: &[Vec<[f64; 2]>],
    z: f64,
    check: bool,
    start: &[f64],
) -> Vec<Vec<Option<Vec<f64>>>> {
    let (lower, upper) = (ik.lower().to_vec(), ik.upper().to_vec());
    let mut solve = |p: [f64; 2], seed: &[f64]| -> Option<Vec<f64>> {
        let target = IkTarget {
            position: [p[0], p[1], z],
            vertical: true,
        };
        let sol = ik.solve(&target, seed).ok()?;
        (sol.within(REACH_TOLERANCE) && (!check || arm.collision_at(&sol.q).is_none()))
            .then_some(sol.q)
    };
    let mut out: Vec<Vec<Option<Vec<f64>>>> = grid.iter().map(|r| vec![None; r.len()]).collect();
    let mut seed = start.to_vec();
    for (i, row) in grid.iter().enumerate() {
        let order: Vec<usize> = if i % 2 == 0 {
            (0..row.len()).collect()
        } else {
            (0..row.len()).rev().collect()
        };
        for k in order {
            let r = solve(row[k], &seed);
            if let Some(q) = &r {
                seed.clone_from(q);
            }
            out[i][k] = r;
        }
    }
    // Which neighbours each point has already been tried from, so that no IK is run twice.
    let mut tried: Vec<Vec<u8>> = grid.iter().map(|r| vec![0; r.len()]).collect();
    const NEIGHBOURS: [(isize, isize, u8); 4] = [(-1, 0, 1), (1, 0, 2), (0, -1, 4), (0, 1, 8)];
    let mut rng = common::seeded_rng(0x5eed);
    for round in 0..2 {
        let mut changed = true;
        while changed {
            changed = false;
            for i in 0..grid.len() {
                for k in 0..grid[i].len() {
                    if out[i][k].is_some() {
                        continue;
                    }
                    for (di, dk, bit) in NEIGHBOURS {
                        let (ni, nk) = (i as isize + di, k as isize + dk);
                        if ni < 0 || nk < 0 || tried[i][k] & bit != 0 {
                            continue;
                        }
                        let Some(Some(q)) = out
                            .get(ni as usize)
                            .and_then(|r| r.get(nk as usize))
                            .cloned()
                        else {
                            continue;
                        };
                        tried[i][k] |= bit;
                        if let Some(r) = solve(grid[i][k], &q) {
                            out[i][k] = Some(r);
                            changed = true;
                            break;
                        }
                    }
                }
            }
        }
        if round == 1 {
            break;
        }
        let mut found = false;
        for i in 0..grid.len() {
            for k in 0..grid[i].len() {
                if out[i][k].is_some() {
                    continue;
                }
                for _ in 0..RANDOM_SEEDS {
                    let s: Vec<f64> = lower
                        .iter()
                        .zip(&upper)
                        .map(|(lo, hi)| rand::Rng::random_range(&mut rng, *lo..=*hi))
                        .collect();
                    if let Some(r) = solve(grid[i][k], &s) {
                        out[i][k] = Some(r);
                        found = true;
                        break;
                    }
                }
            }
        }
        if !found {
            break;
        }
    }
    out
}

/// Reachability of every point of a table grid: the pose that puts the tip on it with the hand
/// vertical, within the URDF limits and without collision (see [`solve_grid`]).
pub fn reach_grid(arm: &YumiArm, grid: &[Vec<[f64; 2]>]) -> Vec<Vec<Option<Vec<f64>>>> {
    let mut ik = Ik::new(arm.chain());
    solve_grid(
        arm,
        &mut ik,
        grid,
        arm.table().z + REACH_LIFT,
        true,
        &arm.start_state(),
    )
}

/// Whether the arm can put its tip on table point `p` with the hand vertical, within the URDF
/// limits and without collision, solving from `seed` (the start pose, or a neighbour's answer).
/// Returns the pose that does.
pub fn reach_table_point(arm: &YumiArm, p: [f64; 2], seed: &[f64]) -> Option<Vec<f64>> {
    let mut ik = Ik::new(arm.chain());
    let target = IkTarget {
        position: [p[0], p[1], arm.table().z + REACH_LIFT],
        vertical: true,
    };
    let sol = ik.solve(&target, seed).ok()?;
    (sol.within(REACH_TOLERANCE) && arm.collision_at(&sol.q).is_none()).then_some(sol.q)
}

/// The reachable part of the table, on a grid: what "reachable" means for every teacher (their
/// targets) and for the learner's testbench. A point between grid nodes counts as reachable when
/// its nearest node is.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachMap {
    x: [f64; 2],
    y: [f64; 2],
    step: f64,
    /// Per row of constant x, per column of constant y.
    reachable: Vec<Vec<bool>>,
}

impl ReachMap {
    /// The map of the world's arm on a grid of spacing `step` (m): for a YuMi arm, the points its
    /// tip reaches with the hand vertical and no collision; for the planar arm, those within its
    /// reach (|p| <= the sum of its segments). Empty for a bad `step`.
    pub fn new(world: &World, step: f64) -> ReachMap {
        let table = world.table();
        let grid = table_grid(table, step);
        let e = world.embodiment();
        let reachable = if let Some(arm) = e.as_yumi() {
            reach_grid(arm, &grid)
                .into_iter()
                .map(|r| r.into_iter().map(|q| q.is_some()).collect())
                .collect()
        } else if let Some(planar) = e.as_planar() {
            let reach = planar_reach(planar);
            grid.iter()
                .map(|r| r.iter().map(|p| p[0].hypot(p[1]) <= reach).collect())
                .collect()
        } else {
            grid.iter().map(|r| vec![false; r.len()]).collect()
        };
        ReachMap {
            x: table.x,
            y: table.y,
            step,
            reachable,
        }
    }

    pub fn step(&self) -> f64 {
        self.step
    }

    fn node(&self, i: usize, k: usize) -> [f64; 2] {
        [
            self.x[0] + i as f64 * self.step,
            self.y[0] + k as f64 * self.step,
        ]
    }

    /// Whether `p` is on the table and its nearest grid node reachable.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        if !(p[0] >= self.x[0] && p[0] <= self.x[1] && p[1] >= self.y[0] && p[1] <= self.y[1]) {
            return false;
        }
        let i = ((p[0] - self.x[0]) / self.step).round() as usize;
        let k = ((p[1] - self.y[0]) / self.step).round() as usize;
        let row = self
            .reachable
            .get(i.min(self.reachable.len().saturating_sub(1)));
        row.and_then(|r| r.get(k.min(r.len().saturating_sub(1))))
            .copied()
            .unwrap_or(false)
    }

    /// The reachable grid nodes, row by row.
    pub fn points(&self) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        for (i, row) in self.reachable.iter().enumerate() {
            for (k, ok) in row.iter().enumerate() {
                if *ok {
                    out.push(self.node(i, k));
                }
            }
        }
        out
    }

    /// This map with only the nodes that `keep` also accepts.
    pub fn restricted(&self, keep: impl Fn([f64; 2]) -> bool) -> ReachMap {
        let mut m = self.clone();
        for (i, row) in m.reachable.iter_mut().enumerate() {
            for (k, ok) in row.iter_mut().enumerate() {
                let node = [
                    self.x[0] + i as f64 * self.step,
                    self.y[0] + k as f64 * self.step,
                ];
                *ok = *ok && keep(node);
            }
        }
        m
    }

    /// Whether nothing is reachable.
    pub fn is_empty(&self) -> bool {
        !self.reachable.iter().flatten().any(|r| *r)
    }
}

/// The table points, on a grid of spacing `step` (m), that the world's arm can touch: for a YuMi
/// arm, those its tip reaches with the hand vertical and no collision; for the planar arm, those
/// within its reach (|p| <= the sum of its segments). Deterministic (IK seeds spread along the
/// grid from the start pose); empty for a bad `step`. About 20 ms for a 2.5 cm grid of the
/// simulation setup's table, in release mode.
pub fn reachable_table_points(world: &World, step: f64) -> Vec<[f64; 2]> {
    ReachMap::new(world, step).points()
}

/// The planar arm's reach: the sum of its segments' lengths.
pub fn planar_reach(arm: &PlanarArm) -> f64 {
    arm.lengths().iter().sum()
}
