//! Nearest-neighbour search over normalised outcomes, with kiddo.
//!
//! kiddo's immutable tree accepts repeated points (the same touch, objects left in place: normal in
//! SGIM-PB), which its mutable tree refuses past 32 on one split value. To stay incremental
//! without rebuilding everything, the index is a logarithmic set of immutable trees (Bentley and
//! Saxe): the newest points sit in a small scanned buffer; a full buffer becomes a tree, merged
//! with the trees not larger than it, like a binary counter. Each point is rebuilt O(log n) times
//! and a query visits O(log n) trees, keeping only the k best it is offered.
//!
//! Ties are broken by insertion order, with one exception: copies of one point inside one tree,
//! among which kiddo's layout decides. That is deterministic, but depends on when the buffer was
//! last turned into a tree, so the buffer's size is part of the results; grouping each tree's
//! copies would remove it, at the price of a new random stream.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::cell::Cell;
use std::num::NonZero;

/// Points scanned linearly before they become a tree.
const BUFFER: usize = 256;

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
    /// How many are kept.
    fn k(&self) -> usize;
    /// The k-th distance once k are kept (infinity before): an offer farther is refused.
    fn bound(&self) -> f64;
    fn offer(&mut self, d: f64, idx: usize);
}

fn less(a: &(f64, usize), b: &(f64, usize)) -> bool {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).is_lt()
}

/// The `k` least pairs offered so far, in order, without collecting or sorting more than k.
struct Nearest {
    k: usize,
    found: Vec<(f64, usize)>,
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
    fn k(&self) -> usize {
        self.k
    }

    fn bound(&self) -> f64 {
        self.bound
    }

    fn offer(&mut self, d: f64, idx: usize) {
        let c = (d, idx);
        if self.found.len() == self.k {
            match self.found.last() {
                Some(worst) if less(&c, worst) => {
                    self.found.pop();
                }
                _ => return,
            }
        }
        let at = self.found.partition_point(|f| less(f, &c));
        self.found.insert(at, c);
        if self.found.len() == self.k {
            self.bound = self.found[self.k - 1].0;
        }
    }
}

/// The least pair offered so far: the nearest point, without an allocation.
#[derive(Default)]
struct One(Option<(f64, usize)>);

impl Collect for One {
    fn k(&self) -> usize {
        1
    }

    fn bound(&self) -> f64 {
        self.0.map_or(f64::INFINITY, |b| b.0)
    }

    fn offer(&mut self, d: f64, idx: usize) {
        if self.0.is_none_or(|b| less(&(d, idx), &b)) {
            self.0 = Some((d, idx));
        }
    }
}

/// Offers the buffered points (the first of them at insertion index `first`) to `best`. The
/// buffer is kept a coordinate per column ([`OutcomeIndex::columns`]), so that the distances of
/// eight points at a time are computed by the same vector instructions, each summed over the K
/// coordinates in order as a point's own loop would (the same bits); the compare with the bound
/// comes after, one point at a time.
fn scan<const K: usize>(
    columns: &[Vec<f64>; 4],
    q: &[f64; 4],
    first: usize,
    best: &mut impl Collect,
) {
    const CHUNK: usize = 8;
    let n = columns[0].len();
    // Most buffered points are farther than the k found: refused without a call. The bound
    // changes only when an offer is kept.
    let mut bound = best.bound();
    let mut offer = |d: f64, i: usize, bound: &mut f64| {
        if d <= *bound {
            best.offer(d, first + i);
            *bound = best.bound();
        }
    };
    let whole = n - n % CHUNK;
    for start in (0..whole).step_by(CHUNK) {
        // d = t0^2 first, not 0 + t0^2: the same value (a square is never -0).
        let c0 = &columns[0][start..start + CHUNK];
        let mut d: [f64; CHUNK] = std::array::from_fn(|i| (c0[i] - q[0]) * (c0[i] - q[0]));
        for j in 1..K {
            let c = &columns[j][start..start + CHUNK];
            for i in 0..CHUNK {
                d[i] += (c[i] - q[j]) * (c[i] - q[j]);
            }
        }
        if d.iter().all(|&di| di > bound) {
            continue;
        }
        for (i, &di) in d.iter().enumerate() {
            offer(di, start + i, &mut bound);
        }
    }
    for i in whole..n {
        let mut d = 0.0;
        for (j, col) in columns.iter().enumerate().take(K) {
            let t = col[i] - q[j];
            d = if j == 0 { t * t } else { d + t * t };
        }
        offer(d, i, &mut bound);
    }
}

