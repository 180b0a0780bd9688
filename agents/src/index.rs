//! Nearest-neighbour search over normalised outcomes: one k-d tree per index, grown point by
//! point.
//!
//! A learner inserts one record an iteration and queries a few times in between, so the tree is
//! incremental: a point goes down to its leaf, and a leaf of more than [`LEAF`] points is split
//! at the median of its widest coordinate. Copies of one point (the same touch, objects left in
//! place: normal in SGIM-PB) never split; such a leaf offers only its first k. A tree grown
//! deeper than twice a balanced one is rebuilt from its points, so that drifting outcomes cannot
//! turn it into a list.
//!
//! Answers are a full sort's first k in (squared distance, insertion order): ties are broken by
//! insertion order everywhere, so an answer depends on the points stored, never on the tree's
//! shape. A query carries the k-th distance found so far and skips every subtree beyond it.
//!
//! A point may carry the length of its record: every node keeps the set of lengths under it,
//! so that a search among one length's points, and M's search of least perf = d gamma^n
//! (`perf_index.rs`), skip the subtrees that cannot hold their answer.

use crate::layout;
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::cell::{Cell, RefCell};

/// Points a leaf holds before it is split (copies of one point excepted).
const LEAF: usize = 16;

/// One neighbour: squared normalised distance, the caller's item id and the point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub dist2: f64,
    pub item: u32,
    pub point: [f64; 4],
}

/// What a search offers its candidates to: (squared distance, insertion index) pairs, kept in
/// the total order of both (indexes are unique), so that the answer is a full sort's first k
/// whatever the order of the offers.
trait Collect {
    /// Whether nothing at a squared distance of `d2` or more can be kept: a subtree at least
    /// that far is skipped.
    fn beyond(&self, d2: f64) -> bool;
    fn offer(&mut self, d2: f64, idx: u32);
    /// A uniform leaf's copies, all at `d2`, their insertion indexes in order.
    fn offer_copies(&mut self, d2: f64, copies: impl Iterator<Item = u32>);
}

fn less(a: &(f64, usize), b: &(f64, usize)) -> bool {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).is_lt()
}

/// The `k` least (distance, index) pairs offered so far, in order, without collecting or sorting
/// more than k.
struct Nearest {
    k: usize,
    found: Vec<(f64, usize)>,
    /// The k-th distance once k are kept (infinity before).
    bound: f64,
}

impl Nearest {
    fn new(k: usize) -> Self {
        Nearest {
            k,
            found: Vec::with_capacity(k),
            bound: f64::INFINITY,
        }
    }
}

impl Collect for Nearest {
    fn beyond(&self, d2: f64) -> bool {
        d2 > self.bound
    }

    #[inline(always)]
    fn offer(&mut self, d2: f64, idx: u32) {
        let c = (d2, idx as usize);
        let mut at = self.found.len();
        if at == self.k {
            match self.found.last() {
                Some(worst) if less(&c, worst) => at -= 1,
                _ => return,
            }
        } else {
            self.found.push(c);
        }
        // Insertion from the end: k is a handful, and most offers land near it.
        while at > 0 && less(&c, &self.found[at - 1]) {
            self.found[at] = self.found[at - 1];
            at -= 1;
        }
        self.found[at] = c;
        if self.found.len() == self.k {
            self.bound = self.found[self.k - 1].0;
        }
    }

    fn offer_copies(&mut self, d2: f64, copies: impl Iterator<Item = u32>) {
        // The copies after the first k lose every tie to them.
        for i in copies.take(self.k) {
            self.offer(d2, i);
        }
    }
}

/// The least pair offered so far: the nearest point, without an allocation.
#[derive(Default)]
struct One(Option<(f64, usize)>);

impl Collect for One {
    fn beyond(&self, d2: f64) -> bool {
        self.0.is_some_and(|b| d2 > b.0)
    }

    fn offer(&mut self, d2: f64, idx: u32) {
        let c = (d2, idx as usize);
        if self.0.is_none_or(|b| less(&c, &b)) {
            self.0 = Some(c);
        }
    }

    fn offer_copies(&mut self, d2: f64, mut copies: impl Iterator<Item = u32>) {
        if let Some(i) = copies.next() {
            self.offer(d2, i);
        }
    }
}

/// Squared distance, summed over the coordinates in order from the first square (the bits every
/// earlier version of this index computed).
fn dist2<const K: usize>(p: &[f64; K], q: &[f64; K]) -> f64 {
    let t = p[0] - q[0];
    let mut d = t * t;
    for j in 1..K {
        let t = p[j] - q[j];
        d += t * t;
    }
    d
}

/// The bit of a stored length in a node's set of lengths: lengths 1 to 31 each have theirs,
/// longer ones share the last.
fn len_bit(len: u32) -> u32 {
    1 << (len.clamp(1, 32) - 1)
}

/// A node in 16 bytes, four to a cache line: a split's value and its children (points with
/// `p[dim] < value` below, the others above, always next to each other), or a leaf's number
/// and whether it is uniform (so that a search reads nothing of a leaf it skips); and the set of
/// the lengths stored under it ([`len_bit`]), which M's search skips by.
#[derive(Debug, Clone, Copy)]
struct Node {
    value: f64,
    /// A split's child below (the one above follows it) and its coordinate in bits 29 and 30;
    /// or [`LEAF_TAG`], [`UNIFORM_TAG`] if uniform, and a leaf's number.
    below: u32,
    lens: u32,
}

const LEAF_TAG: u32 = 1 << 31;
const UNIFORM_TAG: u32 = 1 << 30;
const DIM_SHIFT: u32 = 29;
const CHILD_MASK: u32 = (1 << DIM_SHIFT) - 1;

impl Node {
    fn leaf(l: u32, uniform: bool, lens: u32) -> Self {
        debug_assert!(l < UNIFORM_TAG, "over 2^30 leaves");
        Node {
            value: 0.0,
            below: LEAF_TAG | if uniform { UNIFORM_TAG } else { 0 } | l,
            lens,
        }
    }

    fn split(dim: usize, value: f64, below: u32, lens: u32) -> Self {
        debug_assert!(below < CHILD_MASK, "over 2^29 nodes");
        Node {
            value,
            below: below | (dim as u32) << DIM_SHIFT,
            lens,
        }
    }

    fn as_leaf(&self) -> Option<usize> {
        (self.below & LEAF_TAG != 0).then_some((self.below & !(LEAF_TAG | UNIFORM_TAG)) as usize)
    }

