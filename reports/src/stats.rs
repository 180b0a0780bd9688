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

/// The result of a two-sided Mann-Whitney U test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitney {
    /// min(U1, U2).
    pub u: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// Whether `p` is exact (no ties, small samples) or the normal approximation with tie and
    /// continuity corrections.
    pub exact: bool,
}

/// Largest n1 * n2 for which the exact distribution of U is counted.
const EXACT_MAX: usize = 2500;

/// Two-sided Mann-Whitney U test of samples `a` and `b`; `None` if either is empty.
pub fn mann_whitney(a: &[f64], b: &[f64]) -> Option<MannWhitney> {
    let (n1, n2) = (a.len(), b.len());
    if n1 == 0 || n2 == 0 || a.iter().chain(b).any(|x| !x.is_finite()) {
        return None;
    }
    // Average ranks over the pooled samples.
    let mut pooled: Vec<(f64, bool)> = a
        .iter()
        .map(|&x| (x, true))
        .chain(b.iter().map(|&x| (x, false)))
        .collect();
    pooled.sort_by(|x, y| x.0.total_cmp(&y.0));
    let n = pooled.len();
    let mut rank_a = 0.0;
    let mut tie_term = 0.0;
    let mut ties = false;
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && pooled[j + 1].0 == pooled[i].0 {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        if t > 1.0 {
            ties = true;
            tie_term += t * t * t - t;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        rank_a += pooled[i..=j].iter().filter(|p| p.1).count() as f64 * avg;
        i = j + 1;
    }
    let (f1, f2) = (n1 as f64, n2 as f64);
    let u1 = rank_a - f1 * (f1 + 1.0) / 2.0;
    let u2 = f1 * f2 - u1;
    let u = u1.min(u2);
    if !ties && n1 * n2 <= EXACT_MAX {
        let counts = u_distribution(n1, n2);
        let total: f64 = counts.iter().sum();
        let k = u.round() as usize;
        let below: f64 = counts[..=k.min(counts.len() - 1)].iter().sum();
        return Some(MannWhitney {
            u,
            p: (2.0 * below / total).min(1.0),
            exact: true,
        });
    }
    let nf = n as f64;
    let var = f1 * f2 / 12.0 * ((nf + 1.0) - tie_term / (nf * (nf - 1.0)));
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

/// The number of arrangements of two samples of sizes m and n giving each value of U, from
/// N(u; m, n) = N(u - n; m - 1, n) + N(u; m, n - 1).
fn u_distribution(m: usize, n: usize) -> Vec<f64> {
    // table[j][u] for the current m and every n' <= n.
    let mut table: Vec<Vec<f64>> = (0..=n).map(|_| vec![1.0]).collect();
    for mm in 1..=m {
        let mut next: Vec<Vec<f64>> = Vec::with_capacity(n + 1);
        next.push(vec![1.0]);
        for nn in 1..=n {
            let len = mm * nn + 1;
            let mut row = vec![0.0; len];
            for (u, r) in row.iter_mut().enumerate() {
                let a = if u >= nn {
                    table[nn].get(u - nn).copied().unwrap_or(0.0)
                } else {
                    0.0
                };
                let b = next[nn - 1].get(u).copied().unwrap_or(0.0);
                *r = a + b;
            }
            next.push(row);
        }
        table = next;
    }
    table.swap_remove(n)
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

    #[test]
    fn separated_samples_give_the_smallest_exact_p() {
        let r = mann_whitney(&[1.0, 2.0, 3.0, 4.0, 5.0], &[6.0, 7.0, 8.0, 9.0, 10.0]).unwrap();
        assert_eq!(r.u, 0.0);
        assert!(r.exact);
        // 2 arrangements of C(10, 5) = 252 are as extreme.
        assert!((r.p - 2.0 / 252.0).abs() < 1e-12, "{}", r.p);
    }

    #[test]
    fn the_exact_distribution_sums_to_the_arrangements() {
        let d = u_distribution(4, 6);
        assert_eq!(d.len(), 25);
        assert_eq!(d.iter().sum::<f64>(), 210.0);
        assert_eq!(d[0], 1.0);
        assert_eq!(d[1], 1.0);
        assert_eq!(d[2], 2.0);
        // Symmetric.
        for u in 0..25 {
            assert_eq!(d[u], d[24 - u]);
        }
    }

    #[test]
    fn interleaved_samples_are_not_significant() {
        let r = mann_whitney(&[1.0, 3.0, 5.0, 7.0], &[2.0, 4.0, 6.0, 8.0]).unwrap();
        assert!(r.p > 0.5, "{r:?}");
    }

    #[test]
    fn ties_use_the_corrected_normal_approximation() {
        // scipy.stats.mannwhitneyu([5,5,5,5,5], [1,2,3,4,5], method="asymptotic") gives
        // U = 22.5 (min 2.5), p = 0.0253.
        let r = mann_whitney(&[5.0; 5], &[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert!(!r.exact);
        assert_eq!(r.u, 2.5);
        assert!((r.p - 0.0253).abs() < 0.002, "{}", r.p);
        let all_tied = mann_whitney(&[5.0; 3], &[5.0; 4]).unwrap();
        assert_eq!(all_tied.p, 1.0);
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
    fn mean_and_std() {
        assert_eq!(mean_std(&[2.0]), (2.0, 0.0));
        let (m, s) = mean_std(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 1.0).abs() < 1e-12);
    }
}