enum Tree {
    D2(ImmutableKdTree<f64, 2>),
    D3(ImmutableKdTree<f64, 3>),
    D4(ImmutableKdTree<f64, 4>),
}

/// A tree over points[start..start + len].
struct Level {
    tree: Tree,
    start: usize,
    len: usize,
}

/// A nearest-one query's point and its answer: (squared distance, insertion index).
type LastOne = ([f64; 4], Option<(f64, usize)>);

/// An index of points of one outcome space (2 to 4 dimensions).
pub struct OutcomeIndex {
    dims: usize,
    points: Vec<[f64; 4]>,
    items: Vec<u32>,
    levels: Vec<Level>,
    /// Points [0, covered) are in trees, the rest in the scanned buffer.
    covered: usize,
    /// The buffer's points, coordinate j of each in `columns[j]` (the scan's layout).
    columns: [Vec<f64>; 4],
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
            .field("trees", &self.levels.len())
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
        OutcomeIndex {
            dims,
            points: Vec::new(),
            items: Vec::new(),
            levels: Vec::new(),
            covered: 0,
            columns: Default::default(),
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
        let mut p = [0.0; 4];
        p[..self.dims].copy_from_slice(&point[..self.dims]);
        self.points.push(p);
        self.items.push(item);
        for (col, v) in self.columns.iter_mut().zip(&p[..self.dims]) {
            col.push(*v);
        }
        self.last_one.set(None);
        if self.points.len() - self.covered >= BUFFER {
            self.carry();
        }
    }

    /// Turns the buffer into a tree, merging the newest trees not larger than it.
    fn carry(&mut self) {
        let mut start = self.covered;
        let mut len = self.points.len() - self.covered;
        while let Some(last) = self.levels.last() {
            if last.len > len {
                break;
            }
            start = last.start;
            len += last.len;
            self.levels.pop();
        }
        let pts = &self.points[start..start + len];
        let built = match self.dims {
            2 => ImmutableKdTree::new_from_slice(&pts.iter().map(to_k::<2>).collect::<Vec<_>>())
                .map(Tree::D2),
            3 => ImmutableKdTree::new_from_slice(&pts.iter().map(to_k::<3>).collect::<Vec<_>>())
                .map(Tree::D3),
            _ => ImmutableKdTree::new_from_slice(&pts.iter().map(to_k::<4>).collect::<Vec<_>>())
                .map(Tree::D4),
        };
        match built {
            Ok(tree) => {
                self.levels.push(Level { tree, start, len });
                self.covered = start + len;
                for col in &mut self.columns {
                    col.clear();
                }
            }
            // kiddo refuses only an empty slice, which never reaches here; keep scanning if it
            // ever refuses another: slower, never wrong.
            Err(_) => {
                self.levels.clear();
                self.covered = 0;
                for (j, col) in self.columns.iter_mut().enumerate().take(self.dims) {
                    *col = self.points.iter().map(|p| p[j]).collect();
                }
            }
        }
    }

    /// The `k` nearest points to `query`, nearest first; ties in insertion order, except among
    /// copies of one point inside one tree, where kiddo's layout decides (the module's doc).
    pub fn nearest(&self, query: &[f64], k: usize) -> Vec<Neighbour> {
        let mut best = Nearest::new(k);
        self.search(query, &mut best);
        best.found
            .into_iter()
            .map(|(d, idx)| Neighbour {
                dist2: d,
                item: self.items[idx],
                point: self.points[idx],
            })
            .collect()
    }