    /// A leaf's: every point the same.
    fn uniform(&self) -> bool {
        self.below & UNIFORM_TAG != 0
    }

    fn dim(&self) -> usize {
        (self.below >> DIM_SHIFT) as usize
    }

    fn below(&self) -> usize {
        (self.below & CHILD_MASK) as usize
    }

    fn above(&self) -> usize {
        self.below() + 1
    }

    /// A split's coordinate, `q`'s offset from its value along it, and its children on `q`'s
    /// side and on the other.
    fn sides<const K: usize>(&self, q: &[f64; K]) -> (usize, f64, usize, usize) {
        let dim = self.dim();
        let t = q[dim] - self.value;
        if t < 0.0 {
            (dim, t, self.below(), self.above())
        } else {
            (dim, t, self.above(), self.below())
        }
    }
}

/// A point, its insertion index and the length of its record (1 where the index keeps none).
#[derive(Debug, Clone, Copy)]
struct Entry<const K: usize> {
    p: [f64; K],
    idx: u32,
    len: u32,
}

/// A leaf's points inline (one leaf, a few cache lines in a row), in insertion order. A leaf
/// whose points are all the same (its node says so) is never split, and its first k answer for
/// all of it; its copies past [`LEAF`] are in `KdTree::spill[spill]`.
#[derive(Debug, Clone, Copy)]
#[repr(C)]
struct Leaf<const K: usize> {
    len: u32,
    spill: u32,
    entries: [Entry<K>; LEAF],
}

impl<const K: usize> Leaf<K> {
    const EMPTY: Self = Leaf {
        len: 0,
        spill: u32::MAX,
        entries: [Entry {
            p: [0.0; K],
            idx: 0,
            len: 1,
        }; LEAF],
    };
}

/// A uniform leaf's copies: those past its first [`LEAF`], and every one by length, so that a
/// search of one length offers its first k without reading the others.
#[derive(Debug, Default)]
struct Spill {
    /// (insertion index, length) of the copies past the leaf's first [`LEAF`], in order.
    more: Vec<(u32, u32)>,
    /// Per length, the insertion indexes of every copy of that length, in order.
    by_len: Vec<(u32, Vec<u32>)>,
}

impl Spill {
    fn add(&mut self, idx: u32, len: u32) {
        match self.by_len.iter_mut().find(|(l, _)| *l == len) {
            Some((_, copies)) => copies.push(idx),
            None => self.by_len.push((len, vec![idx])),
        }
    }

    fn of_length(&self, len: u32) -> &[u32] {
        (self.by_len.iter().find(|(l, _)| *l == len)).map_or(&[], |(_, copies)| copies)
    }
}

/// The box of a set of points.
#[derive(Debug, Clone, Copy)]
struct Bounds<const K: usize> {
    lo: [f64; K],
    hi: [f64; K],
}

impl<const K: usize> Bounds<K> {
    const EMPTY: Self = Bounds {
        lo: [f64::INFINITY; K],
        hi: [f64::NEG_INFINITY; K],
    };

    fn widen(&mut self, p: &[f64; K]) {
        for ((lo, hi), v) in self.lo.iter_mut().zip(&mut self.hi).zip(p) {
            *lo = lo.min(*v);
            *hi = hi.max(*v);
        }
    }
}

/// A leaf's box in single precision, rounded outwards so that it holds every point of the
/// leaf: kept apart from the leaves, 16 or 32 bytes each, so that a search deciding to skip a
/// leaf reads a few bytes and not the leaf's cache lines.
#[derive(Debug, Clone, Copy)]
struct LeafBox<const K: usize> {
    lo: [f32; K],
    hi: [f32; K],
}

/// The largest single-precision value no greater than `v`.
fn f32_below(v: f64) -> f32 {
    let f = v as f32;
    if f as f64 > v {
        f.next_down()
    } else {
        f
    }
}

/// The least single-precision value no less than `v`.
fn f32_above(v: f64) -> f32 {
    let f = v as f32;
    if (f as f64) < v {
        f.next_up()
    } else {
        f
    }
}

impl<const K: usize> LeafBox<K> {
    const EMPTY: Self = LeafBox {
        lo: [f32::INFINITY; K],
        hi: [f32::NEG_INFINITY; K],
    };

    fn widen(&mut self, p: &[f64; K]) {
        for ((lo, hi), &v) in self.lo.iter_mut().zip(&mut self.hi).zip(p) {
            *lo = lo.min(f32_below(v));
            *hi = hi.max(f32_above(v));
        }
    }

    /// How far the box is from `q` along each coordinate (0 within): every point of the leaf is
    /// at least that far along each (the box holds them all, and rounding is monotone), so at
    /// least the sum of their squares away.
    fn offsets(&self, q: &[f64; K]) -> [f64; K] {
        std::array::from_fn(|j| {
            let (lo, hi) = (self.lo[j] as f64, self.hi[j] as f64);
            if q[j] < lo {
                lo - q[j]
            } else if q[j] > hi {
                q[j] - hi
            } else {
                0.0
            }
        })
    }
}

/// What M's search needs of the weights gamma^n: each stored length's, and the least of those
/// from a length bit on (a lower bound for any record under a node whose lowest bit it is).
#[derive(Debug)]
pub(crate) struct Weights {
    gamma: f64,
    /// `of[n]` = gamma^n, computed as `gamma.powf(n as f64)`, for every n up to the longest
    /// length stored.
    of: Vec<f64>,
    /// `from_bit[b]`: the least of `of[n]` over lengths n whose bit is b or higher.
    from_bit: [f64; 32],
}

impl Weights {
    pub(crate) fn new(gamma: f64, longest: u32) -> Self {
        let of: Vec<f64> = (0..=longest.max(1)).map(|n| gamma.powf(n as f64)).collect();
        let mut from_bit = [f64::INFINITY; 32];
        for (n, &w) in of.iter().enumerate().skip(1) {
            let b = n.min(32) - 1;
            from_bit[b] = from_bit[b].min(w);
        }
        for b in (0..31).rev() {
            from_bit[b] = from_bit[b].min(from_bit[b + 1]);
        }
        Weights {
            gamma,
            of,
            from_bit,
        }
    }

    /// gamma^n as `gamma.powf(n as f64)` computes it: kept up to the longest length these
    /// weights were made for, computed beyond.
    pub(crate) fn weight(&self, n: usize) -> f64 {
        (self.of.get(n).copied()).unwrap_or_else(|| self.gamma.powf(n as f64))
    }
}

