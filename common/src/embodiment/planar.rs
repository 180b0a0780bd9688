//! The planar n-joint arm of the classic goal-babbling literature.
//!
//! A primitive's parameters are the n joint angles (relative to the previous segment), each in
//! [-angle_max, angle_max]; segment i has a length proportional to ratio^-i, the lengths summing
//! to one. The hand at the end of each primitive, with seeded Gaussian noise, is the touch when it
//! lies on the table; otherwise the primitive ends in the air.

use super::{Embodiment, PrimitiveEnd, Trajectory};
use crate::table::TableConfig;
use rand::RngCore;
use rand_distr::{Distribution, Normal};

#[derive(Debug, Clone)]
pub struct PlanarArm {
    lengths: Vec<f64>,
    angle_max: f64,
    noise: Option<Normal<f64>>,
    table: TableConfig,
}

impl PlanarArm {
    /// `joints` segments with lengths ~ ratio^-i summing to 1; hand noise of standard deviation `noise`.
    pub fn new(joints: usize, ratio: f64, angle_max: f64, noise: f64, table: TableConfig) -> Self {
        let raw: Vec<f64> = (0..joints).map(|i| ratio.powi(-(i as i32))).collect();
        let total: f64 = raw.iter().sum();
        PlanarArm {
            lengths: raw.iter().map(|l| l / total).collect(),
            angle_max,
            noise: (noise > 0.0)
                .then(|| Normal::new(0.0, noise).expect("noise is validated finite and > 0")),
            table,
        }
    }

    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The hand's position for joint angles `q` (radians), without noise.
    pub fn hand(&self, q: &[f64]) -> [f64; 2] {
        let (mut x, mut y, mut a) = (0.0, 0.0, 0.0);
        for (l, qi) in self.lengths.iter().zip(q) {
            a += qi;
            x += l * a.cos();
            y += l * a.sin();
        }
        [x, y]
    }

    /// Joint angles for normalised parameters.
    pub fn angles(&self, primitive: &[f64]) -> Vec<f64> {
        primitive.iter().map(|p| p * self.angle_max).collect()
    }
}

impl Embodiment for PlanarArm {
    fn primitive_dim(&self) -> usize {
        self.lengths.len()
    }

    fn start_state(&self) -> Vec<f64> {
        vec![0.0; self.lengths.len()]
    }

    fn run_primitive(
        &self,
        state: &mut [f64],
        primitive: &[f64],
        rng: &mut dyn RngCore,
        trace: Option<&mut Trajectory>,
    ) -> PrimitiveEnd {
        for (s, p) in state.iter_mut().zip(primitive) {
            *s = p * self.angle_max;
        }
        if let Some(t) = trace {
            t.push(state.to_vec());
        }
        let mut hand = self.hand(state);
        if let Some(n) = &self.noise {
            hand[0] += n.sample(rng);
            hand[1] += n.sample(rng);
        }
        if self.table.contains(hand) {
            PrimitiveEnd::Touch(hand)
        } else {
            PrimitiveEnd::Air
        }
    }

    fn as_planar(&self) -> Option<&PlanarArm> {
        Some(self)
    }
}
