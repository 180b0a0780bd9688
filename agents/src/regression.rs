//! Local regression on the k nearest neighbours (paper, section 3.3.1), the local optimisation of
//! both autonomous strategies: a locally weighted linear regression (LWLR, as explauto's
//! sensorimotor models have it) from the neighbours' normalised outcomes to what produced them
//! (an action's parameters, a procedure's normalised subgoals), evaluated at the goal.
//!
//! The reading, with its reasons (docs/learner.md, "Departures and readings"):
//! - The neighbourhood is local in both spaces, as explauto's LWLR is when asked over both its
//!   input and output dimensions: each neighbour weighs exp(-d^2 / (2 sigma^2)) for its
//!   outcome's distance d to the goal, times exp(-e^2 / (2 sigma_output^2)) for the RMS distance
//!   e of its output from the base's (M's best record). An inverse is not a function: outcomes
//!   near the goal are often reached by unrelated actions (two arm postures touching one
//!   place), and a fit across them averages the postures into an action that reaches neither;
//!   weighing by the distance to the base keeps the fit to the base's own family.
//! - Weights are taken relative to the largest one, so that far neighbours never underflow all
//!   together (a weighted least-squares fit does not change when every weight is scaled alike).
//! - The linear model is centred on the goal, so its intercept is the prediction, and the ridge
//!   shrinks the slopes only: with fewer neighbours than dims + 1, or neighbours on a line (a
//!   family of actions varying in one direction), the fit stays defined and tends to the
//!   weighted mean instead of extrapolating; it never needs a minimum number of neighbours.

use common::outcome::MAX_DIMS;
use nalgebra::{SMatrix, SVector};

// `Lwlr::predict` has a fit for each size of query up to MAX_DIMS.
const _: () = assert!(MAX_DIMS == 4, "Lwlr::predict needs a fit::<MAX_DIMS + 1>");

/// The regression's settings (an algorithm file's `params.regression_sigma`,
/// `params.regression_sigma_output` and `params.regression_ridge`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lwlr {
    /// Width of the Gaussian weights on the outcomes' distance, normalised outcome units.
    pub sigma: f64,
    /// Width of the Gaussian weights on the outputs' RMS distance from the base's.
    pub sigma_output: f64,
    /// Ridge on the slopes, relative to the total weight.
    pub ridge: f64,
}

/// One neighbour: its normalised outcome and what produced it.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    pub outcome: &'a [f64],
    pub output: &'a [f64],
}