/// M's candidate: (perf, length, squared distance, insertion index), least first in that order.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PerfCandidate {
    pub(crate) perf: f64,
    pub(crate) len: u32,
    pub(crate) dist2: f64,
    pub(crate) idx: u32,
}

impl PerfCandidate {
    /// Worse than any point: an infinite perf (a point is at a finite distance).
    const NONE: Self = PerfCandidate {
        perf: f64::INFINITY,
        len: u32::MAX,
        dist2: f64::INFINITY,
        idx: u32::MAX,
    };

    fn less(&self, b: &PerfCandidate) -> bool {
        (self.perf.total_cmp(&b.perf))
            .then(self.len.cmp(&b.len))
            .then(self.dist2.total_cmp(&b.dist2))
            .then(self.idx.cmp(&b.idx))
            .is_lt()
    }
}

/// The state of M's search: the weights, the nearest distance of all (no record is nearer),
/// and the least candidate so far.
struct PerfSearch<'a> {
    weights: &'a Weights,
    d_min: f64,
    best: PerfCandidate,
}

impl PerfSearch<'_> {
    /// Whether nothing under a node of lengths `lens`, at least `d2` away, can beat the best:
    /// every record there has a perf of at least the bound (its distance is at least the
    /// cell's and d_min, its weight at least the least of its lengths'; rounding is monotone),
    /// and on an equal perf only a shorter one would win.
    fn beyond(&self, d2: f64, lens: u32) -> bool {
        let bit = lens.trailing_zeros().min(31);
        let bound = d2.sqrt().max(self.d_min) * self.weights.from_bit[bit as usize];
        bound > self.best.perf || (bound == self.best.perf && bit + 1 > self.best.len)
    }

    fn offer(&mut self, dist2: f64, len: u32, idx: u32) {
        let c = PerfCandidate {
            perf: dist2.sqrt() * self.weights.of[len as usize],
            len,
            dist2,
            idx,
        };
        if c.less(&self.best) {
            self.best = c;
        }
    }
}

/// One index's tree, over points of K coordinates.
#[derive(Debug)]
struct KdTree<const K: usize> {
    /// `nodes[0]` is the root.
    nodes: Vec<Node>,
    leaves: Vec<Leaf<K>>,
    /// `boxes[l]`: leaf l's box.
    boxes: Vec<LeafBox<K>>,
    /// Leaves emptied by a split, reused by the next.
    free: Vec<u32>,
    /// The copies of uniform leaves.
    spill: Vec<Spill>,
    /// Depth up to which the tree is left as it grew (a rebuild raises it if the points cannot
    /// be made shallower).
    floor: usize,
    /// A search's far children waiting (node, parent's lengths, cell offsets), kept from one
    /// search to the next so that none allocates.
    waiting: RefCell<Vec<(u32, u32, [f64; K])>>,
}

impl<const K: usize> KdTree<K> {
    fn new() -> Self {
        KdTree {
            nodes: vec![Node::leaf(0, false, 0)],
            leaves: vec![Leaf::EMPTY],
            boxes: vec![LeafBox::EMPTY],
            free: Vec::new(),
            spill: Vec::new(),
            floor: 0,
            waiting: RefCell::new(Vec::new()),
        }
    }

    /// Adds point number `idx`, of a record of length `len`; `all` gives every entry so far
    /// (this one last), for a rebuild.
    fn insert(&mut self, p: [f64; K], idx: u32, len: u32, all: impl Fn() -> Vec<Entry<K>>) {
        let bit = len_bit(len);
        let before = self.nodes.len();
        let mut node = 0;
        let mut depth = 0;
        let leaf = loop {
            let n = &mut self.nodes[node];
            n.lens |= bit;
            match n.as_leaf() {
                Some(l) => break l,
                None => {
                    // Without a branch, as `SpaceMap::leaf_of` (interest_map.rs) descends.
                    node = n.below() + 1 - usize::from(p[n.dim()] < n.value);
                    depth += 1;
                }
            }
        };
        let l = &mut self.leaves[leaf];
        let mut uniform = self.nodes[node].uniform();
        if uniform && l.entries[0].p != p {
            uniform = false;
            self.nodes[node] = Node::leaf(leaf as u32, false, self.nodes[node].lens);
        }
        let count = l.len as usize;
        if count < LEAF {
            l.entries[count] = Entry { p, idx, len };
            l.len += 1;
            self.boxes[leaf].widen(&p);
        } else if uniform {
            let s = &mut self.spill[l.spill as usize];
            s.more.push((idx, len));
            s.add(idx, len);
        } else {
            // Full: split, with the copies it held if it was uniform, in insertion order.
            let spilled = (self.spill.get(l.spill as usize)).map_or(0, |s| s.more.len());
            let mut entries = Vec::with_capacity(LEAF + spilled + 1);
            entries.extend_from_slice(&l.entries);
            if l.spill != u32::MAX {
                let first = entries[0].p;
                let copies = std::mem::take(&mut self.spill[l.spill as usize]);
                entries.extend((copies.more.into_iter()).map(|(idx, len)| Entry {
                    p: first,
                    idx,
                    len,
                }));
            }
            entries.push(Entry { p, idx, len });
            self.free.push(leaf as u32);
            let (root, below) = self.build(entries);
            self.nodes[node] = root;
            depth += below;
        }
        let n = idx as usize + 1;
        if depth > self.floor.max(2 * balanced_depth(n) + 4) {
            self.rebuild(all());
        } else if layout::due(before, self.nodes.len()) {
            self.relayout();
        }
    }

    /// Renumbers the nodes and the leaves in depth-first order ([`crate::layout`]), the tree
    /// unchanged, so that a subtree's nodes and leaves are contiguous.
    fn relayout(&mut self) {
        // Old leaf numbers in their new order.
        let mut order = Vec::with_capacity(self.leaves.len());
        self.nodes = layout::depth_first(
            &self.nodes,
            |n| n.as_leaf().is_none().then(|| (n.below(), n.above())),
            |n, at| match (at, n.as_leaf()) {
                (Some(at), _) => *n = Node::split(n.dim(), n.value, at as u32, n.lens),
                (None, Some(l)) => {
                    *n = Node::leaf(order.len() as u32, n.uniform(), n.lens);
                    order.push(l);
                }
                (None, None) => {}
            },
        );
        // Every slot is a leaf's here: a split frees one and its build takes it back at once.
        // The leaves move in place along the permutation's cycles (a copy of them all would
        // double the index's largest part for a moment).
        debug_assert!(self.free.is_empty() && order.len() == self.leaves.len());
        let mut to = vec![0; order.len()];
        for (new, &old) in order.iter().enumerate() {
            to[old] = new;
        }
        for i in 0..to.len() {
            while to[i] != i {
                let j = to[i];
                self.leaves.swap(i, j);
                self.boxes.swap(i, j);
                to.swap(i, j);
            }
        }
    }

