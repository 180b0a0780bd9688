//! Mean and standard deviation over runs, and the Mann-Whitney U test the paper's comparisons
//! call for: runs are few (5 to 10 per algorithm) and their errors far from normal (an
//! algorithm that never reaches a space scores exactly 5 on it), so a rank test.

/// Mean and sample standard deviation (0 for a single value).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// The q-quantile (0 <= q <= 1) of sorted values, interpolated linearly between the two
/// nearest ranks (numpy's default, Hyndman and Fan's type 7); NaN when there are none.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// First quartile, median and third quartile of `v` (any order).
pub fn quartiles(v: &[f64]) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    (quantile(&s, 0.25), quantile(&s, 0.5), quantile(&s, 0.75))
}

/// The result of a two-sided Mann-Whitney U test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitney {
    /// min(U1, U2), ties counting one half.
    pub u: f64,
    /// Two-sided p-value: twice the smaller tail of U's distribution at the observed U
    /// (at most 1).
    pub p: f64,
    /// Whether `p` is exact (U's permutation distribution given the pooled sample's ties,
    /// counted) or the normal approximation with tie and continuity corrections (large samples).
    pub exact: bool,
}

/// Largest n1 * n2 for which U's exact distribution is counted; above it the normal
/// approximation is close (for 50 runs against 50 the counting takes about 25 million
/// additions, so the bound is a matter of speed, not of accuracy).
pub const EXACT_MAX: usize = 2500;

/// The pooled sample's tie structure: per distinct value in increasing order, how many of the
/// pooled values have it and how many of them belong to the first sample.
fn tie_groups(a: &[f64], b: &[f64]) -> Vec<(usize, usize)> {
    let mut pooled: Vec<(f64, bool)> = a
        .iter()
        .map(|&x| (x, true))
        .chain(b.iter().map(|&x| (x, false)))
        .collect();
    pooled.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut groups: Vec<(usize, usize)> = Vec::new();
    let mut last: Option<f64> = None;
    for (x, in_a) in pooled {
        if last != Some(x) {
            groups.push((0, 0));
            last = Some(x);
        }
        if let Some(g) = groups.last_mut() {
            g.0 += 1;
            g.1 += usize::from(in_a);
        }
    }
    groups
}

/// 2 U1 (an integer: a tie counts one half) for `from_a[g]` values of the first sample in each
/// group `g` of `sizes`: each of them beats every second-sample value of the groups below and
/// ties with those of its own group.
fn twice_u1(sizes: impl Iterator<Item = (usize, usize)>) -> usize {
    let (mut below_b, mut twice) = (0, 0);
    for (t, x) in sizes {
        twice += 2 * x * below_b + x * (t - x);
        below_b += t - x;
    }
    twice
}

/// The exact distribution of 2 U1 over every way of taking `n1` values out of the pooled sample
/// (all equally likely under the null hypothesis), given its tie groups' sizes: `counts[s]` ways
/// give 2 U1 = s. A dynamic programme over the groups in increasing order; its state is how
/// many first-sample values were taken so far and the 2 U1 they make, and taking x of a group
/// of t (C(t, x) ways) adds 2 x (values below, less those taken) + x (t - x).
fn u_distribution(sizes: &[usize], n1: usize) -> Vec<f64> {
    let n: usize = sizes.iter().sum();
    let n2 = n - n1;
    let width = 2 * n1 * n2 + 1;
    // dp[k][s]: ways to take k first-sample values from the groups so far, making 2 U1 = s.
    let mut dp = vec![vec![0.0f64; width]; n1 + 1];
    dp[0][0] = 1.0;
    let mut below: usize = 0;
    for &t in sizes {
        let mut next = vec![vec![0.0f64; width]; n1 + 1];
        for (k, row) in dp.iter().enumerate() {
            if row.iter().all(|&c| c == 0.0) {
                continue;
            }
            // Only so many second-sample values below: k of `below` were taken.
            let Some(below_b) = below.checked_sub(k) else {
                continue;
            };
            let mut ways = 1.0; // C(t, x)
            for x in 0..=t.min(n1 - k) {
                if x > 0 {
                    ways = ways * (t - x + 1) as f64 / x as f64;
                }
                let shift = 2 * x * below_b + x * (t - x);
                let target = &mut next[k + x];
                for (s, &c) in row.iter().enumerate() {
                    if c != 0.0 && s + shift < width {
                        target[s + shift] += c * ways;
                    }
                }
            }
        }
        dp = next;
        below += t;
    }
    dp.swap_remove(n1)
}