impl Lwlr {
    /// The output the neighbours predict at `query`, around `base` (the output of the record
    /// the strategy would reuse without regression); `None` with no neighbour, a query of more
    /// than [`MAX_DIMS`] coordinates (no outcome space has more), neighbours whose sizes differ
    /// from the query's, the base's or each other's, or a fit that is not finite.
    pub fn predict(&self, samples: &[Sample<'_>], query: &[f64], base: &[f64]) -> Option<Vec<f64>> {
        let (d, m) = (query.len(), base.len());
        if samples.is_empty()
            || d > MAX_DIMS
            || samples
                .iter()
                .any(|s| s.outcome.len() != d || s.output.len() != m)
        {
            return None;
        }
        match d + 1 {
            1 => self.fit::<1>(samples, query, base),
            2 => self.fit::<2>(samples, query, base),
            3 => self.fit::<3>(samples, query, base),
            4 => self.fit::<4>(samples, query, base),
            5 => self.fit::<5>(samples, query, base),
            _ => unreachable!("d <= MAX_DIMS was checked"),
        }
    }

    /// [`Lwlr::predict`] for N = dims + 1 (a query of N - 1 coordinates, sizes checked): the
    /// fit's matrix on the stack at its size, each output solved as its own column (as a
    /// solve of all the columns at once does, in the same order), nothing allocated but each
    /// sample's w z (N values) and the prediction.
    fn fit<const N: usize>(
        &self,
        samples: &[Sample<'_>],
        query: &[f64],
        base: &[f64],
    ) -> Option<Vec<f64>> {
        let m = base.len();
        let sq =
            |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
        let (two_s2, two_o2) = (
            2.0 * self.sigma * self.sigma,
            2.0 * self.sigma_output * self.sigma_output,
        );
        let exponent = |s: &Sample<'_>| -> f64 {
            sq(s.outcome, query) / two_s2 + sq(s.output, base) / (m.max(1) as f64) / two_o2
        };
        // Per sample, its w z (the weight times each z): B's column k is the sum of w z y[k].
        // Each sample's exponent waits in its first slot until the nearest one is known (it
        // was computed twice, the outputs' distances the larger part).
        let mut wz: Vec<[f64; N]> = samples.iter().map(|s| [exponent(s); N]).collect();
        let nearest = wz.iter().map(|e| e[0]).fold(f64::INFINITY, f64::min);
        // Normal equations of the weighted fit, z = [1, outcome - query]; each sum runs over the
        // samples in their order.
        let mut a = SMatrix::<f64, N, N>::zeros();
        let mut total = 0.0;
        for (s, slot) in samples.iter().zip(wz.iter_mut()) {
            let w = (nearest - slot[0]).exp();
            total += w;
            let mut z = [1.0; N];
            for (zj, (o, q)) in z[1..].iter_mut().zip(s.outcome.iter().zip(query)) {
                *zj = o - q;
            }
            let wzs = z.map(|zi| w * zi);
            for (i, wzi) in wzs.iter().enumerate() {
                for (j, zj) in z.iter().enumerate() {
                    a[(i, j)] += wzi * zj;
                }
            }
            *slot = wzs;
        }
        for j in 1..N {
            a[(j, j)] += self.ridge * total;
        }
        let chol = a.cholesky()?;
        let mut prediction = Vec::with_capacity(m);
        for k in 0..m {
            let mut column = SVector::<f64, N>::zeros();
            for (s, wzs) in samples.iter().zip(&wz) {
                let y = s.output[k];
                for (c, wzi) in column.iter_mut().zip(wzs) {
                    *c += wzi * y;
                }
            }
            chol.solve_mut(&mut column);
            // Row 0 of the solution: the intercept, the prediction at the query.
            if !column[0].is_finite() {
                return None;
            }
            prediction.push(column[0]);
        }
        Some(prediction)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const FIT: Lwlr = Lwlr {
        sigma: 0.1,
        sigma_output: 1e3,
        ridge: 1e-9,
    };

    fn samples<'a>(xs: &'a [Vec<f64>], ys: &'a [Vec<f64>]) -> Vec<Sample<'a>> {
        xs.iter()
            .zip(ys)
            .map(|(x, y)| Sample {
                outcome: x,
                output: y,
            })
            .collect()
    }

    /// A map that is linear near the goal is recovered at the goal from neighbours around it,
    /// in 2 and 4 dimensions (where the old gate, more than dims + 1 of 5, never let it run).
    #[test]
    fn a_locally_linear_map_is_recovered_at_the_goal() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for d in [2usize, 4] {
            let m = 14;
            let slope: Vec<Vec<f64>> = (0..m)
                .map(|_| (0..d).map(|_| rng.random_range(-1.0..1.0)).collect())
                .collect();
            let f = |x: &[f64]| -> Vec<f64> {
                slope
                    .iter()
                    .map(|row| 0.3 + row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>())
                    .collect()
            };
            let goal: Vec<f64> = (0..d).map(|_| rng.random_range(0.3..0.7)).collect();
            let xs: Vec<Vec<f64>> = (0..5)
                .map(|_| {
                    goal.iter()
                        .map(|g| g + rng.random_range(-0.05..0.05))
                        .collect()
                })
                .collect();
            let ys: Vec<Vec<f64>> = xs.iter().map(|x| f(x)).collect();
            let nearest = &ys[0];
            let got = FIT.predict(&samples(&xs, &ys), &goal, nearest).unwrap();
            let err = |p: &[f64]| -> f64 {
                p.iter()
                    .zip(f(&goal))
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            assert!(err(&got) < 1e-6, "d = {d}: error {}", err(&got));
            assert!(
                err(nearest) > 1e-3,
                "the test needs the goal off the samples"
            );
        }
    }

    /// Too few neighbours for a full fit, or all on a line: the fit stays finite, and one
    /// neighbour predicts its own output.
    #[test]
    fn few_or_collinear_neighbours_give_a_finite_fit() {
        let fit = Lwlr {
            sigma: 0.1,
            sigma_output: 1e3,
            ridge: 1e-3,
        };
        let xs = vec![vec![0.5, 0.5, 0.5, 0.5]];
        let ys = vec![vec![0.25, -0.75]];
        assert_eq!(
            fit.predict(&samples(&xs, &ys), &[0.6, 0.4, 0.5, 0.5], &ys[0]),
            Some(ys[0].clone())
        );
        let xs: Vec<Vec<f64>> = (0..6).map(|i| vec![0.1 * i as f64, 0.5]).collect();
        let ys: Vec<Vec<f64>> = (0..6).map(|i| vec![0.2 * i as f64]).collect();
        let p = fit
            .predict(&samples(&xs, &ys), &[0.25, 0.9], &ys[2])
            .unwrap();
        assert!((p[0] - 0.5).abs() < 0.01, "along the line: {p:?}");
        // Far neighbours: weights relative to the nearest, so nothing underflows.
        let far: Vec<Vec<f64>> = xs.iter().map(|x| vec![x[0] + 50.0, x[1]]).collect();
        assert!(fit
            .predict(&samples(&far, &ys), &[0.25, 0.5], &ys[2])
            .is_some());
    }

    /// Two families of outputs reach outcomes near the goal (an inverse that is not a
    /// function): around a base of one family, the other does not drag the fit to their mean.
    #[test]
    fn a_fit_keeps_to_the_base_family() {
        let fit = Lwlr {
            sigma: 0.1,
            sigma_output: 0.1,
            ridge: 1e-3,
        };
        let xs: Vec<Vec<f64>> = (0..6).map(|i| vec![0.45 + 0.02 * i as f64]).collect();
        // Outcome x reached by output x - 0.5 (family A, even i) or by 0.9 - x (family B, odd i).
        let ys: Vec<Vec<f64>> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| vec![if i % 2 == 0 { x[0] - 0.5 } else { 0.9 - x[0] }])
            .collect();
        let p = fit.predict(&samples(&xs, &ys), &[0.5], &ys[0]).unwrap();
        assert!((p[0] - 0.0).abs() < 0.01, "family A at the goal: {p:?}");
        let p = fit.predict(&samples(&xs, &ys), &[0.5], &ys[1]).unwrap();
        assert!((p[0] - 0.4).abs() < 0.01, "family B at the goal: {p:?}");
    }

    #[test]
    fn no_neighbour_or_mismatched_sizes_predict_nothing() {
        assert_eq!(FIT.predict(&[], &[0.5, 0.5], &[0.1]), None);
        let xs = vec![vec![0.5, 0.5], vec![0.4]];
        let ys = vec![vec![0.1], vec![0.2]];
        assert_eq!(FIT.predict(&samples(&xs, &ys), &[0.5, 0.5], &[0.1]), None);
        let ys = vec![vec![0.1], vec![f64::NAN]];
        let xs = vec![vec![0.5, 0.5], vec![0.4, 0.4]];
        assert_eq!(FIT.predict(&samples(&xs, &ys), &[0.5, 0.5], &[0.1]), None);
    }

    /// The fit as this module computed it before its fits were sized, written again with heap
    /// matrices for every size (it had fixed-size ones for 3 to 5 rows, which factor and solve
    /// by the same loops): the normal equations, all the outputs solved at once.
    fn dense(fit: &Lwlr, samples: &[Sample<'_>], query: &[f64], base: &[f64]) -> Option<Vec<f64>> {
        use nalgebra::DMatrix;
        let (d, m) = (query.len(), base.len());
        let sq =
            |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
        let (two_s2, two_o2) = (
            2.0 * fit.sigma * fit.sigma,
            2.0 * fit.sigma_output * fit.sigma_output,
        );
        let exponents: Vec<f64> = samples
            .iter()
            .map(|s| {
                sq(s.outcome, query) / two_s2 + sq(s.output, base) / (m.max(1) as f64) / two_o2
            })
            .collect();
        let nearest = exponents.iter().copied().fold(f64::INFINITY, f64::min);
        let n = d + 1;
        let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * m]);
        let mut total = 0.0;
        for (s, e) in samples.iter().zip(&exponents) {
            let w = (nearest - e).exp();
            total += w;
            let mut z = vec![1.0; n];
            for j in 0..d {
                z[j + 1] = s.outcome[j] - query[j];
            }
            for i in 0..n {
                let wz = w * z[i];
                for (j, zj) in z.iter().enumerate() {
                    a[j * n + i] += wz * zj;
                }
                for (k, y) in s.output.iter().enumerate() {
                    b[k * n + i] += wz * y;
                }
            }
        }
        for j in 1..n {
            a[j * n + j] += fit.ridge * total;
        }
        let beta = DMatrix::from_vec(n, n, a)
            .cholesky()?
            .solve(&DMatrix::from_vec(n, m, b));
        let p: Vec<f64> = beta.row(0).iter().copied().collect();
        p.iter().all(|v| v.is_finite()).then_some(p)
    }

