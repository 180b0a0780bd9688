//! The exact search behind M (paper, section 3.2): the record of least perf = d * gamma^n over
//! every record of an outcome space, not among the k nearest by distance only.
//!
//! A record's perf grows with its distance d to the goal and with its length n, so a shorter
//! record a little farther away can beat the nearest one. The records of a space are therefore
//! indexed twice: once all together (for the nearest distance, which competence and evaluation
//! use, and as a lower bound) and once per length. The best of length n is the nearest of that
//! length. The nearest of all, of length L, is also the nearest of length L: it starts the walk
//! as the best so far, and no longer length can beat it (valid since gamma >= 1), so that only
//! the lengths shorter than L are searched (a search per length was most of a learner's
//! queries: 50 of 63 an iteration at 250,000 iterations, counted before this). They are walked
//! shortest first, and the walk stops as soon as even the nearest distance of all, d_min, could
//! not beat the best so far at the next length n: d_min * gamma^n above its perf, or equal to it
//! with the best no longer than n. While every record has one length (a learner of single
//! primitives), that length's index would be the whole one, tree for tree, and is made only
//! when a second length arrives.

use crate::index::{Neighbour, OutcomeIndex};

/// One outcome space's records, as a whole and per length.
#[derive(Debug)]
pub struct PerfIndex {
    all: OutcomeIndex,
    /// `by_length[n - 1]` holds the records of length n, once two lengths are stored.
    by_length: Vec<OutcomeIndex>,
    /// Some(n) while every record stored has length n (a learner of single primitives, all
    /// its life): that length's index would be `all` point for point, tree for tree, so it is
    /// not kept twice. `by_length` is empty then.
    one_length: Option<usize>,
    /// The length of each record of `all`, in its insertion order.
    lengths: Vec<u32>,
}

/// The record of least perf found for a goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Best {
    pub neighbour: Neighbour,
    pub len: usize,
    pub perf: f64,
}

impl PerfIndex {
    pub fn new(dims: usize) -> Self {
        PerfIndex {
            all: OutcomeIndex::new(dims),
            by_length: Vec::new(),
            one_length: None,
            lengths: Vec::new(),
        }
    }

    /// Rebuilds the per-length trees of a restored index (a checkpoint keeps only `all`), in the
    /// points' insertion order, so that every tree is the one the saved run had.
    pub fn rebuild(all: OutcomeIndex, len_of: impl Fn(u32) -> usize) -> Self {
        let (mut by_length, mut one_length) = (Vec::new(), None);
        let mut lengths = Vec::with_capacity(all.len());
        for (so_far, (point, item)) in all.entries().enumerate() {
            let len = len_of(item);
            lengths.push(stored_length(len));
            Self::index_length(
                &mut by_length,
                &mut one_length,
                &all,
                so_far,
                point,
                item,
                len,
            );
        }
        PerfIndex {
            all,
            by_length,
            one_length,
            lengths,
        }
    }

    /// Adds a record of length `len` at `point` (normalised coordinates).
    pub fn insert(&mut self, point: &[f64], item: u32, len: usize) {
        let so_far = self.all.len();
        let (by_length, one_length) = (&mut self.by_length, &mut self.one_length);
        Self::index_length(by_length, one_length, &self.all, so_far, point, item, len);
        self.all.insert(point, item);
        self.lengths.push(stored_length(len));
    }

    /// The per-length part of an insertion, the records before it being the first `so_far` of
    /// `all`.
    fn index_length(
        by_length: &mut Vec<OutcomeIndex>,
        one_length: &mut Option<usize>,
        all: &OutcomeIndex,
        so_far: usize,
        point: &[f64],
        item: u32,
        len: usize,
    ) {
        let len = stored_length(len) as usize;
        let dims = all.dims();
        match *one_length {
            None if by_length.is_empty() => {
                *one_length = Some(len);
                return;
            }
            Some(n) if n == len => return,
            Some(n) => {
                // A second length: length n's index is made now, from the records so far,
                // inserted in their order as it would have been all along.
                let mut first = OutcomeIndex::new(dims);
                for (p, i) in all.entries().take(so_far) {
                    first.insert(p, i);
                }
                *Self::length_index(by_length, dims, n) = first;
                *one_length = None;
            }
            None => {}
        }
        Self::length_index(by_length, dims, len).insert(point, item);
    }

    fn length_index(
        by_length: &mut Vec<OutcomeIndex>,
        dims: usize,
        len: usize,
    ) -> &mut OutcomeIndex {
        while by_length.len() < len {
            by_length.push(OutcomeIndex::new(dims));
        }
        &mut by_length[len - 1]
    }

    /// Every record, whatever its length.
    pub fn all(&self) -> &OutcomeIndex {
        &self.all
    }