    /// Offers every tree's `k` nearest and every buffered point to `best`, which keeps them in
    /// (distance, insertion index) order whatever the order of the offers.
    fn search(&self, query: &[f64], best: &mut impl Collect) {
        let Some(kk) = NonZero::new(best.k()) else {
            return;
        };
        let mut q = [0.0; 4];
        q[..self.dims].copy_from_slice(&query[..self.dims]);
        macro_rules! from_tree {
            ($t:expr, $K:literal, $start:expr) => {
                if best.k() == 1 {
                    let r = $t
                        .query(&to_k::<$K>(&q))
                        .nearest_one::<SquaredEuclidean<f64>>()
                        .execute();
                    best.offer(r.distance, $start + r.item as usize);
                } else if best.bound().is_finite() {
                    // k already found: this tree's points farther than the k-th are refused
                    // anyway, so kiddo need not look for them (a tie at the bound loses too:
                    // this tree's points were inserted after those found).
                    for r in $t
                        .query(&to_k::<$K>(&q))
                        .nearest_n::<SquaredEuclidean<f64>>(kk)
                        .within(best.bound())
                        .execute()
                    {
                        best.offer(r.distance, $start + r.item as usize);
                    }
                } else {
                    for r in $t
                        .query(&to_k::<$K>(&q))
                        .nearest_n::<SquaredEuclidean<f64>>(kk)
                        .execute()
                    {
                        best.offer(r.distance, $start + r.item as usize);
                    }
                }
            };
        }
        for l in &self.levels {
            match &l.tree {
                Tree::D2(t) => from_tree!(t, 2, l.start),
                Tree::D3(t) => from_tree!(t, 3, l.start),
                Tree::D4(t) => from_tree!(t, 4, l.start),
            }
        }
        match self.dims {
            2 => scan::<2>(&self.columns, &q, self.covered, best),
            3 => scan::<3>(&self.columns, &q, self.covered, best),
            _ => scan::<4>(&self.columns, &q, self.covered, best),
        }
    }

    /// The nearest point to `query` (the first inserted among equally near ones), if any:
    /// `nearest(query, 1)` without its allocations.
    pub fn nearest_one(&self, query: &[f64]) -> Option<Neighbour> {
        let mut q = [0.0; 4];
        q[..self.dims].copy_from_slice(&query[..self.dims]);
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
        found.map(|(d, idx)| Neighbour {
            dist2: d,
            item: self.items[idx],
            point: self.points[idx],
        })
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
        assert_eq!(back.levels.len(), idx.levels.len());
        assert_eq!(back.covered, idx.covered);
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

    #[test]
    fn matches_brute_force_with_duplicates_and_rebuilds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for dims in 2..=4 {
            let mut idx = OutcomeIndex::new(dims);
            let mut pts: Vec<Vec<f64>> = Vec::new();
            for i in 0..3000u32 {
                // Many exact repeats, as repeated outcomes are.
                let p: Vec<f64> = if i % 3 == 0 && !pts.is_empty() {
                    pts[rng.random_range(0..pts.len())].clone()
                } else {
                    (0..dims).map(|_| rng.random_range(0.0..1.0)).collect()
                };
                idx.insert(&p, i + 100);
                pts.push(p);
                if i % 97 == 0 {
                    let q: Vec<f64> = (0..dims).map(|_| rng.random_range(0.0..1.0)).collect();
                    let got = idx.nearest(&q, 5);
                    let mut want: Vec<f64> = pts
                        .iter()
                        .map(|p| p.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum())
                        .collect();
                    want.sort_by(f64::total_cmp);
                    let gd: Vec<f64> = got.iter().map(|n| n.dist2).collect();
                    assert_eq!(gd.len(), want.len().min(5));
                    for (a, b) in gd.iter().zip(&want) {
                        assert!((a - b).abs() < 1e-12, "dims {dims}: {gd:?} vs {want:?}");
                    }
                    // k = 1 takes kiddo's nearest-one search.
                    let one = idx.nearest(&q, 1);
                    assert_eq!(one.len(), 1);
                    assert!(
                        (one[0].dist2 - want[0]).abs() < 1e-12,
                        "dims {dims}: nearest one"
                    );
                    for n in &got {
                        let p = &pts[(n.item - 100) as usize];
                        let d: f64 = p.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum();
                        assert!((d - n.dist2).abs() < 1e-12, "item maps to its point");
                    }
                }
            }
        }
    }
}