    /// Each size of fit (queries of 0 to MAX_DIMS coordinates) gives the dense fit's
    /// predictions bit for bit (the runs' files do not move), over output sizes and numbers
    /// of neighbours.
    #[test]
    fn the_sized_fit_is_the_dense_fit_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let fit = Lwlr {
            sigma: 0.07,
            sigma_output: 0.4,
            ridge: 1e-4,
        };
        let mut compared = 0;
        for d in 0..=MAX_DIMS {
            for m in [1usize, 7, 14] {
                for k in [1usize, 2, 5, 9] {
                    for _ in 0..20 {
                        let xs: Vec<Vec<f64>> = (0..k)
                            .map(|_| (0..d).map(|_| rng.random_range(0.0..1.0)).collect())
                            .collect();
                        let ys: Vec<Vec<f64>> = (0..k)
                            .map(|_| (0..m).map(|_| rng.random_range(-1.0..1.0)).collect())
                            .collect();
                        let query: Vec<f64> = (0..d).map(|_| rng.random_range(0.0..1.0)).collect();
                        let want = dense(&fit, &samples(&xs, &ys), &query, &ys[0]);
                        let got = fit.predict(&samples(&xs, &ys), &query, &ys[0]);
                        let bits = |p: &Option<Vec<f64>>| {
                            p.as_ref()
                                .map(|p| p.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                        };
                        assert_eq!(bits(&got), bits(&want), "d {d}, m {m}, k {k}");
                        compared += want.is_some() as usize;
                    }
                }
            }
        }
        assert!(compared > 1000, "only {compared} fits were compared");
    }
}