    pub fn len(&self) -> usize {
        self.all.len()
    }

    pub fn is_empty(&self) -> bool {
        self.all.is_empty()
    }

    /// Distance (not squared) from `query` to the nearest record, if any.
    pub fn nearest_distance(&self, query: &[f64]) -> Option<f64> {
        self.all.nearest_distance(query)
    }

    /// The `k` nearest records of length `len`, nearest first.
    pub fn nearest_of_length(&self, query: &[f64], len: usize, k: usize) -> Vec<Neighbour> {
        match self.one_length {
            Some(n) if n == len => self.all.nearest(query, k),
            Some(_) => Vec::new(),
            None => match len.checked_sub(1).and_then(|i| self.by_length.get(i)) {
                Some(idx) => idx.nearest(query, k),
                None => Vec::new(),
            },
        }
    }

    /// The record of least perf = d * gamma^len, exactly; on a tie the shorter one, then the
    /// nearer (two distances can round to one perf), then the earlier stored one.
    pub fn best(&self, query: &[f64], gamma: f64) -> Option<Best> {
        let (nearest, at) = self.all.nearest_one_at(query)?;
        // Records of one length only: the walk would find the shorter lengths empty and take
        // that length's nearest, which is all's.
        if let Some(n) = self.one_length {
            return Some(Best {
                neighbour: nearest,
                len: n,
                perf: nearest.dist2.sqrt() * gamma.powf(n as f64),
            });
        }
        let d_min = nearest.dist2.sqrt();
        // The nearest of all is the nearest of its length L (the first stored among equally
        // near ones in both indexes, which store in the same order): what the walk would find
        // at L. Past L nothing beats it (gamma >= 1), so the walk ends before L.
        let (mut best, lengths) = if gamma >= 1.0 {
            let len = self.lengths[at] as usize;
            let seed = Best {
                neighbour: nearest,
                len,
                perf: d_min * gamma.powf(len as f64),
            };
            (Some(seed), len - 1)
        } else {
            (None, self.by_length.len())
        };
        for (i, idx) in self.by_length.iter().enumerate().take(lengths) {
            let len = i + 1;
            let weight = gamma.powf(len as f64);
            if let Some(b) = &best {
                // Nothing of this length or longer is nearer than d_min: it cannot have a lower
                // perf than b, nor an equal one at a length shorter than b's.
                let bound = d_min * weight;
                if gamma >= 1.0 && (bound > b.perf || (bound == b.perf && b.len <= len)) {
                    break;
                }
            }
            if let Some(n) = idx.nearest_one(query) {
                let perf = n.dist2.sqrt() * weight;
                // On equal perf the shorter record: lengths are walked shortest first, and
                // only the seed can be longer than the length walked.
                if best.is_none_or(|b| perf < b.perf || (perf == b.perf && len < b.len)) {
                    best = Some(Best {
                        neighbour: n,
                        len,
                        perf,
                    });
                }
            }
        }
        best
    }
}

