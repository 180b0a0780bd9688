//! The exact search behind M (paper, section 3.2): the record of least perf = d * gamma^n over
//! every record of an outcome space, not among the k nearest by distance only.
//!
//! A record's perf grows with its distance d to the goal and with its length n, so a shorter
//! record a little farther away can beat the nearest one. The records of a space are indexed
//! once, each point with its record's length, and every node of the tree knows the set of
//! lengths under it. M's search walks the one tree, nearer cells first, and skips every node
//! where even its distance times the least weight of its lengths cannot beat the best so far,
//! so that a length is only looked for as far away as it could still win. When the index still
//! remembers the goal's nearest record (the strategy asked for it just before), the walk starts
//! from it: a first perf to beat, and d_min, a distance under which no record lies (the bound
//! is then max(the node's distance, d_min)). A search for the nearest first, when it was not
//! remembered, cost more than it saved: 744 node visits an iteration at 250,000 iterations
//! (the nearest searches and the walks) against 532 without it. Until
//! 2026-12 every length had a tree of its own besides the whole one, searched one after the
//! other: every point was stored twice, and a goal's search went down as many trees (46
//! searches an iteration at 250,000 iterations, most of them down trees whose nodes were not in
//! the cache). The answers are the same: the least (perf, length, distance, order stored), as a
//! brute force would find it.

use crate::index::{Neighbour, OutcomeIndex, PerfCandidate, Weights};
use std::cell::{Ref, RefCell};

/// One outcome space's records.
#[derive(Debug)]
pub struct PerfIndex {
    all: OutcomeIndex,
    /// Some(n) while every record stored has length n (a learner of single primitives, all
    /// its life): the nearest record is then the one of least perf.
    one_length: Option<u32>,
    /// The weights of the last search, for its gamma and the longest length then stored.
    weights: RefCell<Option<(u64, u32, Weights)>>,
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
            one_length: None,
            weights: RefCell::new(None),
        }
    }

    /// The index of a restored memory (a checkpoint keeps the points without their lengths):
    /// the points inserted again in their order, with their lengths, make the tree the saved
    /// run had.
    pub fn rebuild(all: OutcomeIndex, len_of: impl Fn(u32) -> usize) -> Self {
        let mut idx = PerfIndex::new(all.dims());
        for (point, item) in all.entries() {
            idx.insert(point, item, len_of(item));
        }
        idx
    }

    /// Adds a record of length `len` at `point` (normalised coordinates).
    pub fn insert(&mut self, point: &[f64], item: u32, len: usize) {
        let len = stored_length(len);
        self.one_length = match (self.one_length, self.all.is_empty()) {
            (_, true) => Some(len),
            (Some(n), false) if n == len => Some(n),
            _ => None,
        };
        self.all.insert_of_length(point, item, len);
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

    /// The `k` nearest records of length `len`, nearest first. While every record has that
    /// length, they are the k nearest of all, and the first is remembered as the nearest
    /// ([`OutcomeIndex::nearest_remembering`]): asked first, this search answers
    /// [`Self::nearest_distance`] and [`Self::best`] for the same goal too.
    pub fn nearest_of_length(&self, query: &[f64], len: usize, k: usize) -> Vec<Neighbour> {
        self.nearest_of_length_as(query, len, k, |n| n)
    }

    /// [`Self::nearest_of_length`], each neighbour given to `f` (one collection, of its answers).
    pub fn nearest_of_length_as<T>(
        &self,
        query: &[f64],
        len: usize,
        k: usize,
        f: impl FnMut(Neighbour) -> T,
    ) -> Vec<T> {
        match u32::try_from(len) {
            Ok(len) if self.one_length == Some(len) => self.all.nearest_remembering_as(query, k, f),
            Ok(len) => self.all.nearest_of_length_as(query, len, k, f),
            Err(_) => Vec::new(),
        }
    }

    /// The length of every record, while they all have one (a learner of single primitives).
    pub fn one_length(&self) -> Option<usize> {
        self.one_length.map(|n| n as usize)
    }

    /// gamma^len, as `gamma.powf(len as f64)` computes it (a record's weight in its perf): from
    /// the weights the searches keep, where they reach that length.
    pub fn weight(&self, gamma: f64, len: usize) -> f64 {
        self.weights(gamma).weight(len)
    }

    /// The weights for `gamma` up to the longest length stored, made again when either changed.
    fn weights(&self, gamma: f64) -> Ref<'_, Weights> {
        let longest = self.all.longest();
        let kept = matches!(&*self.weights.borrow(), Some((g, l, _)) if *g == gamma.to_bits() && *l == longest);
        if !kept {
            *self.weights.borrow_mut() =
                Some((gamma.to_bits(), longest, Weights::new(gamma, longest)));
        }
        Ref::map(self.weights.borrow(), |w| &w.as_ref().expect("just made").2)
    }

    /// The record of least perf = d * gamma^len, exactly; on a tie the shorter one, then the
    /// nearer (two distances can round to one perf), then the earlier stored one.
    pub fn best(&self, query: &[f64], gamma: f64) -> Option<Best> {
        let weights = self.weights(gamma);
        let seed = |(nearest, at): (Neighbour, usize)| {
            let len = self.all.len_at(at);
            let perf = nearest.dist2.sqrt() * weights.weight(len as usize);
            PerfCandidate {
                perf,
                len,
                dist2: nearest.dist2,
                idx: at as u32,
            }
        };
        // Records of one length only: the least perf is the least distance.
        let found = if self.one_length.is_some() {
            seed(self.all.nearest_one_at(query)?)
        } else {
            // The nearest record, if the index still knows it (the strategy asked for it):
            // a first perf to beat and a distance under which no record lies. Otherwise the
            // walk finds its own (a search for the nearest first cost more than it saved).
            let (seed, d_min) = match self.all.remembered_nearest_at(query) {
                Some(None) => return None,
                Some(Some(n)) => (Some(seed(n)), n.0.dist2.sqrt()),
                None => (None, 0.0),
            };
            self.all.least_perf(query, &weights, d_min, seed)?
        };
        Some(Best {
            neighbour: self.all.neighbour(found.dist2, found.idx as usize),
            len: found.len as usize,
            perf: found.perf,
        })
    }
}

