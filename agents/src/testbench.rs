//! The testbench (paper, section 4.4): goals spread uniformly over the reachable part of each
//! outcome space, disjoint from every teacher's demonstrations, made once from a fixed seed.
//!
//! Reachable table points come from the teachers' inverse kinematics (a 1 cm grid of the table
//! where the end effector, held vertical, reaches the top without collision); object goals keep
//! the other object's initial place clear (2R), object pairs are at least 2R apart, sounds are those
//! of reachable object pairs, maintained sounds add a reachable touch.

use common::outcome::MAX_DIMS;
use common::teacher::Teacher;
use common::{Setup, Space};
use rand::Rng;
use std::sync::Arc;
use thiserror::Error;

/// Grid step of the reachable-point map (m).
const REACH_STEP: f64 = 0.01;
/// Goals closer than this (normalised) to a teacher's demo outcome are drawn again.
const DEMO_CLEARANCE: f64 = 0.005;

#[derive(Debug, Error)]
pub enum TestbenchError {
    #[error("setup {0}: no point of the table is reachable: no testbench can be made")]
    Unreachable(String),
    #[error("setup {setup}: could not draw {space} goals (reachable objects' places, clear of the teachers' demos)")]
    Crowded { setup: String, space: Space },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    pub space: Space,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct Testbench {
    pub goals: Vec<Goal>,
}

impl Testbench {
    /// The testbench of a setup, with its teachers' demos excluded.
    pub fn build(
        setup: &Setup,
        teachers: &[Arc<dyn Teacher>],
    ) -> Result<Testbench, TestbenchError> {
        let world = setup.world();
        let table = world.table();
        let spec = &setup.config.testbench;
        let reach = teachers::ik::reachable_table_points(world, REACH_STEP);
        if reach.is_empty() {
            return Err(TestbenchError::Unreachable(setup.name.clone()));
        }
        let demos: Vec<(Space, [f64; MAX_DIMS])> = teachers
            .iter()
            .flat_map(|t| t.repertoire())
            .map(|d| (d.space(), world.bounds(d.space()).normalise(d.outcome())))
            .collect();
        let mut rng = common::seeded_rng(spec.seed);
        let spaces = world.spaces();
        let (per, extra) = (spec.goals / spaces.len(), spec.goals % spaces.len());
        let r2 = 2.0 * table.object_radius;
        let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let mut point = |rng: &mut common::Rng| -> [f64; 2] {
            let p = reach[rng.random_range(0..reach.len())];
            let h = REACH_STEP / 2.0;
            [
                (p[0] + rng.random_range(-h..h)).clamp(table.x[0], table.x[1]),
                (p[1] + rng.random_range(-h..h)).clamp(table.y[0], table.y[1]),
            ]
        };
        let objects = table.objects.clone();
        // An object pair that can be reached by moving one object then the other (`None` when
        // the reachable part of the table has room for none).
        let pair = |rng: &mut common::Rng, point: &mut dyn FnMut(&mut common::Rng) -> [f64; 2]| {
            (0..10_000).find_map(|_| {
                let (b, g) = (point(rng), point(rng));
                (dist(b, g) >= r2 && (dist(b, objects[1]) >= r2 || dist(g, objects[0]) >= r2))
                    .then_some((b, g))
            })
        };
        let crowded = |space| TestbenchError::Crowded {
            setup: setup.name.clone(),
            space,
        };
        let mut goals = Vec::with_capacity(spec.goals);
        for (i, &space) in spaces.iter().enumerate() {
            let n = per + usize::from(i < extra);
            let bounds = world.bounds(space);
            let mut made = 0;
            let mut tries = 0;
            while made < n {
                tries += 1;
                if tries > 100 * n + 1000 {
                    return Err(crowded(space));
                }
                let values: Vec<f64> = match space {
                    Space::Omega0 => point(&mut rng).to_vec(),
                    Space::Omega1 => {
                        let p = point(&mut rng);
                        if dist(p, objects[1]) < r2 {
                            continue;
                        }
                        p.to_vec()
                    }
                    Space::Omega2 => {
                        let p = point(&mut rng);
                        if dist(p, objects[0]) < r2 {
                            continue;
                        }
                        p.to_vec()
                    }
                    Space::Omega3 => {
                        let (b, g) = pair(&mut rng, &mut point).ok_or_else(|| crowded(space))?;
                        vec![b[0], b[1], g[0], g[1]]
                    }
                    Space::Omega4 => {
                        let (b, g) = pair(&mut rng, &mut point).ok_or_else(|| crowded(space))?;
                        table.burst_sound(b, g).to_vec()
                    }
                    Space::Omega5 => {
                        let (b, g) = pair(&mut rng, &mut point).ok_or_else(|| crowded(space))?;
                        let t = point(&mut rng);
                        let [f, l, bb] = table.burst_sound(b, g);
                        vec![f, l, bb, dist(t, g) / table.diagonal()]
                    }
                };
                let vn = bounds.normalise(&values);
                let near_demo = demos.iter().any(|(s, d)| {
                    *s == space && bounds_dist(&vn, d, space.dims()) < DEMO_CLEARANCE
                });
                if near_demo {
                    continue;
                }
                goals.push(Goal { space, values });
                made += 1;
            }
        }
        Ok(Testbench { goals })
    }

    /// The goals of one space.
    pub fn of(&self, s: Space) -> impl Iterator<Item = &Goal> {
        self.goals.iter().filter(move |g| g.space == s)
    }

    /// The first `n` goals of every space (the execution-mode sample).
    pub fn sample(&self, n: usize) -> Vec<&Goal> {
        let mut out = Vec::new();
        let mut spaces: Vec<Space> = self.goals.iter().map(|g| g.space).collect();
        spaces.dedup();
        for s in spaces {
            out.extend(self.of(s).take(n));
        }
        out
    }
}

fn bounds_dist(a: &[f64; MAX_DIMS], b: &[f64; MAX_DIMS], dims: usize) -> f64 {
    (0..dims).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}