    /// The tree made anew from every entry, as balanced as medians make it.
    fn rebuild(&mut self, entries: Vec<Entry<K>>) {
        self.nodes.clear();
        self.leaves.clear();
        self.boxes.clear();
        self.free.clear();
        self.spill.clear();
        self.nodes.push(Node::leaf(0, false, 0));
        let (root, depth) = self.build(entries);
        self.nodes[0] = root;
        // Points this tree cannot make shallower (long runs of one coordinate) must not be
        // rebuilt at every insertion.
        self.floor = 2 * depth;
    }

    /// A new leaf holding `entries` (all the same point past [`LEAF`]).
    fn leaf(&mut self, entries: &[Entry<K>], uniform: bool) -> Node {
        let mut l = Leaf::EMPTY;
        let mut b = LeafBox::EMPTY;
        let inline = entries.len().min(LEAF);
        l.entries[..inline].copy_from_slice(&entries[..inline]);
        l.len = inline as u32;
        for e in &entries[..inline] {
            b.widen(&e.p);
        }
        if uniform {
            l.spill = self.spill.len() as u32;
            let mut s = Spill {
                more: (entries[inline..].iter()).map(|e| (e.idx, e.len)).collect(),
                by_len: Vec::new(),
            };
            for e in entries {
                s.add(e.idx, e.len);
            }
            self.spill.push(s);
        }
        let at = match self.free.pop() {
            Some(at) => {
                self.leaves[at as usize] = l;
                self.boxes[at as usize] = b;
                at
            }
            None => {
                self.leaves.push(l);
                self.boxes.push(b);
                (self.leaves.len() - 1) as u32
            }
        };
        let lens = entries.iter().fold(0, |m, e| m | len_bit(e.len));
        Node::leaf(at, uniform, lens)
    }

    /// A subtree over these entries (in insertion order, which each leaf keeps), and its depth.
    fn build(&mut self, entries: Vec<Entry<K>>) -> (Node, usize) {
        if entries.len() <= LEAF {
            return (self.leaf(&entries, false), 0);
        }
        let mut cell = Bounds::EMPTY;
        for e in &entries {
            cell.widen(&e.p);
        }
        let (lo, hi) = (cell.lo, cell.hi);
        let dim = (0..K)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])).then(b.cmp(&a)))
            .unwrap_or(0);
        if hi[dim] - lo[dim] <= 0.0 {
            return (self.leaf(&entries, true), 0);
        }
        let mut vals: Vec<f64> = entries.iter().map(|e| e.p[dim]).collect();
        let mid = vals.len() / 2;
        let (_, median, _) = vals.select_nth_unstable_by(mid, f64::total_cmp);
        let mut value = *median;
        if value <= lo[dim] {
            // At least half are the least value: the split is just above it.
            value = entries
                .iter()
                .map(|e| e.p[dim])
                .filter(|&v| v > lo[dim])
                .fold(f64::INFINITY, f64::min);
        }
        let lens = entries.iter().fold(0, |m, e| m | len_bit(e.len));
        let (below, above): (Vec<_>, Vec<_>) = entries.into_iter().partition(|e| e.p[dim] < value);
        let (b, db) = self.build(below);
        let (a, da) = self.build(above);
        self.nodes.push(b);
        self.nodes.push(a);
        let n = self.nodes.len() as u32;
        (Node::split(dim, value, n - 2, lens), 1 + db.max(da))
    }

    /// Offers `best` every point that can still be among its k; of length `len` only, unless
    /// `len` is 0.
    fn search(&self, q: &[f64; K], len: u32, best: &mut impl Collect) {
        self.visit(0, q, [0.0; K], len, best);
    }

    /// `off[j]`: how far the node's cell is from `q` along coordinate j (0 where `q` is within
    /// its range), so that every point of the cell is at least the sum of their squares away.
    fn visit(&self, node: usize, q: &[f64; K], off: [f64; K], len: u32, best: &mut impl Collect) {
        self.walk(node, q, off, &mut Offers { len, best });
    }

    /// M's search: the least candidate of [`PerfCandidate`]'s order, `s.best` being one already.
    fn visit_perf(&self, node: usize, q: &[f64; K], off: [f64; K], s: &mut PerfSearch) {
        self.walk(node, q, off, s);
    }

    /// Depth first, the near child first, as a recursion would go (the same offers in the same
    /// order), the far children waiting on a stack with their parent's lengths and their
    /// offsets: a call a node cost more than the node's own work.
    fn walk(&self, node: usize, q: &[f64; K], off: [f64; K], w: &mut impl Walker<K>) {
        let mut waiting = self.waiting.borrow_mut();
        waiting.clear();
        let (mut node, mut off) = (node, off);
        loop {
            loop {
                let n = self.nodes[node];
                if w.skip(&n, &off) {
                    break;
                }
                if let Some(l) = n.as_leaf() {
                    w.leaf(self, n, l, q);
                    break;
                }
                // The far cell is at least |t| away along `dim`. Its bound is summed as a
                // point's distance is, term for term no larger (rounding is monotone), so that
                // no point is skipped that could be offered.
                let (dim, t, near, far) = n.sides(q);
                let mut far_off = off;
                far_off[dim] = t;
                waiting.push((far as u32, n.lens, far_off));
                node = near;
            }
            loop {
                let Some((far, lens, far_off)) = waiting.pop() else {
                    return;
                };
                if !w.skip_far(lens, &far_off) {
                    (node, off) = (far as usize, far_off);
                    break;
                }
            }
        }
    }

    /// [`Self::visit`]'s leaf: its points (of length `len`, unless 0) that `best` can keep.
    fn offer_leaf(&self, n: Node, l: usize, q: &[f64; K], len: u32, best: &mut impl Collect) {
        let leaf = &self.leaves[l];
        if n.uniform() {
            let d = dist2(&leaf.entries[0].p, q);
            if !best.beyond(d) {
                let spill = &self.spill[leaf.spill as usize];
                if len == 0 {
                    let inline = leaf.entries[..leaf.len as usize].iter().map(|e| e.idx);
                    let more = spill.more.iter().map(|&(idx, _)| idx);
                    best.offer_copies(d, inline.chain(more));
                } else {
                    best.offer_copies(d, spill.of_length(len).iter().copied());
                }
            }
            return;
        }
        if best.beyond(dist2(&self.boxes[l].offsets(q), &[0.0; K])) {
            return;
        }
        for e in &leaf.entries[..leaf.len as usize] {
            let d = dist2(&e.p, q);
            if !best.beyond(d) && (len == 0 || e.len == len) {
                best.offer(d, e.idx);
            }
        }
    }

    /// [`Self::visit_perf`]'s leaf.
    fn offer_leaf_perf(&self, n: Node, l: usize, q: &[f64; K], s: &mut PerfSearch) {
        let leaf = &self.leaves[l];
        if n.uniform() {
            // Every copy is at one distance: of each length the first stored.
            let d = dist2(&leaf.entries[0].p, q);
            for (len, copies) in &self.spill[leaf.spill as usize].by_len {
                s.offer(d, *len, copies[0]);
            }
            return;
        }
        if s.beyond(dist2(&self.boxes[l].offsets(q), &[0.0; K]), n.lens) {
            return;
        }
        for e in &leaf.entries[..leaf.len as usize] {
            s.offer(dist2(&e.p, q), e.len, e.idx);
        }
    }
}