/// A record's length as the index keeps it: at least 1.
fn stored_length(len: usize) -> u32 {
    len.clamp(1, u32::MAX as usize) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// M's search against brute force: random memories with many lengths (some past the 31
    /// that have a bit of their own) and repeated points, a few of them hundreds of times (leaves
    /// of copies); and the nearest of one length too.
    #[test]
    fn the_best_perf_is_the_brute_force_minimum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (dims, gamma) in [(2, 1.2f64), (3, 1.05), (4, 2.0), (2, 1.0), (3, 0.9)] {
            let mut idx = PerfIndex::new(dims);
            let mut records: Vec<(Vec<f64>, usize)> = Vec::new();
            for i in 0..2500u32 {
                let p: Vec<f64> = if i % 4 == 0 && !records.is_empty() {
                    let among = if i % 8 == 0 { 3 } else { records.len() };
                    records[rng.random_range(0..among.min(records.len()))]
                        .0
                        .clone()
                } else {
                    (0..dims).map(|_| rng.random_range(0.0..1.0)).collect()
                };
                let len = if i % 13 == 0 {
                    rng.random_range(29..=40)
                } else {
                    rng.random_range(1..=12)
                };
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
                    // Once the nearest was asked, the walk starts from it: the same answer.
                    idx.all.nearest_one(&q);
                    assert_eq!(idx.best(&q, gamma), Some(got));
                    let (p, _) = &records[got.neighbour.item as usize];
                    assert_eq!(&p[..], &got.neighbour.point[..dims]);
                    // The 5 nearest of one length, by brute force: (squared distance, order).
                    let len = [1, 2, 7, 12, 30, 35][rng.random_range(0..6)];
                    let mut want: Vec<(f64, u32)> = (records.iter().zip(0u32..))
                        .filter(|((_, n), _)| *n == len)
                        .map(|((p, _), item)| {
                            (p.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum(), item)
                        })
                        .collect();
                    want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    want.truncate(5);
                    let got: Vec<(f64, u32)> = (idx.nearest_of_length(&q, len, 5).iter())
                        .map(|n| (n.dist2, n.item))
                        .collect();
                    assert_eq!(got, want, "dims {dims}, length {len}");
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

    /// While every record has one length, its k nearest search remembers the nearest, and the
    /// nearest distance and M answer from it: the same answers as an index never asked for the
    /// k nearest, and the same neighbours as the search by length.
    #[test]
    fn the_k_nearest_of_one_length_answer_as_the_searches_they_spare() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut a, mut b) = (PerfIndex::new(2), PerfIndex::new(2));
        for i in 0..600u32 {
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            a.insert(&p, i, 2);
            b.insert(&p, i, 2);
            let q = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let near = a.nearest_of_length(&q, 2, 5);
            assert_eq!(near, b.all.nearest_of_length(&q, 2, 5), "after {i}");
            assert_eq!(a.best(&q, 1.2), b.best(&q, 1.2), "after {i}");
            assert_eq!(a.nearest_distance(&q), b.nearest_distance(&q), "after {i}");
        }
        assert_eq!(a.one_length(), Some(2));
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
