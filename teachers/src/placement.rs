//! Where the objects can be put: the table's rules (a placed disk must not overlap the other one,
//! centres at least 2R apart) and the arm's reach, and the inverse of the burst sound (which
//! object positions make a given sound).
//!
//! Procedural teachers answer with subgoals that a learner can reach: when a goal breaks a rule
//! (a blue place overlapping the green object's start, a sound no reachable positions make), they
//! answer with the nearest feasible one. Action teachers draw their targets from the same rules.

use crate::ik::ReachMap;
use common::table::TableConfig;
use common::Rng;
use rand::Rng as _;
use std::f64::consts::PI;

/// Number of points sampled along the quarter arc of each corner when inverting a sound.
const ARC_SAMPLES: usize = 96;

/// Pairs of positions in the pool searched for sounds that no exact answer makes.
const POOL_PAIRS: usize = 4000;

/// The feasible places of the two objects.
#[derive(Debug, Clone)]
pub struct Placements {
    table: TableConfig,
    reach: ReachMap,
    /// Extra distance (m) kept between placed disks beyond 2R, so that a learner's touch a few
    /// millimetres off still places them.
    pub margin: f64,
    /// Feasible (blue, green) pairs with their sounds: the search space of infeasible sounds.
    pool: Vec<([f64; 2], [f64; 2], [f64; 3])>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Placements {
    /// The rules of `table` and the reach of `reach`.
    pub fn new(table: &TableConfig, reach: ReachMap, margin: f64) -> Placements {
        Placements {
            table: table.clone(),
            reach,
            margin,
            pool: Vec::new(),
        }
    }

    /// With a pool of feasible pairs, drawn with `seed`: what [`Placements::invert_sound`]
    /// searches when no exact answer is feasible.
    pub fn with_sound_pool(mut self, seed: u64) -> Placements {
        if self.table.objects.len() != 2 {
            return self;
        }
        let mut rng = common::seeded_rng(seed);
        let points = self.reach.points();
        if points.is_empty() {
            return self;
        }
        let mut tries = 0;
        while self.pool.len() < POOL_PAIRS && tries < 20 * POOL_PAIRS {
            tries += 1;
            let b = self.jitter(points[rng.random_range(0..points.len())], &mut rng);
            let g = self.jitter(points[rng.random_range(0..points.len())], &mut rng);
            if self.pair_feasible(b, g) {
                self.pool.push((b, g, self.table.burst_sound(b, g)));
            }
        }
        self
    }

    /// A point uniform in the grid cell around a node, so that samples are not all on nodes.
    pub fn jitter(&self, node: [f64; 2], rng: &mut Rng) -> [f64; 2] {
        let h = self.reach.step() / 2.0;
        let p = [
            node[0] + rng.random_range(-h..=h),
            node[1] + rng.random_range(-h..=h),
        ];
        if self.reach.contains(p) {
            p
        } else {
            node
        }
    }

    pub fn table(&self) -> &TableConfig {
        &self.table
    }

    pub fn reach(&self) -> &ReachMap {
        &self.reach
    }

    /// The initial place of object `i` (0 blue, 1 green), if the table has it.
    pub fn start(&self, i: usize) -> Option<[f64; 2]> {
        self.table.objects.get(i).copied()
    }

    /// Distance two placed disks keep: 2R plus the margin.
    pub fn clearance(&self) -> f64 {
        2.0 * self.table.object_radius + self.margin
    }

    /// Whether an object can be placed at `p`: reachable, and `clearance` away from every centre
    /// in `others`.
    pub fn point_feasible(&self, p: [f64; 2], others: &[[f64; 2]]) -> bool {
        self.reach.contains(p) && others.iter().all(|o| dist(p, *o) >= self.clearance())
    }

    /// Whether blue at `b` then green at `g` can both be placed, in that order: blue away from
    /// the green object's start, green away from blue.
    /// False on a table without the two objects.
    pub fn pair_feasible(&self, b: [f64; 2], g: [f64; 2]) -> bool {
        let Some(green) = self.start(1) else {
            return false;
        };
        self.point_feasible(b, &[green]) && self.point_feasible(g, &[b])
    }

    /// `p` if an object can be placed there, else the nearest point where it can (among the
    /// reach map's nodes and the projections of `p` onto the table and the forbidden disks).
    /// `None` only when no point of the table is feasible.
    pub fn project(&self, p: [f64; 2], others: &[[f64; 2]]) -> Option<[f64; 2]> {
        if self.point_feasible(p, others) {
            return Some(p);
        }
        let t = &self.table;
        let clamp = |q: [f64; 2]| [q[0].clamp(t.x[0], t.x[1]), q[1].clamp(t.y[0], t.y[1])];
        let mut candidates = vec![clamp(p)];
        for o in others {
            let d = dist(p, *o);
            let r = self.clearance() * (1.0 + 1e-9);
            let dir = if d > 1e-12 {
                [(p[0] - o[0]) / d, (p[1] - o[1]) / d]
            } else {
                [1.0, 0.0]
            };
            candidates.push(clamp([o[0] + dir[0] * r, o[1] + dir[1] * r]));
        }
        candidates.extend(self.reach.points());
        candidates
            .into_iter()
            .filter(|q| self.point_feasible(*q, others))
            .min_by(|a, b| dist(*a, p).total_cmp(&dist(*b, p)))
    }

    /// Object positions (blue, green) that make the burst sound `sound` = (f, l, b), placeable
    /// and if possible reachable, by inverting the sound's formulas:
    /// f gives blue's distance to its nearest corner, d_min = D (1 - f) / 4; l the blue-green
    /// distance, r = r_min (D / r_min)^((1 - l) / 2); b the polar angle of green around blue,
    /// |phi| = pi (b - 0.05) / 0.95. Free: the corner, where on the arc around it, and the sign
    /// of phi. Of the exact answers, the one farthest from breaking a rule among those with
    /// both objects reachable, else among those with both on the table; when none is on the
    /// table, the reachable, placeable pair whose sound is nearest (normalised distance), refined
    /// locally. Returns (blue, green, exact).
    pub fn invert_sound(&self, sound: [f64; 3]) -> Option<([f64; 2], [f64; 2], bool)> {
        if self.table.objects.len() != 2 {
            return None;
        }
        let t = &self.table;
        let d = t.diagonal();
        let r_min = 2.0 * t.object_radius;
        let f = sound[0].clamp(-1.0, 1.0);
        let l = sound[1].clamp(-1.0, 1.0);
        let b = sound[2].clamp(0.05, 1.0);
        let d_min = d * (1.0 - f) / 4.0;
        let r = r_min * (d / r_min).powf((1.0 - l) / 2.0);
        let phi = PI * (b - 0.05) / 0.95;
        // Each corner with the quarter of directions that point into the table.
        let corners = [
            ([t.x[0], t.y[0]], 0.0),
            ([t.x[0], t.y[1]], -PI / 2.0),
            ([t.x[1], t.y[0]], PI / 2.0),
            ([t.x[1], t.y[1]], PI),
        ];
        let bounds = t.bounds(common::Space::Omega4);
        // The best exact answer with both objects reachable, and the best with both merely on
        // the table (the next choice when no reachable one exists).
        let mut reachable: Option<(f64, [f64; 2], [f64; 2])> = None;
        let mut on_table: Option<(f64, [f64; 2], [f64; 2])> = None;
        for (c, a0) in corners {
            for s in 0..=ARC_SAMPLES {
                let a = a0 + PI / 2.0 * s as f64 / ARC_SAMPLES as f64;
                let blue = [c[0] + d_min * a.cos(), c[1] + d_min * a.sin()];
                for sign in [1.0, -1.0] {
                    let green = [
                        blue[0] + r * (sign * phi).cos(),
                        blue[1] + r * (sign * phi).sin(),
                    ];
                    if !self.pair_on_table(blue, green) {
                        continue;
                    }
                    // The sound must really be the goal's: blue's nearest corner must be c.
                    let got = t.burst_sound(blue, green);
                    if bounds.distance(&got, &[f, l, b]) > 1e-9 {
                        continue;
                    }
                    let slack = self.slack(blue, green);
                    let best = if self.pair_feasible(blue, green) {
                        &mut reachable
                    } else {
                        &mut on_table
                    };
                    if best.is_none_or(|(bs, _, _)| slack > bs) {
                        *best = Some((slack, blue, green));
                    }
                }
            }
        }
        if let Some((_, blue, green)) = reachable.or(on_table) {
            return Some((blue, green, true));
        }
        self.nearest_sound([f, l, b])
            .map(|(bl, gr)| (bl, gr, false))
    }

    /// Whether blue at `b` then green at `g` follow the table's rules, reachable or not: both on
    /// the table, blue `clearance` away from green's start, green away from blue.
    pub fn pair_on_table(&self, b: [f64; 2], g: [f64; 2]) -> bool {
        let Some(green) = self.start(1) else {
            return false;
        };
        let c = self.clearance();
        self.table.contains(b) && self.table.contains(g) && dist(b, green) >= c && dist(g, b) >= c
    }

    /// How far a feasible pair is from breaking a rule (m): its distance to the table's edges
    /// and the disks' clearances.
    fn slack(&self, blue: [f64; 2], green: [f64; 2]) -> f64 {
        let t = &self.table;
        let edge = |p: [f64; 2]| {
            (p[0] - t.x[0])
                .min(t.x[1] - p[0])
                .min(p[1] - t.y[0])
                .min(t.y[1] - p[1])
        };
        let from_green = self
            .start(1)
            .map_or(f64::INFINITY, |g| dist(blue, g) - self.clearance());
        edge(blue).min(edge(green)).min(from_green)
    }

    /// The feasible pair whose sound is nearest to `goal`: the pool's nearest, then a compass
    /// search on the four coordinates that keeps the pair feasible.
    fn nearest_sound(&self, goal: [f64; 3]) -> Option<([f64; 2], [f64; 2])> {
        let bounds = self.table.bounds(common::Space::Omega4);
        let dist_to =
            |b: [f64; 2], g: [f64; 2]| bounds.distance(&self.table.burst_sound(b, g), &goal);
        let &(mut blue, mut green, _) = self.pool.iter().min_by(|a, b| {
            bounds
                .distance(&a.2, &goal)
                .total_cmp(&bounds.distance(&b.2, &goal))
        })?;
        let mut best = dist_to(blue, green);
        let mut step = 0.02;
        while step > 2e-4 {
            let mut improved = false;
            for k in 0..4 {
                for sgn in [1.0, -1.0] {
                    let (mut b, mut g) = (blue, green);
                    match k {
                        0 => b[0] += sgn * step,
                        1 => b[1] += sgn * step,
                        2 => g[0] += sgn * step,
                        _ => g[1] += sgn * step,
                    }
                    if self.pair_feasible(b, g) {
                        let dd = dist_to(b, g);
                        if dd < best {
                            best = dd;
                            blue = b;
                            green = g;
                            improved = true;
                        }
                    }
                }
            }
            if !improved {
                step /= 2.0;
            }
        }
        Some((blue, green))
    }
}