/// Two-sided Mann-Whitney U test of samples `a` and `b`; `None` if either is empty or holds a
/// value that is not finite. Exact (ties included) when n1 * n2 <= [`EXACT_MAX`].
pub fn mann_whitney(a: &[f64], b: &[f64]) -> Option<MannWhitney> {
    let (n1, n2) = (a.len(), b.len());
    if n1 == 0 || n2 == 0 || a.iter().chain(b).any(|x| !x.is_finite()) {
        return None;
    }
    let groups = tie_groups(a, b);
    let twice = twice_u1(groups.iter().copied());
    let (f1, f2) = (n1 as f64, n2 as f64);
    let u1 = twice as f64 / 2.0;
    let u = u1.min(f1 * f2 - u1);
    if n1 * n2 <= EXACT_MAX {
        let sizes: Vec<usize> = groups.iter().map(|g| g.0).collect();
        let counts = u_distribution(&sizes, n1);
        let total: f64 = counts.iter().sum();
        let lower: f64 = counts[..=twice].iter().sum();
        let upper: f64 = counts[twice..].iter().sum();
        return Some(MannWhitney {
            u,
            p: (2.0 * lower.min(upper) / total).min(1.0),
            exact: true,
        });
    }
    let n = (n1 + n2) as f64;
    let tie_term: f64 = groups
        .iter()
        .map(|g| {
            let t = g.0 as f64;
            t * t * t - t
        })
        .sum();
    let var = f1 * f2 / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)));
    if var <= 0.0 {
        // Every value tied: the samples cannot be told apart.
        return Some(MannWhitney {
            u,
            p: 1.0,
            exact: false,
        });
    }
    let z = ((u - f1 * f2 / 2.0).abs() - 0.5).max(0.0) / var.sqrt();
    Some(MannWhitney {
        u,
        p: erfc(z / std::f64::consts::SQRT_2).min(1.0),
        exact: false,
    })
}

