//! A sum tree: the roulette wheel of the interest map in O(log n) per draw and per change.
//!
//! Non-negative weights sit at the leaves of a complete binary tree stored as an array
//! (node v's children are 2v and 2v + 1, leaf i is node `capacity + i`); every inner node holds
//! the sum of its two children, recomputed from them whenever a leaf below changes. The tree is
//! therefore a function of its weights and capacity alone, whatever the order of the changes:
//! a tree rebuilt from a checkpoint's weights is the one the run had, bit for bit.
//!
//! [`SumTree::find`] walks down from the root as the linear wheel walks along the weights
//! (subtracting what it passes), so that it picks the same weight as the linear walk wherever
//! rounding does not tell them apart: only the order in which the floating-point sums are taken
//! differs (pairwise here, left to right there).

/// Weights at indexes 0..len, summed in a binary tree.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SumTree {
    /// Leaves in the tree; a power of two (or 0 while empty).
    capacity: usize,
    len: usize,
    /// nodes[1] is the root; nodes[capacity + i] is weight i. nodes[0] is unused.
    nodes: Vec<f64>,
}

impl SumTree {
    /// Number of weights.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sum of every weight.
    pub fn total(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            self.nodes[1]
        }
    }

    /// Weight `i` (0 past the end).
    pub fn get(&self, i: usize) -> f64 {
        if i < self.len {
            self.nodes[self.capacity + i]
        } else {
            0.0
        }
    }

    /// Sets weight `i`, growing the tree (new weights 0) when `i` is past its end. Negative and
    /// non-finite weights count as 0, as the wheel's floor of interest does.
    pub fn set(&mut self, i: usize, w: f64) {
        let w = if w.is_finite() { w.max(0.0) } else { 0.0 };
        if i >= self.capacity {
            self.grow((i + 1).next_power_of_two());
        }
        self.len = self.len.max(i + 1);
        let mut v = self.capacity + i;
        self.nodes[v] = w;
        while v > 1 {
            v /= 2;
            self.nodes[v] = self.nodes[2 * v] + self.nodes[2 * v + 1];
        }
    }

    /// Moves the leaves into a tree of `capacity` leaves and sums every inner node again.
    fn grow(&mut self, capacity: usize) {
        let mut nodes = vec![0.0; 2 * capacity];
        if self.capacity > 0 {
            nodes[capacity..capacity + self.len]
                .copy_from_slice(&self.nodes[self.capacity..self.capacity + self.len]);
        }
        for v in (1..capacity).rev() {
            nodes[v] = nodes[2 * v] + nodes[2 * v + 1];
        }
        self.capacity = capacity;
        self.nodes = nodes;
    }

    /// The weight where `t` falls, `t` in [0, total): the first index whose running sum exceeds
    /// `t`. Always a positive weight, also when rounding puts `t` at or past the end of a
    /// subtree (the walk then keeps to the side that has weight). `None` when every weight is 0.
    pub fn find(&self, mut t: f64) -> Option<usize> {
        if self.total() <= 0.0 {
            return None;
        }
        let mut v = 1;
        while v < self.capacity {
            let (left, right) = (self.nodes[2 * v], self.nodes[2 * v + 1]);
            if (t < left || right <= 0.0) && left > 0.0 {
                v *= 2;
            } else {
                t -= left;
                v = 2 * v + 1;
            }
        }
        Some(v - self.capacity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The linear wheel the tree replaces: the first weight whose running sum exceeds t.
    fn linear(weights: &[f64], mut t: f64) -> Option<usize> {
        for (i, &w) in weights.iter().enumerate() {
            if t < w {
                return Some(i);
            }
            t -= w;
        }
        None
    }

    /// Random weights, a quarter of them zero, changed and grown at random: every draw picks what
    /// the linear walk picks, the total is the sum, and a tree built again from the weights is
    /// the same tree.
    #[test]
    fn draws_as_the_linear_wheel_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut tree = SumTree::default();
        let mut weights: Vec<f64> = Vec::new();
        let mut differ = 0;
        for step in 0..20_000 {
            let i = if weights.is_empty() || rng.random_bool(0.05) {
                weights.len()
            } else {
                rng.random_range(0..weights.len())
            };
            let w = if rng.random_bool(0.25) {
                0.0
            } else {
                rng.random_range(0.0..1.0)
            };
            if i == weights.len() {
                weights.push(w);
            } else {
                weights[i] = w;
            }
            tree.set(i, w);
            let total: f64 = weights.iter().sum();
            assert!((tree.total() - total).abs() <= 1e-9 * total.max(1.0));
            let t = rng.random::<f64>() * tree.total();
            let got = tree.find(t);
            if weights.iter().all(|&w| w == 0.0) {
                assert_eq!(got, None);
                continue;
            }
            if got != linear(&weights, t) {
                differ += 1;
            }
            let g = got.expect("some weight is positive");
            assert!(weights[g] > 0.0, "step {step}: picked a zero weight");
            if step % 1000 == 0 {
                let mut again = SumTree::default();
                for (j, &w) in weights.iter().enumerate().rev() {
                    again.set(j, w);
                }
                assert_eq!(again, tree, "a function of its weights");
            }
        }
        assert_eq!(differ, 0, "draws that rounding told apart");
    }

    #[test]
    fn an_empty_or_zero_wheel_picks_nothing_and_bad_weights_count_zero() {
        let mut tree = SumTree::default();
        assert_eq!(tree.find(0.0), None);
        tree.set(3, 0.0);
        assert_eq!(tree.len(), 4);
        assert_eq!(tree.find(0.0), None);
        tree.set(1, f64::NAN);
        tree.set(2, -1.0);
        assert_eq!(tree.total(), 0.0);
        tree.set(2, 0.5);
        // Past the end by rounding: still the one positive weight.
        assert_eq!(tree.find(0.5), Some(2));
        assert_eq!(tree.find(7.0), Some(2));
    }
}
