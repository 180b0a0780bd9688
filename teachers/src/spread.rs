//! Spreading demonstrations uniformly over an outcome space (paper, section 4.3: "the
//! demonstrations were chosen so as to cover uniformly the reachable outcome spaces").
//!
//! Over a pool of feasible candidates (in normalised outcome coordinates), [`clusters`] splits the
//! pool into k regions of about equal share (k-means): the candidates nearest each region's
//! centre are its targets, in the interior rather than on the edge of the reachable set, where
//! farthest-point sampling would put them and where touches fail most. [`Spreader`]
//! (farthest-point sampling) fills what is left: each next candidate is the one farthest from
//! everything already covered.

use common::Rng;
use rand::Rng as _;

/// Lloyd iterations of [`clusters`].
const LLOYD_ITERATIONS: usize = 25;

/// Splits `features` into `k` clusters by k-means (k-means++ seeding from `rng`, then Lloyd's
/// iterations), and returns per cluster its members' indices, nearest to the centre first.
/// Deterministic for a given generator state; fewer clusters when there are fewer points.
pub fn clusters(features: &[Vec<f64>], k: usize, rng: &mut Rng) -> Vec<Vec<usize>> {
    let n = features.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let k = k.min(n);
    // k-means++: each next centre drawn with probability proportional to the squared distance
    // to the nearest centre so far.
    let mut centres: Vec<Vec<f64>> = vec![features[rng.random_range(0..n)].clone()];
    let mut d2: Vec<f64> = features.iter().map(|f| dist2(f, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = d2.iter().sum();
        let next = if total > 0.0 {
            let mut r = rng.random_range(0.0..total);
            d2.iter()
                .position(|d| {
                    r -= d;
                    r < 0.0
                })
                .unwrap_or(n - 1)
        } else {
            rng.random_range(0..n)
        };
        centres.push(features[next].clone());
        for (f, d) in features.iter().zip(d2.iter_mut()) {
            *d = d.min(dist2(f, &features[next]));
        }
    }
    let mut assign = vec![0usize; n];
    for _ in 0..LLOYD_ITERATIONS {
        let mut changed = false;
        for (i, f) in features.iter().enumerate() {
            let best = nearest(&centres, f);
            if best != assign[i] {
                assign[i] = best;
                changed = true;
            }
        }
        let dims = features[0].len();
        let mut sums = vec![vec![0.0; dims]; k];
        let mut counts = vec![0usize; k];
        for (f, a) in features.iter().zip(&assign) {
            counts[*a] += 1;
            for (s, v) in sums[*a].iter_mut().zip(f) {
                *s += v;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                centres[c] = sums[c].iter().map(|s| s / counts[c] as f64).collect();
            }
        }
        if !changed {
            break;
        }
    }
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (i, a) in assign.iter().enumerate() {
        out[*a].push(i);
    }
    for (c, members) in out.iter_mut().enumerate() {
        members.sort_by(|a, b| {
            dist2(&features[*a], &centres[c]).total_cmp(&dist2(&features[*b], &centres[c]))
        });
    }
    out.retain(|m| !m.is_empty());
    out
}

fn nearest(centres: &[Vec<f64>], f: &[f64]) -> usize {
    let mut best = (0, f64::INFINITY);
    for (c, centre) in centres.iter().enumerate() {
        let d = dist2(f, centre);
        if d < best.1 {
            best = (c, d);
        }
    }
    best.0
}

/// Incremental farthest-point sampling over fixed feature vectors.
#[derive(Debug, Clone)]
pub struct Spreader {
    features: Vec<Vec<f64>>,
    /// Squared distance of each candidate to the nearest covered point (infinite at first).
    nearest: Vec<f64>,
    used: Vec<bool>,
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl Spreader {
    pub fn new(features: Vec<Vec<f64>>) -> Spreader {
        let n = features.len();
        Spreader {
            features,
            nearest: vec![f64::INFINITY; n],
            used: vec![false; n],
        }
    }

    pub fn len(&self) -> usize {
        self.features.len()
    }

    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// Marks a candidate as used (tried), without covering anything.
    pub fn mark_used(&mut self, i: usize) {
        if let Some(u) = self.used.get_mut(i) {
            *u = true;
        }
    }

    /// Marks a point (a candidate's features, or an outcome really reached) as covered.
    pub fn cover(&mut self, point: &[f64]) {
        for (f, n) in self.features.iter().zip(self.nearest.iter_mut()) {
            let d = dist2(f, point);
            if d < *n {
                *n = d;
            }
        }
    }

    /// The unused candidate farthest from everything covered (the first unused one while nothing
    /// is), marked used; `None` when all are used.
    pub fn take_farthest(&mut self) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, (&n, &u)) in self.nearest.iter().zip(&self.used).enumerate() {
            if !u && best.is_none_or(|(_, b)| n > b) {
                best = Some((i, n));
            }
        }
        let (i, _) = best?;
        self.used[i] = true;
        Some(i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spreads_to_the_corners_first() {
        let mut pts = Vec::new();
        for i in 0..=10 {
            for k in 0..=10 {
                pts.push(vec![i as f64 / 10.0, k as f64 / 10.0]);
            }
        }
        let mut s = Spreader::new(pts.clone());
        let first = s.take_farthest().unwrap();
        s.cover(&pts[first]);
        let second = s.take_farthest().unwrap();
        assert!(
            dist2(&pts[first], &pts[second]) >= 2.0 - 1e-9,
            "opposite corner"
        );
    }

    #[test]
    fn clusters_split_a_square_evenly() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for k in 0..40 {
                pts.push(vec![i as f64 / 39.0, k as f64 / 39.0]);
            }
        }
        let mut rng = common::seeded_rng(1);
        let c = clusters(&pts, 4, &mut rng);
        assert_eq!(c.len(), 4);
        for members in &c {
            assert!(
                members.len() > 250 && members.len() < 550,
                "{}",
                members.len()
            );
            // The first member is near the centre of its quarter, not on the edge.
            let f = &pts[members[0]];
            assert!(f.iter().all(|v| (0.1..0.9).contains(v)), "{f:?}");
        }
    }
}