/// What [`KdTree::walk`] asks of a search.
trait Walker<const K: usize> {
    /// Whether nothing under node `n`, its cell `off` away, can be kept.
    fn skip(&self, n: &Node, off: &[f64; K]) -> bool;
    /// Whether nothing under a far child `off` away, of a node of lengths `lens`, can be kept:
    /// tested before the child's node is read.
    fn skip_far(&self, lens: u32, off: &[f64; K]) -> bool;
    fn leaf(&mut self, tree: &KdTree<K>, n: Node, l: usize, q: &[f64; K]);
}

/// The nearest searches' walk: every point (of length `len`, unless 0) `best` can keep.
struct Offers<'a, C> {
    len: u32,
    best: &'a mut C,
}

impl<const K: usize, C: Collect> Walker<K> for Offers<'_, C> {
    fn skip(&self, n: &Node, _: &[f64; K]) -> bool {
        self.len != 0 && n.lens & len_bit(self.len) == 0
    }

    fn skip_far(&self, _: u32, off: &[f64; K]) -> bool {
        self.best.beyond(dist2(off, &[0.0; K]))
    }

    fn leaf(&mut self, tree: &KdTree<K>, n: Node, l: usize, q: &[f64; K]) {
        tree.offer_leaf(n, l, q, self.len, self.best);
    }
}

impl<const K: usize> Walker<K> for PerfSearch<'_> {
    fn skip(&self, n: &Node, off: &[f64; K]) -> bool {
        self.beyond(dist2(off, &[0.0; K]), n.lens)
    }

    /// The parent's lengths hold the far child's.
    fn skip_far(&self, lens: u32, off: &[f64; K]) -> bool {
        self.beyond(dist2(off, &[0.0; K]), lens)
    }

    fn leaf(&mut self, tree: &KdTree<K>, n: Node, l: usize, q: &[f64; K]) {
        tree.offer_leaf_perf(n, l, q, self);
    }
}

/// The depth of a tree of `n` points split evenly down to leaves of [`LEAF`].
fn balanced_depth(n: usize) -> usize {
    (usize::BITS - (n / LEAF).leading_zeros()) as usize
}

#[derive(Debug)]
enum Tree {
    D2(KdTree<2>),
    D3(KdTree<3>),
    D4(KdTree<4>),
}

/// A nearest-one query's point and its answer: (squared distance, insertion index).
type LastOne = ([f64; 4], Option<(f64, usize)>);

/// An index of points of one outcome space (2 to 4 dimensions).
pub struct OutcomeIndex {
    dims: usize,
    points: Vec<[f64; 4]>,
    items: Vec<u32>,
    /// Each point's record length (1 where the index is given none).
    lens: Vec<u32>,
    /// The longest of them.
    longest: u32,
    tree: Tree,
    /// The last nearest-one query and its answer: a learner asks for its goal's nearest outcome
    /// several times in one iteration (the strategy's random probability, the search of M, the
    /// competence before the episode) while the index is unchanged. Emptied by an insertion.
    last_one: Cell<Option<LastOne>>,
}

impl std::fmt::Debug for OutcomeIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OutcomeIndex")
            .field("dims", &self.dims)
            .field("len", &self.points.len())
            .finish()
    }
}

fn to_k<const K: usize>(p: &[f64; 4]) -> [f64; K] {
    let mut a = [0.0; K];
    a.copy_from_slice(&p[..K]);
    a
}