/// Holm's step-down correction of a family of p-values (Holm 1979), in their order: the i-th
/// smallest of m is multiplied by m - i + 1, and each adjusted value is at least the one before
/// it in increasing order (at most 1). Rejecting where the adjusted p is below alpha keeps the
/// chance of any false rejection in the family below alpha.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// The complementary error function (Numerical Recipes' erfcc: fractional error below 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference p-values, computed independently (Python 3.11, scipy 1.17.1) by enumerating
    /// every way of splitting the pooled sample, and the same from scipy's permutation test:
    ///
    /// ```python
    /// import itertools, numpy as np
    /// from scipy import stats
    /// def u1(x, y): return sum((a > b) + 0.5 * (a == b) for a in x for b in y)
    /// def exact_enum(x, y):
    ///     pooled = list(x) + list(y); n1 = len(x); obs = u1(x, y)
    ///     us = np.array([u1([pooled[i] for i in S],
    ///                       [pooled[i] for i in range(len(pooled)) if i not in S])
    ///                    for S in map(set, itertools.combinations(range(len(pooled)), n1))])
    ///     lo, hi = np.mean(us <= obs + 1e-9), np.mean(us >= obs - 1e-9)
    ///     return min(obs, n1 * len(y) - obs), min(1.0, 2 * min(lo, hi))
    /// def perm(x, y):  # agrees with exact_enum on every case below
    ///     return stats.permutation_test(
    ///         (x, y), lambda a, b: stats.mannwhitneyu(a, b).statistic,
    ///         permutation_type='independent', n_resamples=np.inf,
    ///         alternative='two-sided', vectorized=False).pvalue
    /// ```
    ///
    /// (samples a, samples b, U = min(U1, U2), exact two-sided p)
    #[allow(clippy::type_complexity)]
    const EXACT_REFERENCES: [(&[f64], &[f64], f64, f64); 6] = [
        // No ties: also scipy.stats.mannwhitneyu(method='exact'), 2 / C(10, 5).
        (
            &[1.0, 2.0, 3.0, 4.0, 5.0],
            &[6.0, 7.0, 8.0, 9.0, 10.0],
            0.0,
            0.007936507936507936,
        ),
        // No ties, interleaved: also mannwhitneyu(method='exact').
        (
            &[1.0, 3.0, 5.0, 7.0],
            &[2.0, 4.0, 6.0, 8.0],
            6.0,
            0.6857142857142857,
        ),
        // A tie across the samples (the normal approximation says 0.0254).
        (
            &[5.0, 5.0, 5.0, 5.0, 5.0],
            &[1.0, 2.0, 3.0, 4.0, 5.0],
            2.5,
            0.047619047619047616,
        ),
        // Issue 18's case: the Teachers baseline's 5 equal final errors against 5 lower ones.
        // The normal approximation said 0.0075, below the smallest p 5 runs each can give.
        (
            &[0.101; 5],
            &[0.03, 0.031, 0.045, 0.05, 0.06],
            0.0,
            0.007936507936507936,
        ),
        // Unequal sizes, ties within and across the samples, at 5 (never reached).
        (
            &[0.1, 0.2, 0.2, 0.3, 5.0, 5.0],
            &[0.2, 0.3, 0.3, 5.0, 5.0, 5.0, 5.0],
            13.0,
            0.30885780885780884,
        ),
        // A tie structure whose distribution of U is not symmetric: twice the smaller tail.
        (
            &[1.0, 1.0, 1.0, 2.0],
            &[1.0, 3.0, 4.0],
            2.5,
            0.2857142857142857,
        ),
    ];

    #[test]
    fn exact_p_values_match_an_independent_enumeration() {
        for (a, b, u, p) in EXACT_REFERENCES {
            for (x, y) in [(a, b), (b, a)] {
                let r = mann_whitney(x, y).unwrap();
                assert!(r.exact, "{x:?} {y:?}");
                assert_eq!(r.u, u, "{x:?} {y:?}");
                assert!((r.p - p).abs() < 1e-12, "{x:?} {y:?}: {} for {p}", r.p);
            }
        }
    }

    #[test]
    fn ten_equal_values_against_ten_lower_ones() {
        // exact_enum([0.101] * 10, [0.03 + 0.001 * i for i in range(10)]) above: 2 / C(20, 10)
        // (the normal approximation said 6.39e-5).
        let lower: Vec<f64> = (0..10).map(|i| 0.03 + 0.001 * f64::from(i)).collect();
        let r = mann_whitney(&[0.101; 10], &lower).unwrap();
        assert!(r.exact);
        assert_eq!(r.u, 0.0);
        assert!((r.p - 1.082508822446903e-05).abs() < 1e-17, "{}", r.p);
    }

    #[test]
    fn large_samples_use_the_normal_approximation_with_ties() {
        // x = [(i*7) % 13 for i in range(60)]; y = [(i*5) % 11 + 2 for i in range(50)]
        // stats.mannwhitneyu(x, y, method='asymptotic') gives U1 = 1233, p = 0.10851059331103742.
        let x: Vec<f64> = (0..60).map(|i| f64::from((i * 7) % 13)).collect();
        let y: Vec<f64> = (0..50).map(|i| f64::from((i * 5) % 11 + 2)).collect();
        let r = mann_whitney(&x, &y).unwrap();
        assert!(!r.exact);
        assert_eq!(r.u, 1233.0);
        // erfc's fractional error is below 1.2e-7.
        assert!((r.p - 0.10851059331103742).abs() < 1e-6, "{}", r.p);
    }

    #[test]
    fn the_exact_distribution_counts_every_arrangement() {
        // No ties: the number of arrangements giving each U, symmetric, C(10, 4) in all.
        let d = u_distribution(&[1; 10], 4);
        assert_eq!(d.len(), 49);
        assert_eq!(d.iter().sum::<f64>(), 210.0);
        let at_u: Vec<f64> = d.iter().step_by(2).copied().collect();
        assert_eq!(&at_u[..3], &[1.0, 1.0, 2.0]);
        for u in 0..25 {
            assert_eq!(at_u[u], at_u[24 - u]);
        }
        // One group of 3 below two single values, 2 taken: C(5, 2) = 10 ways.
        let d = u_distribution(&[3, 1, 1], 2);
        assert_eq!(d.iter().sum::<f64>(), 10.0);
        // Both from the group: each ties with the group's third, U1 = 2 * 0.5 = 1 (3 ways);
        // one from it (ties with two: 1) and the fourth value (beats two: 2), U1 = 3 (3 ways);
        // one from it and the fifth (beats three), U1 = 4 (3 ways); the fourth and the fifth,
        // U1 = 3 + 3 = 6 (1 way). d is indexed by 2 U1.
        assert_eq!(d.len(), 13);
        assert_eq!((d[2], d[6], d[8], d[12]), (3.0, 3.0, 3.0, 1.0));
        // Every value tied: U is always n1 n2 / 2, p = 1.
        let all_tied = mann_whitney(&[5.0; 3], &[5.0; 4]).unwrap();
        assert_eq!((all_tied.u, all_tied.p, all_tied.exact), (6.0, 1.0, true));
    }

    #[test]
    fn holm_steps_down() {
        // Sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> 0.06.
        let adjusted = holm(&[0.01, 0.04, 0.03, 0.005]);
        let expected = [0.03, 0.06, 0.06, 0.02];
        for (a, e) in adjusted.iter().zip(expected) {
            assert!((a - e).abs() < 1e-15, "{adjusted:?}");
        }
        assert_eq!(holm(&[0.5, 0.9]), vec![1.0, 1.0]);
        assert!(holm(&[]).is_empty());
    }

    #[test]
    fn bad_samples_give_no_test() {
        assert!(mann_whitney(&[], &[1.0]).is_none());
        assert!(mann_whitney(&[f64::NAN], &[1.0]).is_none());
    }

    #[test]
    fn erfc_matches_known_values() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-6);
        assert!((erfc(-1.0) - 1.842_700_79).abs() < 1e-6);
    }

    #[test]
    fn quartiles_interpolate_as_numpy() {
        // numpy.percentile([5, 1, 4, 2, 3], [25, 50, 75]) = [2, 3, 4];
        // numpy.percentile([1, 2, 3, 10], [25, 50, 75]) = [1.75, 2.5, 4.75].
        assert_eq!(quartiles(&[5.0, 1.0, 4.0, 2.0, 3.0]), (2.0, 3.0, 4.0));
        assert_eq!(quartiles(&[1.0, 2.0, 3.0, 10.0]), (1.75, 2.5, 4.75));
        assert_eq!(quartiles(&[0.7]), (0.7, 0.7, 0.7));
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn mean_and_std() {
        assert_eq!(mean_std(&[2.0]), (2.0, 0.0));
        let (m, s) = mean_std(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 1.0).abs() < 1e-12);
    }
}
