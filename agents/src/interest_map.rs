//! The interest map (paper, section 3.3.2; SAGG-RIAC): per outcome space a tree of regions, each
//! keeping its points in time order with their strategy and interest. The interest of
//! (region, strategy) is the mean of its last W values; a region holding more than N points
//! splits in two where |L| |R| (interest_L - interest_R)^2 is largest. (region, strategy) is chosen
//! by roulette wheel on interest, with a uniform floor so that nothing starves; the goal is uniform
//! in the region. The wheel is a [`SumTree`] per space, changed where an interest changes, so
//! that a choice costs O(log regions) however far the map has split.

use crate::error::StateError;
use crate::layout;
use crate::sum_tree::SumTree;
use common::outcome::MAX_DIMS;
use common::Space;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Point {
    x: [f64; MAX_DIMS],
    strategy: u16,
    interest: f64,
}

/// The running sum is kept as it is (not summed again), so that a checkpoint restores the same
/// means bit for bit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Recent {
    values: VecDeque<f64>,
    sum: f64,
}

impl Recent {
    fn push(&mut self, v: f64, window: usize) {
        self.values.push_back(v);
        self.sum += v;
        if self.values.len() > window {
            self.sum -= self.values.pop_front().unwrap_or(0.0);
        }
    }

    fn mean(&self) -> f64 {
        if self.values.is_empty() {
            0.0
        } else {
            self.sum / self.values.len() as f64
        }
    }
}

/// A region of one space: a box of normalised coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Region {
    pub low: [f64; MAX_DIMS],
    pub high: [f64; MAX_DIMS],
    points: Vec<Point>,
    recent: Vec<Recent>,
}

impl Region {
    fn new(low: [f64; MAX_DIMS], high: [f64; MAX_DIMS], n_strategies: usize) -> Self {
        Region {
            low,
            high,
            points: Vec::new(),
            recent: vec![Recent::default(); n_strategies],
        }
    }

    /// Interest of this region for a strategy.
    pub fn interest(&self, strategy: usize) -> f64 {
        self.recent[strategy].mean()
    }