/// A record's length as the index keeps it: the per-length indexes start at length 1.
fn stored_length(len: usize) -> u32 {
    len.max(1) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// M's search against brute force: random memories with many lengths and repeated points.
    #[test]
    fn the_best_perf_is_the_brute_force_minimum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (dims, gamma) in [(2, 1.2f64), (3, 1.05), (4, 2.0), (2, 1.0)] {
            let mut idx = PerfIndex::new(dims);
            let mut records: Vec<(Vec<f64>, usize)> = Vec::new();
            for i in 0..2500u32 {
                let p: Vec<f64> = if i % 4 == 0 && !records.is_empty() {
                    records[rng.random_range(0..records.len())].0.clone()
                } else {
                    (0..dims).map(|_| rng.random_range(0.0..1.0)).collect()
                };
                let len = rng.random_range(1..=12);
                idx.insert(&p, i, len);
                records.push((p, len));
                if i % 53 == 0 || i % 59 == 0 {
                    // Now and then a stored point itself: every copy of it is at perf 0,
                    // whatever its length, and the tie must go to the shortest, then the first.
                    let q: Vec<f64> = if i % 59 == 0 {
                        records[rng.random_range(0..records.len())].0.clone()
                    } else {
                        (0..dims).map(|_| rng.random_range(-0.2..1.2)).collect()
                    };
                    // The least (perf, length, squared distance, order stored), by brute force.
                    let (want, want_len, _, want_item) = (records.iter().zip(0u32..))
                        .map(|((p, n), item)| {
                            let d2: f64 = p.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum();
                            (d2.sqrt() * gamma.powf(*n as f64), *n, d2, item)
                        })
                        .min_by(|a, b| {
                            (a.0.total_cmp(&b.0))
                                .then(a.1.cmp(&b.1))
                                .then(a.2.total_cmp(&b.2))
                                .then(a.3.cmp(&b.3))
                        })
                        .unwrap();
                    let got = idx.best(&q, gamma).unwrap();
                    assert_eq!(
                        (got.perf.to_bits(), got.len, got.neighbour.item),
                        (want.to_bits(), want_len, want_item),
                        "dims {dims}, gamma {gamma}: {} vs {want}",
                        got.perf
                    );
                    let (p, _) = &records[got.neighbour.item as usize];
                    assert_eq!(&p[..], &got.neighbour.point[..dims]);
                }
            }
            let rebuilt =
                PerfIndex::rebuild(serde_roundtrip(&idx.all), |item| records[item as usize].1);
            for _ in 0..50 {
                let q: Vec<f64> = (0..dims).map(|_| rng.random_range(0.0..1.0)).collect();
                assert_eq!(rebuilt.best(&q, gamma), idx.best(&q, gamma));
                assert_eq!(
                    rebuilt.nearest_of_length(&q, 3, 5),
                    idx.nearest_of_length(&q, 3, 5)
                );
            }
        }
    }

    fn serde_roundtrip(idx: &OutcomeIndex) -> OutcomeIndex {
        let bytes = bincode::serde::encode_to_vec(idx, bincode::config::standard()).unwrap();
        bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
            .unwrap()
            .0
    }

    /// A memory of single primitives takes the shortcut (its one length is the whole index):
    /// the brute force's minimum still, the first stored among equals.
    #[test]
    fn one_length_only_is_the_brute_force_minimum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut idx = PerfIndex::new(2);
        let mut points: Vec<[f64; 2]> = Vec::new();
        for i in 0..900u32 {
            let p = if i % 5 == 0 && i > 0 {
                points[rng.random_range(0..points.len())]
            } else {
                [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)]
            };
            idx.insert(&p, i, 1);
            points.push(p);
            let q = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let d2 = |p: &[f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let want = points.iter().map(d2).fold(f64::INFINITY, f64::min);
            let got = idx.best(&q, 1.2).unwrap();
            assert_eq!(got.len, 1);
            assert!((got.neighbour.dist2 - want).abs() < 1e-15, "after {i}");
            assert!((got.perf - want.sqrt() * 1.2).abs() < 1e-12);
        }
    }

    /// Records of one length for a long while, then of others (the second length's arrival
    /// makes the first one's index from the records so far): every answer is the brute
    /// force's, before and after, and a restored index gives the same.
    #[test]
    fn a_late_second_length_is_indexed_from_the_records_so_far() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut idx = PerfIndex::new(2);
        let mut records: Vec<([f64; 2], usize)> = Vec::new();
        for i in 0..1500u32 {
            let len = if i < 700 { 3 } else { rng.random_range(1..=4) };
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            idx.insert(&p, i, len);
            records.push((p, len));
            if i % 37 != 0 {
                continue;
            }
            let q = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let d2 = |p: &[f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            for len in 1..=4 {
                let mut want: Vec<(f64, u32)> = (0u32..)
                    .zip(&records)
                    .filter(|(_, r)| r.1 == len)
                    .map(|(id, r)| (d2(&r.0), id))
                    .collect();
                want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                want.truncate(5);
                let got: Vec<(f64, u32)> = idx
                    .nearest_of_length(&q, len, 5)
                    .iter()
                    .map(|n| (n.dist2, n.item))
                    .collect();
                assert_eq!(got, want, "after {i}, length {len}");
            }
            let want = records
                .iter()
                .map(|(p, n)| d2(p).sqrt() * 1.2f64.powf(*n as f64))
                .fold(f64::INFINITY, f64::min);
            let got = idx.best(&q, 1.2).unwrap();
            assert!((got.perf - want).abs() < 1e-12, "after {i}");
            assert_eq!(records[got.neighbour.item as usize].1, got.len);
        }
        let rebuilt = PerfIndex::rebuild(serde_roundtrip(&idx.all), |id| records[id as usize].1);
        for _ in 0..50 {
            let q = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            assert_eq!(rebuilt.best(&q, 1.2), idx.best(&q, 1.2));
            for len in 1..=4 {
                assert_eq!(
                    rebuilt.nearest_of_length(&q, len, 5),
                    idx.nearest_of_length(&q, len, 5)
                );
            }
        }
    }

    #[test]
    fn an_empty_index_has_no_best_and_no_length() {
        let idx = PerfIndex::new(2);
        assert!(idx.best(&[0.5, 0.5], 1.2).is_none());
        assert!(idx.nearest_of_length(&[0.5, 0.5], 0, 5).is_empty());
        assert!(idx.nearest_of_length(&[0.5, 0.5], 4, 5).is_empty());
    }
}