impl OutcomeIndex {
    /// An empty index for points of `dims` dimensions (2, 3 or 4).
    pub fn new(dims: usize) -> Self {
        assert!(
            (2..=4).contains(&dims),
            "outcome spaces have 2 to 4 dimensions"
        );
        let tree = match dims {
            2 => Tree::D2(KdTree::new()),
            3 => Tree::D3(KdTree::new()),
            _ => Tree::D4(KdTree::new()),
        };
        OutcomeIndex {
            dims,
            points: Vec::new(),
            items: Vec::new(),
            lens: Vec::new(),
            longest: 0,
            tree,
            last_one: Cell::new(None),
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Adds a point (normalised coordinates) carrying `item`.
    pub fn insert(&mut self, point: &[f64], item: u32) {
        self.insert_of_length(point, item, 1);
    }

    /// Adds a point carrying `item`, of a record of length `len` (at least 1), which
    /// [`Self::nearest_of_length`] and M's search ([`Self::least_perf`]) go by.
    pub fn insert_of_length(&mut self, point: &[f64], item: u32, len: u32) {
        let len = len.max(1);
        let mut p = [0.0; 4];
        p[..self.dims].copy_from_slice(&point[..self.dims]);
        let idx = self.points.len() as u32;
        self.points.push(p);
        self.items.push(item);
        self.lens.push(len);
        self.longest = self.longest.max(len);
        self.last_one.set(None);
        let (points, lens) = (&self.points, &self.lens);
        fn entries<const K: usize>(points: &[[f64; 4]], lens: &[u32]) -> Vec<Entry<K>> {
            (points.iter().zip(lens).zip(0u32..))
                .map(|((p, &len), idx)| Entry {
                    p: to_k(p),
                    idx,
                    len,
                })
                .collect()
        }
        match &mut self.tree {
            Tree::D2(t) => t.insert(to_k(&p), idx, len, || entries(points, lens)),
            Tree::D3(t) => t.insert(to_k(&p), idx, len, || entries(points, lens)),
            Tree::D4(t) => t.insert(to_k(&p), idx, len, || entries(points, lens)),
        }
    }

    /// The record length of point number `idx` (its insertion index).
    pub fn len_at(&self, idx: usize) -> u32 {
        self.lens[idx]
    }

    /// The longest record length stored (0 when empty).
    pub fn longest(&self) -> u32 {
        self.longest
    }

    /// The `k` nearest points of records of length `len` to `query`, nearest first; ties in
    /// insertion order.
    pub fn nearest_of_length(&self, query: &[f64], len: u32, k: usize) -> Vec<Neighbour> {
        self.nearest_of_length_as(query, len, k, |n| n)
    }

    /// [`Self::nearest_of_length`], each neighbour given to `f` (one collection, of its answers).
    pub fn nearest_of_length_as<T>(
        &self,
        query: &[f64],
        len: u32,
        k: usize,
        f: impl FnMut(Neighbour) -> T,
    ) -> Vec<T> {
        if len == 0 {
            return Vec::new();
        }
        self.neighbours(self.k_nearest(query, len, k), f)
    }

    /// [`Self::nearest`] that also remembers its first answer as the nearest point to `query`
    /// (what [`Self::nearest_one_at`] and [`Self::remembered_nearest_at`] then give without a
    /// search): the caller that will ask both questions of one point pays one search.
    pub fn nearest_remembering(&self, query: &[f64], k: usize) -> Vec<Neighbour> {
        self.nearest_remembering_as(query, k, |n| n)
    }

    /// [`Self::nearest_remembering`], each neighbour given to `f`.
    pub fn nearest_remembering_as<T>(
        &self,
        query: &[f64],
        k: usize,
        f: impl FnMut(Neighbour) -> T,
    ) -> Vec<T> {
        let best = self.k_nearest(query, 0, k);
        if k > 0 {
            let nearest = best.found.first().copied();
            self.last_one.set(Some((self.padded(query), nearest)));
        }
        self.neighbours(best, f)
    }

    /// M's search: the least (perf, length, squared distance, insertion index) of every point,
    /// perf being the distance times `weights.of[length]`. `seed` is one of them (the nearest
    /// point of all, whose distance `d_min` no point is under), so that most of the tree is
    /// skipped from the start.
    pub(crate) fn least_perf(
        &self,
        query: &[f64],
        weights: &Weights,
        d_min: f64,
        seed: Option<PerfCandidate>,
    ) -> Option<PerfCandidate> {
        let q = self.padded(query);
        let mut s = PerfSearch {
            weights,
            d_min,
            best: seed.unwrap_or(PerfCandidate::NONE),
        };
        match &self.tree {
            Tree::D2(t) => t.visit_perf(0, &to_k(&q), [0.0; 2], &mut s),
            Tree::D3(t) => t.visit_perf(0, &to_k(&q), [0.0; 3], &mut s),
            Tree::D4(t) => t.visit_perf(0, &to_k(&q), [0.0; 4], &mut s),
        }
        (s.best.idx != PerfCandidate::NONE.idx).then_some(s.best)
    }

    /// The neighbour stored at insertion index `idx`, `dist2` away.
    pub fn neighbour(&self, dist2: f64, idx: usize) -> Neighbour {
        Neighbour {
            dist2,
            item: self.items[idx],
            point: self.points[idx],
        }
    }

    /// The points `best` kept, each as `f` makes it of its [`Neighbour`].
    fn neighbours<T>(&self, best: Nearest, mut f: impl FnMut(Neighbour) -> T) -> Vec<T> {
        (best.found.iter())
            .map(|&(d, idx)| f(self.neighbour(d, idx)))
            .collect()
    }

    /// The `k` nearest points to `query`, nearest first; ties in insertion order.
    pub fn nearest(&self, query: &[f64], k: usize) -> Vec<Neighbour> {
        self.neighbours(self.k_nearest(query, 0, k), |n| n)
    }

    /// The `k` nearest points of records of length `len` (of every point if 0), collected;
    /// none for k = 0.
    fn k_nearest(&self, query: &[f64], len: u32, k: usize) -> Nearest {
        let mut best = Nearest::new(k);
        if k > 0 {
            self.search_of_length(query, len, &mut best);
        }
        best
    }

    /// `query`'s coordinates in the index's 4-wide form (zeros past its dimensions).
    fn padded(&self, query: &[f64]) -> [f64; 4] {
        let mut q = [0.0; 4];
        q[..self.dims].copy_from_slice(&query[..self.dims]);
        q
    }

    /// Offers `best` every point that can be among its k, in any order: it keeps them in
    /// (distance, insertion index) order.
    fn search(&self, query: &[f64], best: &mut impl Collect) {
        self.search_of_length(query, 0, best);
    }

    /// [`Self::search`] among the points of records of length `len` only (every point if 0).
    fn search_of_length(&self, query: &[f64], len: u32, best: &mut impl Collect) {
        if self.points.is_empty() {
            return;
        }
        let q = self.padded(query);
        match &self.tree {
            Tree::D2(t) => t.search(&to_k(&q), len, best),
            Tree::D3(t) => t.search(&to_k(&q), len, best),
            Tree::D4(t) => t.search(&to_k(&q), len, best),
        }
    }

    /// The nearest point to `query` (the first inserted among equally near ones), if any:
    /// `nearest(query, 1)` without its allocations.
    pub fn nearest_one(&self, query: &[f64]) -> Option<Neighbour> {
        self.nearest_one_at(query).map(|(n, _)| n)
    }

    /// [`Self::nearest_one`] and the point's insertion index (its place in [`Self::entries`]).
    pub fn nearest_one_at(&self, query: &[f64]) -> Option<(Neighbour, usize)> {
        let q = self.padded(query);
        let found = match self.last_one.get() {
            // The same coordinates (-0 and +0 give the same distances).
            Some((last, found)) if last == q => found,
            _ => {
                let mut best = One::default();
                self.search(query, &mut best);
                self.last_one.set(Some((q, best.0)));
                best.0
            }
        };
        found.map(|(d, idx)| (self.neighbour(d, idx), idx))
    }

    /// [`Self::nearest_one_at`] if it is the last nearest-one query's answer (no search):
    /// `Some(None)` for an empty index.
    pub fn remembered_nearest_at(&self, query: &[f64]) -> Option<Option<(Neighbour, usize)>> {
        let q = self.padded(query);
        match self.last_one.get() {
            Some((last, found)) if last == q => {
                Some(found.map(|(d, idx)| (self.neighbour(d, idx), idx)))
            }
            _ => None,
        }
    }

    /// Distance (not squared) to the nearest point, if any.
    pub fn nearest_distance(&self, query: &[f64]) -> Option<f64> {
        self.nearest_one(query).map(|n| n.dist2.sqrt())
    }
}

/// A checkpoint keeps an index as its points and items, in insertion order (`dims` coordinates
/// per point): inserting them again into an empty index rebuilds the same trees at the same
/// moments, so that a restored index answers bit for bit as the saved one did.
impl Serialize for OutcomeIndex {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Flat<'a>(&'a [[f64; 4]], usize);
        impl Serialize for Flat<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut seq = s.serialize_seq(Some(self.0.len() * self.1))?;
                for p in self.0 {
                    for v in &p[..self.1] {
                        seq.serialize_element(v)?;
                    }
                }
                seq.end()
            }
        }
        #[derive(Serialize)]
        struct Repr<'a> {
            dims: usize,
            coords: Flat<'a>,
            items: &'a [u32],
        }
        Repr {
            dims: self.dims,
            coords: Flat(&self.points, self.dims),
            items: &self.items,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for OutcomeIndex {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        #[derive(Deserialize)]
        struct Repr {
            dims: usize,
            coords: Vec<f64>,
            items: Vec<u32>,
        }
        let r = Repr::deserialize(d)?;
        if !(2..=4).contains(&r.dims) {
            return Err(D::Error::custom(format!(
                "an index of {} dimensions (2 to 4 expected)",
                r.dims
            )));
        }
        if r.coords.len() != r.items.len() * r.dims {
            return Err(D::Error::custom(format!(
                "an index of {} items has {} coordinates ({} expected)",
                r.items.len(),
                r.coords.len(),
                r.items.len() * r.dims
            )));
        }
        if let Some(v) = r.coords.iter().find(|v| !v.is_finite()) {
            return Err(D::Error::custom(format!(
                "an indexed point has coordinate {v}"
            )));
        }
        let mut idx = OutcomeIndex::new(r.dims);
        for (p, item) in r.coords.chunks_exact(r.dims).zip(r.items) {
            idx.insert(p, item);
        }
        Ok(idx)
    }
}