    /// How many values a strategy's interest here is the mean of (at most the window).
    pub fn samples(&self, strategy: usize) -> usize {
        self.recent[strategy].values.len()
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// A node of a space's tree in 16 bytes, four to a cache line (a descent is a chain of
/// dependent loads, one a level): a split's children are always next to each other (a split
/// appends both, a layout keeps them together), so a split names only its first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NodeForm", into = "NodeForm")]
struct Node {
    /// A split's value: below it, the first child.
    value: f64,
    /// A split's first child, or a leaf's region.
    index: u32,
    /// A split's dimension, or [`LEAF`].
    dim: u32,
}

/// [`Node::dim`] of a leaf.
const LEAF: u32 = u32::MAX;

impl Node {
    fn leaf(region: usize) -> Node {
        Node {
            value: 0.0,
            index: region as u32,
            dim: LEAF,
        }
    }

    /// (Indexes are below 2^32: a map of 2^32 nodes would take 64 GB.)
    fn split(dim: usize, value: f64, first: usize) -> Node {
        Node {
            value,
            index: first as u32,
            dim: dim as u32,
        }
    }

    /// A split's (dimension, value, first child).
    fn as_split(self) -> Option<(usize, f64, usize)> {
        (self.dim != LEAF).then_some((self.dim as usize, self.value, self.index as usize))
    }
}

/// A node as checkpoints store it (the form of the enum this map's nodes were before they were
/// packed, so that older checkpoints still restore).
#[derive(Serialize, Deserialize)]
enum NodeForm {
    Leaf(usize),
    Split {
        dim: usize,
        value: f64,
        left: usize,
        right: usize,
    },
}

impl From<Node> for NodeForm {
    fn from(n: Node) -> NodeForm {
        match n.as_split() {
            None => NodeForm::Leaf(n.index as usize),
            Some((dim, value, left)) => NodeForm::Split {
                dim,
                value,
                left,
                right: left + 1,
            },
        }
    }
}

impl TryFrom<NodeForm> for Node {
    type Error = &'static str;

    fn try_from(n: NodeForm) -> Result<Node, Self::Error> {
        // Below LEAF, so that no index or dimension reads as a leaf's mark.
        let fits = |i: usize| i < LEAF as usize;
        match n {
            NodeForm::Leaf(r) if fits(r) => Ok(Node::leaf(r)),
            NodeForm::Split {
                dim,
                value,
                left,
                right,
            } if fits(dim) && fits(right) && left.checked_add(1) == Some(right) => {
                Ok(Node::split(dim, value, left))
            }
            NodeForm::Leaf(_) => Err("an interest map's leaf names a region out of range"),
            NodeForm::Split { .. } => {
                Err("an interest map's split has children apart or out of range")
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SpaceMap {
    space: Space,
    dims: usize,
    nodes: Vec<Node>,
    regions: Vec<Region>,
}

impl SpaceMap {
    /// The leaf node holding `x`, and its region.
    fn leaf_of(&self, x: &[f64]) -> (usize, usize) {
        let mut n = 0;
        loop {
            let node = self.nodes[n];
            let Some((dim, value, first)) = node.as_split() else {
                return (n, node.index as usize);
            };
            // Without a branch: which side a point falls is a coin toss at every level, and a
            // mispredicted branch cost more than the node's load.
            n = first + 1 - usize::from(x[dim] < value);
        }
    }

    /// Renumbers the nodes depth first ([`crate::layout`]), the tree and its regions' numbers
    /// (which the wheel goes by) unchanged, so that the last levels of a descent share cache
    /// lines.
    fn relayout(&mut self) {
        self.nodes = layout::depth_first(
            &self.nodes,
            |n| n.as_split().map(|(_, _, first)| (first, first + 1)),
            |n, at| {
                if let (Some(_), Some(at)) = (n.as_split(), at) {
                    n.index = at as u32;
                }
            },
        );
    }

    /// Checks a map read from a checkpoint: children after their parent (no cycle), every
    /// region in exactly one leaf, strategies and values in range.
    fn check(&self, n_strategies: usize) -> Result<(), StateError> {
        let bad = |problem: &'static str| {
            Err(StateError::Regions {
                space: self.space,
                problem,
            })
        };
        if self.nodes.is_empty() || self.regions.is_empty() {
            return bad("no region");
        }
        let mut leaves = vec![0usize; self.regions.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            match n.as_split() {
                None if (n.index as usize) < leaves.len() => leaves[n.index as usize] += 1,
                None => return bad("a leaf names a region that does not exist"),
                // The second child is first + 1 (a node's form).
                Some((dim, value, first)) => {
                    if dim >= self.dims
                        || !value.is_finite()
                        || first <= i
                        || first + 1 >= self.nodes.len()
                    {
                        return bad("a malformed split");
                    }
                }
            }
        }
        if leaves.iter().any(|&c| c != 1) {
            return bad("a region is not in exactly one leaf");
        }
        for r in &self.regions {
            if r.recent.len() != n_strategies {
                return bad("a region's interests are not one per strategy");
            }
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            if !finite(&r.low) || !finite(&r.high) {
                return bad("a region's bounds are not finite");
            }
            if r.points.iter().any(|p| {
                p.strategy as usize >= n_strategies || !p.interest.is_finite() || !finite(&p.x)
            }) {
                return bad("a point has a strategy or a value out of range");
            }
        }
        Ok(())
    }
}

/// The interest map of a learner. Serialisable whole, for checkpoints
/// ([`InterestMap::restore`] checks what it reads).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterestMap {
    maps: Vec<SpaceMap>,
    /// allowed[space][strategy]
    allowed: Vec<Vec<bool>>,
    n_strategies: usize,
    window: usize,
    split: usize,
    uniform: f64,
    /// Regions narrower than this (normalised) on every dimension do not split.
    min_width: f64,
    /// Per space, the strategies serving it, in order (derived from `allowed`).
    #[serde(skip)]
    served: Vec<Vec<usize>>,
    /// Per space, the wheel's weights: entry `r * served.len() + j` is the interest (floored at
    /// 0) of region r for the j-th strategy serving the space, the linear walk's order. Derived
    /// from the regions: rebuilt, never stored.
    #[serde(skip)]
    wheels: Vec<SumTree>,
}

/// A choice of the map: a space, a goal in normalised coordinates and a strategy.
#[derive(Debug, Clone, Copy)]
pub struct Choice {
    pub space: Space,
    pub goal: [f64; MAX_DIMS],
    pub strategy: usize,
}

impl InterestMap {
    /// A map with one region per space; `allowed[i][s]` says whether strategy s serves `spaces[i]`.
    pub fn new(
        spaces: &[Space],
        allowed: Vec<Vec<bool>>,
        window: usize,
        split: usize,
        uniform: f64,
    ) -> Self {
        let n_strategies = allowed.first().map_or(0, |a| a.len());
        let maps = spaces
            .iter()
            .map(|&s| SpaceMap {
                space: s,
                dims: s.dims(),
                nodes: vec![Node::leaf(0)],
                regions: vec![Region::new([0.0; MAX_DIMS], [1.0; MAX_DIMS], n_strategies)],
            })
            .collect();
        let served = served_by(&allowed, n_strategies);
        let mut map = InterestMap {
            maps,
            allowed,
            n_strategies,
            window,
            split,
            uniform,
            min_width: 1e-3,
            served,
            wheels: Vec::new(),
        };
        map.rebuild_wheels();
        map
    }

    /// Every wheel from the regions' interests.
    fn rebuild_wheels(&mut self) {
        self.wheels = (0..self.maps.len())
            .map(|i| {
                let mut w = SumTree::default();
                // Highest entry first, so that the tree grows once.
                for r in (0..self.maps[i].regions.len()).rev() {
                    self.set_weights(&mut w, i, r);
                }
                w
            })
            .collect();
    }

    /// Region r's entries of space i's wheel, from its interests.
    fn set_weights(&self, wheel: &mut SumTree, i: usize, r: usize) {
        let k = self.served[i].len();
        let region = &self.maps[i].regions[r];
        for (j, &s) in self.served[i].iter().enumerate() {
            wheel.set(r * k + j, region.interest(s));
        }
    }

    /// Space i's wheel after region r split into r and `rr`.
    fn update_wheel(&mut self, i: usize, r: usize, rr: usize) {
        let mut wheel = std::mem::take(&mut self.wheels[i]);
        self.set_weights(&mut wheel, i, r);
        self.set_weights(&mut wheel, i, rr);
        self.wheels[i] = wheel;
    }

    /// Number of regions per space, in the map's space order.
    pub fn region_counts(&self) -> Vec<(Space, usize)> {
        self.maps
            .iter()
            .map(|m| (m.space, m.regions.len()))
            .collect()
    }

    /// Every region of a space.
    pub fn regions(&self, s: Space) -> &[Region] {
        self.maps
            .iter()
            .find(|m| m.space == s)
            .map_or(&[], |m| m.regions.as_slice())
    }

    fn uniform_in(&self, m: &SpaceMap, r: &Region, rng: &mut impl Rng) -> [f64; MAX_DIMS] {
        let mut g = [0.0; MAX_DIMS];
        for (d, v) in g.iter_mut().enumerate().take(m.dims) {
            *v = if r.high[d] > r.low[d] {
                rng.random_range(r.low[d]..r.high[d])
            } else {
                r.low[d]
            };
        }
        g
    }

    /// Uniform choice: a space, a goal in it and a strategy serving it.
    pub fn choose_uniform(&self, rng: &mut impl Rng) -> Option<Choice> {
        let (i, s) = self.uniform_space_and_strategy(rng)?;
        let m = &self.maps[i];
        let root = Region::new([0.0; MAX_DIMS], [1.0; MAX_DIMS], 0);
        Some(Choice {
            space: m.space,
            goal: self.uniform_in(m, &root, rng),
            strategy: s,
        })
    }

    /// A space drawn uniformly among those some strategy serves, then a strategy serving it:
    /// a space counts once however many regions it has split into, so that as one space splits
    /// into many regions the others (one region each, often the complex ones) are not starved.
    fn uniform_space_and_strategy(&self, rng: &mut impl Rng) -> Option<(usize, usize)> {
        let spaces = self.served.iter().filter(|s| !s.is_empty()).count();
        if spaces == 0 {
            return None;
        }
        let nth = rng.random_range(0..spaces);
        let (i, served) = self
            .served
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.is_empty())
            .nth(nth)?;
        let s = served[rng.random_range(0..served.len())];
        Some((i, s))
    }

    /// Roulette wheel on (region, strategy) interest; with probability `uniform` (or when nothing
    /// has interest yet) a uniform draw instead: a space, then a region of it, then a strategy
    /// serving it (`uniform_space_and_strategy`).
    pub fn choose(&self, rng: &mut impl Rng) -> Option<Choice> {
        let count: usize = (0..self.maps.len())
            .map(|i| self.maps[i].regions.len() * self.served[i].len())
            .sum();
        if count == 0 {
            return None;
        }
        let total = self.wheels.iter().fold(0.0f64, |t, w| t + w.total());
        let (i, r, s) = if total <= 0.0 || rng.random::<f64>() < self.uniform {
            let (i, s) = self.uniform_space_and_strategy(rng)?;
            (i, rng.random_range(0..self.maps[i].regions.len()), s)
        } else {
            let mut t = rng.random::<f64>() * total;
            let mut picked = None;
            for (i, w) in self.wheels.iter().enumerate() {
                if t < w.total() {
                    picked = w.find(t).map(|e| (i, e));
                    break;
                }
                t -= w.total();
            }
            // Past the end only by rounding: the last space with interest, its last entry
            // with interest (find keeps to the side that has weight).
            let (i, e) = picked.or_else(|| {
                let (i, w) = self
                    .wheels
                    .iter()
                    .enumerate()
                    .rev()
                    .find(|(_, w)| w.total() > 0.0)?;
                w.find(w.total()).map(|e| (i, e))
            })?;
            let k = self.served[i].len();
            (i, e / k, self.served[i][e % k])
        };
        let m = &self.maps[i];
        Some(Choice {
            space: m.space,
            goal: self.uniform_in(m, &m.regions[r], rng),
            strategy: s,
        })
    }

    /// Replaces this map's regions and points with those of `saved` (a checkpoint's), after
    /// checking that it is a map of the same spaces, strategies and parameters and that its trees
    /// are well formed (no panic nor endless walk on a bad file).
    pub fn restore(&mut self, saved: InterestMap) -> Result<(), StateError> {
        if saved.allowed != self.allowed || saved.n_strategies != self.n_strategies {
            return Err(StateError::Strategies);
        }
        if saved.window != self.window
            || saved.split != self.split
            || saved.uniform.to_bits() != self.uniform.to_bits()
            || saved.min_width.to_bits() != self.min_width.to_bits()
        {
            return Err(StateError::MapParameters);
        }
        if saved.maps.len() != self.maps.len() {
            return Err(StateError::Spaces);
        }
        for (a, b) in saved.maps.iter().zip(&self.maps) {
            if a.space != b.space || a.dims != b.dims {
                return Err(StateError::Spaces);
            }
            a.check(self.n_strategies)?;
        }
        self.maps = saved.maps;
        self.rebuild_wheels();
        Ok(())
    }

    /// Adds a point of `space` (normalised coordinates) with the interest it got from `strategy`.
    pub fn add(&mut self, space: Space, x: &[f64], strategy: usize, interest: f64) {
        let (window, split, min_width) = (self.window, self.split, self.min_width);
        let Some(i) = self.maps.iter().position(|m| m.space == space) else {
            return;
        };
        let m = &mut self.maps[i];
        let mut p = [0.0; MAX_DIMS];
        for d in 0..m.dims {
            p[d] = x[d].clamp(0.0, 1.0);
        }
        let (node, r) = m.leaf_of(&p);
        let before = m.regions.len();
        let region = &mut m.regions[r];
        region.points.push(Point {
            x: p,
            strategy: strategy as u16,
            interest,
        });
        region.recent[strategy].push(interest, window);
        if region.points.len() > split {
            split_region(m, node, r, window, min_width, self.n_strategies);
        }
        if self.maps[i].regions.len() > before {
            self.update_wheel(i, r, before);
        } else if let Some(j) = self.served[i].iter().position(|&s| s == strategy) {
            // Only this strategy's interest in the region changed: its entry alone (setting
            // the others to what they hold would leave the wheel as it is, at k times the cost).
            let k = self.served[i].len();
            let v = self.maps[i].regions[r].interest(strategy);
            self.wheels[i].set(r * k + j, v);
        }
    }
}

/// Per space, the strategies `allowed` to serve it, in order.
fn served_by(allowed: &[Vec<bool>], n_strategies: usize) -> Vec<Vec<usize>> {
    allowed
        .iter()
        .map(|a| (0..n_strategies).filter(|&s| a[s]).collect())
        .collect()
}

/// Splits region `r` of `m` in two where |L| |R| (mean_L - mean_R)^2 is largest; the widest
/// dimension's middle when the interests do not tell the halves apart. `node` is the leaf node
/// of `r` (found on the way down: searching the nodes for it cost as much as the map had).
fn split_region(
    m: &mut SpaceMap,
    node: usize,
    r: usize,
    window: usize,
    min_width: f64,
    n_strategies: usize,
) {
    let region = &m.regions[r];
    let n = region.points.len();
    let mut best: Option<(f64, usize, f64)> = None;
    for d in 0..m.dims {
        if region.high[d] - region.low[d] < 2.0 * min_width {
            continue;
        }
        // The points in the order of a stable sort by coordinate: (coordinate, index) sorted
        // as one integer, the coordinate's bits in f64::total_cmp's order above the index
        // (a sort of integers, where a sort of tuples compared by total_cmp cost 4 times more).
        let mut order: Vec<u128> = (region.points.iter().enumerate())
            .map(|(i, p)| (u128::from(total_order_bits(p.x[d])) << 64) | i as u128)
            .collect();
        order.sort_unstable();
        let at = |k: usize| &region.points[order[k] as u64 as usize];
        let total: f64 = region.points.iter().map(|p| p.interest).sum();
        let mut left = 0.0;
        for k in 1..n {
            left += at(k - 1).interest;
            let (xa, xb) = (at(k - 1).x[d], at(k).x[d]);
            if xb <= xa {
                continue;
            }
            let value = (xa + xb) / 2.0;
            if value - region.low[d] < min_width || region.high[d] - value < min_width {
                continue;
            }
            let (nl, nr) = (k as f64, (n - k) as f64);
            let gain = nl * nr * (left / nl - (total - left) / nr).powi(2);
            if best.is_none_or(|b| gain > b.0) {
                best = Some((gain, d, value));
            }
        }
    }
    let (dim, value) = match best {
        Some((g, d, v)) if g > 0.0 => (d, v),
        _ => {
            let d = (0..m.dims)
                .max_by(|&a, &b| {
                    (region.high[a] - region.low[a]).total_cmp(&(region.high[b] - region.low[b]))
                })
                .unwrap_or(0);
            if region.high[d] - region.low[d] < 2.0 * min_width {
                return;
            }
            (d, (region.low[d] + region.high[d]) / 2.0)
        }
    };
    let old = std::mem::replace(
        &mut m.regions[r],
        Region::new([0.0; MAX_DIMS], [0.0; MAX_DIMS], 0),
    );
    let mut high_l = old.high;
    high_l[dim] = value;
    let mut low_r = old.low;
    low_r[dim] = value;
    let mut left = Region::new(old.low, high_l, n_strategies);
    let mut right = Region::new(low_r, old.high, n_strategies);
    // Room for each half's points at once (they were pushed one by one into growing vectors).
    let below = old.points.iter().filter(|p| p.x[dim] < value).count();
    left.points.reserve_exact(below);
    right.points.reserve_exact(n - below);
    for p in &old.points {
        let side = if p.x[dim] < value {
            &mut left
        } else {
            &mut right
        };
        side.points.push(*p);
        side.recent[p.strategy as usize].push(p.interest, window);
    }
    let rr = m.regions.len();
    m.regions[r] = left;
    m.regions.push(right);
    let ln = m.nodes.len();
    m.nodes.push(Node::leaf(r));
    m.nodes.push(Node::leaf(rr));
    m.nodes[node] = Node::split(dim, value, ln);
    if layout::due(ln, m.nodes.len()) {
        m.relayout();
    }
}

/// `x`'s bits as an unsigned integer ordered as [`f64::total_cmp`] orders the floats.
fn total_order_bits(x: f64) -> u64 {
    let bits = x.to_bits() as i64;
    // total_cmp's own transformation (negative floats' magnitude bits flipped), compared as a
    // signed integer; the sign bit flipped makes the unsigned order the same.
    ((bits ^ (((bits >> 63) as u64) >> 1) as i64) as u64) ^ (1 << 63)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn regions_split_between_high_and_low_interest_and_the_wheel_follows() {
        let mut map = InterestMap::new(&[Space::Omega0], vec![vec![true]], 20, 100, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for i in 0..101 {
            let x = (i as f64 + 0.5) / 101.0;
            map.add(Space::Omega0, &[x, 0.5], 0, if x < 0.3 { 1.0 } else { 0.0 });
        }
        let regions = map.regions(Space::Omega0);
        assert_eq!(regions.len(), 2);
        let boundary = regions[0].high[0];
        assert!(
            (boundary - 0.3).abs() < 0.02,
            "split near the interest edge: {boundary}"
        );
        let picks = (0..200)
            .filter_map(|_| map.choose(&mut rng))
            .filter(|c| c.goal[0] < boundary)
            .count();
        assert_eq!(
            picks, 200,
            "only the interesting region is picked without a uniform floor"
        );
    }

    #[test]
    fn strategies_only_serve_their_spaces() {
        let map = InterestMap::new(
            &[Space::Omega0, Space::Omega1],
            vec![vec![true, false], vec![true, true]],
            20,
            100,
            1.0,
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        for _ in 0..100 {
            let c = map.choose(&mut rng).unwrap();
            assert!(!(c.space == Space::Omega0 && c.strategy == 1));
        }
    }

    /// The linear walk the wheels replace (this module before them, kept as the reference):
    /// every (space, region, strategy) entry in order, summed, then walked.
    fn linear_choose(map: &InterestMap, rng: &mut impl Rng) -> Option<Choice> {
        let entries = || {
            map.maps.iter().enumerate().flat_map(move |(i, m)| {
                m.regions.iter().enumerate().flat_map(move |(r, region)| {
                    (0..map.n_strategies)
                        .filter(move |&s| map.allowed[i][s])
                        .map(move |s| (i, r, s, region.interest(s).max(0.0)))
                })
            })
        };
        let (count, total) = entries().fold((0usize, 0.0f64), |(n, t), e| (n + 1, t + e.3));
        if count == 0 {
            return None;
        }
        let (i, r, s) = if total <= 0.0 || rng.random::<f64>() < map.uniform {
            let (i, s) = map.uniform_space_and_strategy(rng)?;
            (i, rng.random_range(0..map.maps[i].regions.len()), s)
        } else {
            let mut t = rng.random::<f64>() * total;
            let picked = entries().find(|e| {
                if t < e.3 {
                    return true;
                }
                t -= e.3;
                false
            });
            let (i, r, s, _) = picked.or_else(|| entries().last())?;
            (i, r, s)
        };
        let m = &map.maps[i];
        Some(Choice {
            space: m.space,
            goal: map.uniform_in(m, &m.regions[r], rng),
            strategy: s,
        })
    }

    /// A map split into hundreds of regions over three spaces, some strategies not serving some
    /// spaces, interests changing between draws: every choice of the wheels is the linear walk's,
    /// and so is every draw of the generator after it; a restored map chooses the same.
    #[test]
    fn the_wheels_choose_as_the_linear_walk() {
        let spaces = [Space::Omega0, Space::Omega3, Space::Omega4];
        let allowed = vec![
            vec![true, true, false],
            vec![true, false, true],
            vec![false, true, true],
        ];
        let mut map = InterestMap::new(&spaces, allowed, 20, 10, 0.1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for step in 0..6000 {
            let space = spaces[rng.random_range(0..3)];
            let x: Vec<f64> = (0..space.dims())
                .map(|_| rng.random_range(0.0..1.0))
                .collect();
            let strategy = rng.random_range(0..3);
            let interest = rng.random_range(-0.2..1.0) * x[0];
            map.add(space, &x, strategy, interest);
            let mut a = rng.clone();
            let mut b = rng.clone();
            let (got, want) = (map.choose(&mut a), linear_choose(&map, &mut b));
            let key = |c: Option<Choice>| c.map(|c| (c.space, c.strategy, c.goal));
            assert_eq!(key(got), key(want), "step {step}");
            assert_eq!(a.random::<u64>(), b.random::<u64>(), "step {step}");
            rng = a;
        }
        assert!(map.regions(Space::Omega0).len() > 100);
        let mut restored = InterestMap::new(
            &spaces,
            map.allowed.clone(),
            map.window,
            map.split,
            map.uniform,
        );
        let saved: InterestMap = bincode::serde::decode_from_slice(
            &bincode::serde::encode_to_vec(&map, bincode::config::standard()).unwrap(),
            bincode::config::standard(),
        )
        .unwrap()
        .0;
        restored.restore(saved).unwrap();
        assert_eq!(restored, map, "the wheels rebuilt are the ones the run had");
    }

    /// A map's nodes laid out again hold the same tree: every point is in the region it was in,
    /// and the map still passes a checkpoint's checks.
    #[test]
    fn a_relayout_keeps_every_region() {
        let mut map = InterestMap::new(&[Space::Omega3], vec![vec![true]], 20, 10, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut point = || -> [f64; 4] { std::array::from_fn(|_| rng.random_range(0.0..1.0)) };
        for i in 0..5000 {
            let x = point();
            map.add(Space::Omega3, &x, 0, x[0] * (i % 7) as f64);
        }
        let grown = &map.maps[0];
        let mut laid = grown.clone();
        laid.relayout();
        assert_ne!(laid.nodes, grown.nodes, "grown past its last layout");
        assert_eq!(laid.nodes.len(), grown.nodes.len());
        laid.check(1).unwrap();
        for _ in 0..20_000 {
            let x = point();
            assert_eq!(laid.leaf_of(&x).1, grown.leaf_of(&x).1);
        }
    }

    /// The uniform floor draws a space first: omega0 split into hundreds of regions gets no more
    /// of it than omega3 with its one region.
    #[test]
    fn the_uniform_floor_starves_no_space() {
        let spaces = [Space::Omega0, Space::Omega3];
        let mut map = InterestMap::new(&spaces, vec![vec![true, true]; 2], 20, 10, 1.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..5000 {
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            map.add(Space::Omega0, &p, 0, rng.random_range(0.0..1.0));
        }
        let regions = map.regions(Space::Omega0).len();
        assert!(regions > 100, "omega0 split into {regions} regions");
        assert_eq!(map.regions(Space::Omega3).len(), 1);
        let draws = 4000;
        let omega3 = (0..draws)
            .filter_map(|_| map.choose(&mut rng))
            .filter(|c| c.space == Space::Omega3)
            .count();
        let share = omega3 as f64 / draws as f64;
        assert!(
            (share - 0.5).abs() < 0.05,
            "omega3 drawn {share} of the time"
        );
    }

    /// The split's sort key orders coordinates as f64::total_cmp does, over signed zeros,
    /// subnormals, infinities and NaNs of both signs.
    #[test]
    fn the_sort_key_orders_as_total_cmp() {
        let xs = [
            f64::NEG_INFINITY,
            -1.5,
            -f64::MIN_POSITIVE,
            -5e-324,
            -0.0,
            0.0,
            5e-324,
            f64::MIN_POSITIVE,
            0.25,
            0.5000000000000001,
            1.0,
            f64::MAX,
            f64::INFINITY,
            f64::NAN,
            -f64::NAN,
        ];
        for a in xs {
            for b in xs {
                assert_eq!(
                    total_order_bits(a).cmp(&total_order_bits(b)),
                    a.total_cmp(&b),
                    "{a:?} against {b:?}"
                );
            }
        }
    }

    /// Nodes are stored in their enum form (that of checkpoints written before they were
    /// packed): a map's nodes read back are the same, and a split whose children are apart, or
    /// an index that would read as a leaf's mark, is refused, not misread.
    #[test]
    fn nodes_keep_their_stored_form() {
        let code = |v: &Vec<NodeForm>| {
            bincode::serde::encode_to_vec(v, bincode::config::standard()).unwrap()
        };
        let read = |bytes: &[u8]| {
            bincode::serde::decode_from_slice::<Vec<Node>, _>(bytes, bincode::config::standard())
                .map(|(n, _)| n)
        };
        let stored = vec![
            NodeForm::Split {
                dim: 1,
                value: 0.25,
                left: 1,
                right: 2,
            },
            NodeForm::Leaf(0),
            NodeForm::Leaf(1),
        ];
        let nodes = read(&code(&stored)).unwrap();
        assert_eq!(
            nodes,
            vec![Node::split(1, 0.25, 1), Node::leaf(0), Node::leaf(1)]
        );
        let again: Vec<NodeForm> = nodes.iter().map(|&n| n.into()).collect();
        assert_eq!(code(&again), code(&stored));
        for bad in [
            NodeForm::Split {
                dim: 0,
                value: 0.5,
                left: 1,
                right: 3,
            },
            NodeForm::Split {
                dim: 0,
                value: 0.5,
                left: usize::MAX,
                right: 0,
            },
            NodeForm::Split {
                dim: LEAF as usize,
                value: 0.5,
                left: 1,
                right: 2,
            },
            NodeForm::Leaf(LEAF as usize),
        ] {
            assert!(read(&code(&vec![bad])).is_err());
        }
    }
}