impl OutcomeIndex {
    /// Dimensions of its points.
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// Every point (its `dims` coordinates) and its item, in insertion order.
    pub fn entries(&self) -> impl Iterator<Item = (&[f64], u32)> + '_ {
        self.points
            .iter()
            .map(|p| &p[..self.dims])
            .zip(self.items.iter().copied())
    }

    /// The largest item id stored, if any (a restored memory checks its ids with it).
    pub fn max_item(&self) -> Option<u32> {
        self.items.iter().copied().max()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The single-precision box of a leaf holds every one of its points, to the last bit: a
    /// search skips the leaf only when even the box is too far.
    #[test]
    fn a_leaf_box_holds_its_points() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for _ in 0..200 {
            let points: Vec<[f64; 3]> = (0..LEAF)
                .map(|_| std::array::from_fn(|_| rng.random_range(-2.0..2.0)))
                .collect();
            let mut b = LeafBox::EMPTY;
            for p in &points {
                b.widen(p);
            }
            for p in &points {
                for j in 0..3 {
                    assert!(b.lo[j] as f64 <= p[j] && p[j] <= b.hi[j] as f64, "{p:?}");
                }
                assert_eq!(b.offsets(p), [0.0; 3]);
            }
        }
    }

    #[test]
    fn a_restored_index_answers_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut idx = OutcomeIndex::new(3);
        for i in 0..1500u32 {
            let p: Vec<f64> = (0..3).map(|_| rng.random_range(0.0..1.0)).collect();
            idx.insert(&p, i);
        }
        let bytes = bincode::serde::encode_to_vec(&idx, bincode::config::standard()).unwrap();
        let (back, _): (OutcomeIndex, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
        for _ in 0..200 {
            let q: Vec<f64> = (0..3).map(|_| rng.random_range(0.0..1.0)).collect();
            assert_eq!(back.nearest(&q, 5), idx.nearest(&q, 5));
        }
    }

    /// The same query asked again and again while points arrive (as a learner asks for its
    /// goal's nearest outcome): each answer is the brute force's, not the one remembered from
    /// before the insertion.
    #[test]
    fn a_repeated_query_sees_every_insertion() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let q = [0.5, 0.5];
        let mut idx = OutcomeIndex::new(2);
        let mut best = f64::INFINITY;
        for i in 0..1200u32 {
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            idx.insert(&p, i);
            best = best.min((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2));
            for _ in 0..2 {
                let got = idx.nearest_one(&q).unwrap().dist2;
                assert!((got - best).abs() < 1e-15, "after {i}: {got} vs {best}");
            }
        }
    }

    /// Every answer is a full sort's first k in (distance, insertion order), item for item,
    /// with many copies of points (repeated outcomes), runs of one coordinate, and points that
    /// drift (which grow the tree deep, until it is rebuilt).
    #[test]
    fn matches_brute_force_with_duplicates_and_rebuilds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for dims in 2..=4 {
            for pattern in 0..3 {
                let mut idx = OutcomeIndex::new(dims);
                let mut pts: Vec<[f64; 4]> = Vec::new();
                for i in 0..3000u32 {
                    let mut p = [0.0; 4];
                    for v in p.iter_mut().take(dims) {
                        *v = rng.random_range(0.0..1.0);
                    }
                    match pattern {
                        // Many exact repeats, as repeated outcomes are.
                        0 if i % 3 == 0 && !pts.is_empty() => {
                            p = pts[rng.random_range(0..pts.len())]
                        }
                        // One coordinate often the same (an object left in place).
                        1 if i % 2 == 0 => p[1] = 0.25,
                        // Drifting along the first coordinate.
                        2 => p[0] = i as f64 / 3000.0,
                        _ => {}
                    }
                    idx.insert(&p[..dims], i + 100);
                    pts.push(p);
                    if i % 37 == 0 {
                        let q: Vec<f64> = (0..dims).map(|_| rng.random_range(0.0..1.0)).collect();
                        let mut want: Vec<(f64, u32)> = pts
                            .iter()
                            .zip(100u32..)
                            .map(|(p, item)| {
                                let mut d = 0.0;
                                for j in 0..dims {
                                    let t = p[j] - q[j];
                                    d = if j == 0 { t * t } else { d + t * t };
                                }
                                (d, item)
                            })
                            .collect();
                        want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                        for k in [1, 5, 12] {
                            let got: Vec<(f64, u32)> = idx
                                .nearest(&q, k)
                                .iter()
                                .map(|n| (n.dist2, n.item))
                                .collect();
                            let w = &want[..want.len().min(k)];
                            assert_eq!(got, w, "dims {dims}, pattern {pattern}, k {k}, after {i}");
                            let kept: Vec<(f64, u32)> = (idx.nearest_remembering(&q, k).iter())
                                .map(|n| (n.dist2, n.item))
                                .collect();
                            assert_eq!(kept, w, "dims {dims}, pattern {pattern}, k {k}: kept");
                        }
                        // Remembered by the last k search: the same nearest as a search finds.
                        let remembered = idx.remembered_nearest_at(&q).expect("remembered");
                        assert_eq!(remembered.map(|(n, _)| (n.dist2, n.item)), Some(want[0]));
                        let one = idx.nearest_one(&q).map(|n| (n.dist2, n.item));
                        assert_eq!(
                            one,
                            Some(want[0]),
                            "dims {dims}, pattern {pattern}: nearest one"
                        );
                    }
                }
                // Asked at a stored point: its first copy, at distance 0.
                let at = pts[1234];
                let first = pts.iter().position(|p| p == &at).unwrap() as u32 + 100;
                let got = idx.nearest_one(&at[..dims]).unwrap();
                assert_eq!((got.dist2, got.item), (0.0, first));
            }
        }
    }

    /// Thousands of copies of one point stay a leaf that offers only its first k, and a deep
    /// drifting tree is rebuilt: neither costs a query more than a few hundred points.
    #[test]
    fn copies_and_drift_keep_the_tree_shallow() {
        let mut idx = OutcomeIndex::new(2);
        for i in 0..5000u32 {
            let p = if i % 2 == 0 {
                [0.5, 0.5]
            } else {
                [i as f64 / 5000.0, 0.1]
            };
            idx.insert(&p, i);
        }
        let Tree::D2(t) = &idx.tree else { panic!() };
        fn depth(t: &KdTree<2>, n: usize) -> usize {
            let node = t.nodes[n];
            match node.as_leaf() {
                Some(_) => 0,
                None => 1 + depth(t, node.below()).max(depth(t, node.above())),
            }
        }
        let d = depth(t, 0);
        assert!(d <= 2 * balanced_depth(5000) + 4, "depth {d}");
        let got = idx.nearest(&[0.5, 0.5], 3);
        let items: Vec<u32> = got.iter().map(|n| n.item).collect();
        assert_eq!(items, [0, 2, 4]);
    }

    /// A tree laid out again is the same tree: the same splits and leaves, each leaf's points
    /// and copies in the same order, a subtree's nodes in one contiguous run after its root,
    /// and every leaf slot either in one node or free.
    #[test]
    fn a_relayout_keeps_the_tree() {
        /// A node's lengths and kind, its split's bits, and a leaf's (index, length) pairs.
        type Shape = (u32, u64, Vec<(u32, u32)>);
        fn shape(t: &KdTree<3>, n: usize, out: &mut Vec<Shape>) {
            let node = t.nodes[n];
            match node.as_leaf() {
                Some(l) => {
                    let leaf = &t.leaves[l];
                    let mut pts: Vec<(u32, u32)> = (leaf.entries[..leaf.len as usize].iter())
                        .map(|e| (e.idx, e.len))
                        .collect();
                    if node.uniform() {
                        pts.extend(t.spill[leaf.spill as usize].more.iter().copied());
                    }
                    out.push((node.lens | u32::from(node.uniform()) << 31, 0, pts));
                }
                None => {
                    out.push((node.lens, node.value.to_bits() ^ node.dim() as u64, vec![]));
                    shape(t, node.below(), out);
                    shape(t, node.above(), out);
                }
            }
        }
        /// The number of nodes under `n`, checking that they fill the run from `start` on,
        /// its children first.
        fn contiguous(t: &KdTree<3>, n: usize, start: usize, seen: &mut Vec<bool>) -> usize {
            let node = t.nodes[n];
            if let Some(l) = node.as_leaf() {
                assert!(!seen[l], "leaf {l} in two nodes");
                seen[l] = true;
                return 0;
            }
            assert_eq!(node.below(), start);
            let b = contiguous(t, node.below(), start + 2, seen);
            2 + b + contiguous(t, node.above(), start + 2 + b, seen)
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut idx = OutcomeIndex::new(3);
        for i in 0..20_000u32 {
            let p: [f64; 3] = if i % 3 == 0 {
                [0.25, 0.5, 0.75]
            } else {
                std::array::from_fn(|_| rng.random_range(0.0..1.0))
            };
            idx.insert_of_length(&p, i, 1 + i % 5);
        }
        let Tree::D3(t) = &mut idx.tree else { panic!() };
        let (mut before, mut after) = (Vec::new(), Vec::new());
        shape(t, 0, &mut before);
        let (nodes, leaves) = (t.nodes.len(), t.leaves.len());
        t.relayout();
        shape(t, 0, &mut after);
        assert_eq!(before, after);
        assert_eq!((t.nodes.len(), t.leaves.len()), (nodes, leaves));
        let mut seen = vec![false; t.leaves.len()];
        assert_eq!(contiguous(t, 0, 1, &mut seen) + 1, t.nodes.len());
        for &l in &t.free {
            assert!(!seen[l as usize], "free leaf {l} in a node");
            seen[l as usize] = true;
        }
        assert!(seen.iter().all(|&s| s), "a leaf neither used nor free");
        for (l, b) in t.boxes.iter().enumerate() {
            let leaf = &t.leaves[l];
            for e in &leaf.entries[..leaf.len as usize] {
                assert!((0..3).all(|j| b.lo[j] as f64 <= e.p[j] && e.p[j] <= b.hi[j] as f64));
            }
        }
    }
}
