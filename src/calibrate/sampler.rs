//! The sampler behind `calibrate`, independent of elevators: adaptive
//! Metropolis (Haario, Saksman and Tamminen 2001) with a global scale
//! adapted towards 23.4 % acceptance (Andrieu and Thoms 2008, alg. 4)
//! during warm-up and frozen after it, run as independent chains started
//! at draws of the starting proposal around a mode Nelder–Mead finds. Chains are seeded one stream each and run in
//! parallel, so the draws do not depend on the thread count. It needs the
//! log density only: random-walk moves are robust to the kinks a flat lag
//! prior and interpolation put in a surrogate posterior.

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// How long and how many chains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    pub chains: usize,
    pub warmup: usize,
    pub draws: usize,
    pub seed: u64,
    /// How many draws the starting proposal covariance is worth in the
    /// warm-up's running estimate (0: forgotten at once; a covariance from
    /// a pass before is worth its warm-up).
    pub prior_weight: usize,
}

/// Every chain's kept draws and its acceptance after warm-up.
#[derive(Debug, Clone, PartialEq)]
pub struct Chains {
    /// `draws[c][i]` is draw i of chain c (a point of the space).
    pub draws: Vec<Vec<Vec<f64>>>,
    pub acceptance: f64,
}

impl Chains {
    /// Coordinate j of every chain, chain by chain.
    pub(crate) fn coordinate(&self, j: usize) -> Vec<Vec<f64>> {
        self.draws
            .iter()
            .map(|c| c.iter().map(|x| x[j]).collect())
            .collect()
    }

    /// Every draw, chain after chain.
    pub fn all(&self) -> impl Iterator<Item = &Vec<f64>> {
        self.draws.iter().flatten()
    }
}

/// The maximum of `f` by Nelder–Mead from `start` with initial steps
/// `scale` (standard coefficients; stops after `iterations` or when the
/// simplex's values agree to 1e-10).
pub(crate) fn maximise(
    f: &(dyn Fn(&[f64]) -> f64 + Sync),
    start: &[f64],
    scale: &[f64],
    iterations: usize,
) -> Vec<f64> {
    let d = start.len();
    let mut simplex: Vec<(Vec<f64>, f64)> = (0..=d)
        .map(|i| {
            let mut x = start.to_vec();
            if i > 0 {
                x[i - 1] += scale[i - 1];
            }
            let v = -f(&x);
            (x, v)
        })
        .collect();
    for _ in 0..iterations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[d].1);
        if (worst - best).abs() <= 1e-10 * (1.0 + best.abs()) {
            break;
        }
        let centroid: Vec<f64> = (0..d)
            .map(|j| simplex[..d].iter().map(|(x, _)| x[j]).sum::<f64>() / d as f64)
            .collect();
        let towards = |t: f64| -> Vec<f64> {
            centroid
                .iter()
                .zip(&simplex[d].0)
                .map(|(c, w)| c + t * (w - c))
                .collect()
        };
        let cost = |x: &[f64]| {
            let v = -f(x);
            if v.is_nan() { f64::INFINITY } else { v }
        };
        let r = towards(-1.0);
        let fr = cost(&r);
        if fr < simplex[0].1 {
            let e = towards(-2.0);
            let fe = cost(&e);
            simplex[d] = if fe < fr { (e, fe) } else { (r, fr) };
        } else if fr < simplex[d - 1].1 {
            simplex[d] = (r, fr);
        } else {
            let c = towards(0.5);
            let fc = cost(&c);
            if fc < worst {
                simplex[d] = (c, fc);
            } else {
                let b = simplex[0].0.clone();
                for (x, v) in simplex.iter_mut().skip(1) {
                    *x = x
                        .iter()
                        .zip(&b)
                        .map(|(xi, bi)| bi + 0.5 * (xi - bi))
                        .collect();
                    *v = cost(x);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex.swap_remove(0).0
}

/// One chain: warm-up adapting the proposal (empirical covariance after a
/// tenth of the warm-up, the global scale towards 0.234 acceptance), then
/// `draws` kept with the proposal frozen. Returns the draws and the kept
/// steps' acceptance.
fn chain(
    f: &(dyn Fn(&[f64]) -> f64 + Sync),
    start: &[f64],
    proposal: &DMatrix<f64>,
    s: &Schedule,
    index: usize,
) -> (Vec<Vec<f64>>, f64) {
    let d = start.len();
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    rng.set_stream(index as u64 + 1);
    let mut x = DVector::from_column_slice(start);
    let mut fx = f(start);
    // the jitter keeps the factorisation of a degenerate estimate possible
    let jitter = DMatrix::from_diagonal(&proposal.diagonal().map(|v| 1e-12 * v));
    let mut chol = (proposal + &jitter).cholesky().map_or_else(
        || DMatrix::from_diagonal(&proposal.diagonal().map(f64::sqrt)),
        |c| c.l(),
    );
    let mut log_lambda = (2.38f64 / (d as f64).sqrt()).ln();
    let (mut mean, mut cov) = (x.clone(), proposal.clone());
    let mut kept = Vec::with_capacity(s.draws);
    let mut accepted = 0usize;
    for it in 0..s.warmup + s.draws {
        let z = DVector::from_fn(d, |_, _| StandardNormal.sample(&mut rng));
        let proposal = &x + log_lambda.exp() * (&chol * z);
        let fp = f(proposal.as_slice());
        let u: f64 = rand::RngExt::random(&mut rng);
        let accept = fp.is_finite() && u.ln() < fp - fx;
        if accept {
            x = proposal;
            fx = fp;
        }
        if it < s.warmup {
            let gamma = 1.0 / (it as f64 + 1.0).powf(0.6);
            log_lambda += gamma * (if accept { 1.0 } else { 0.0 } - 0.234);
            // the running mean and covariance of the chain
            // the starting covariance counts as `prior_weight` draws
            let w = 1.0 / (it as f64 + 2.0 + s.prior_weight as f64);
            let delta = &x - &mean;
            mean += w * &delta;
            cov = (1.0 - w) * &cov + w * (&delta * delta.transpose());
            if it >= s.warmup / 10
                && it % 50 == 0
                && let Some(c) = (&cov + &jitter).cholesky()
            {
                chol = c.l();
            }
        } else {
            accepted += accept as usize;
            kept.push(x.iter().copied().collect());
        }
    }
    (kept, accepted as f64 / s.draws.max(1) as f64)
}

/// The proposal covariance of independent steps `scale`.
pub fn diagonal(scale: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_iterator(
        scale.len(),
        scale.iter().map(|v| v * v),
    ))
}

/// Independent chains from draws of `proposal` around `start`, the
/// proposal starting from covariance `proposal` (a posterior covariance
/// saves most of the adaptation).
pub fn sample(
    f: &(dyn Fn(&[f64]) -> f64 + Sync),
    start: &[f64],
    proposal: &DMatrix<f64>,
    s: &Schedule,
) -> Chains {
    // each chain starts at a draw of the proposal around `start`: from a
    // posterior's covariance that is a draw of its Laplace approximation,
    // so the chains start apart and R̂ can tell whether they met
    let spread = proposal.clone().cholesky().map(|c| c.l());
    let runs: Vec<(Vec<Vec<f64>>, f64)> = (0..s.chains)
        .into_par_iter()
        .map(|c| {
            let mut rng = ChaCha8Rng::seed_from_u64(s.seed ^ 0x5eed);
            rng.set_stream(c as u64 + 1);
            let z = DVector::from_fn(start.len(), |_, _| StandardNormal.sample(&mut rng));
            let jittered: Vec<f64> = match &spread {
                Some(l) => (DVector::from_column_slice(start) + l * z)
                    .iter()
                    .copied()
                    .collect(),
                None => start.to_vec(),
            };
            let begin = if f(&jittered).is_finite() {
                jittered
            } else {
                start.to_vec()
            };
            chain(f, &begin, proposal, s, c)
        })
        .collect();
    let acceptance = runs.iter().map(|r| r.1).sum::<f64>() / runs.len().max(1) as f64;
    Chains {
        draws: runs.into_iter().map(|r| r.0).collect(),
        acceptance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A correlated Gaussian: the draws' mean and covariance are the
    /// target's to their Monte Carlo error, the same at any thread count.
    #[test]
    fn adaptive_metropolis_samples_a_gaussian() {
        let (m, sd, rho) = ([1.0, -2.0], [0.5, 0.01], 0.8);
        let f = move |x: &[f64]| {
            let (a, b) = ((x[0] - m[0]) / sd[0], (x[1] - m[1]) / sd[1]);
            -(a * a - 2.0 * rho * a * b + b * b) / (2.0 * (1.0 - rho * rho))
        };
        let s = Schedule {
            chains: 4,
            warmup: 2000,
            draws: 4000,
            seed: 9,
            prior_weight: 0,
        };
        let mode = maximise(&f, &[0.0, 0.0], &[1.0, 1.0], 2000);
        assert!(
            (mode[0] - 1.0).abs() < 1e-4 && (mode[1] + 2.0).abs() < 1e-5,
            "{mode:?}"
        );
        let chains = sample(&f, &mode, &diagonal(&[1.0, 1.0]), &s);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(
            one.install(|| sample(&f, &mode, &diagonal(&[1.0, 1.0]), &s)),
            chains
        );
        let n = 16000.0;
        for j in 0..2 {
            let v: Vec<f64> = chains.all().map(|x| x[j]).collect();
            let mean = v.iter().sum::<f64>() / n;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
            let ess = super::super::diagnostics::bulk_ess(&chains.coordinate(j));
            assert!(ess > 400.0, "ess {ess}");
            assert!(
                (mean - m[j]).abs() < 4.0 * sd[j] / ess.sqrt(),
                "{j}: mean {mean}"
            );
            assert!(
                (var.sqrt() / sd[j] - 1.0).abs() < 0.1,
                "{j}: sd {}",
                var.sqrt()
            );
        }
        assert!(
            (0.15..0.45).contains(&chains.acceptance),
            "{}",
            chains.acceptance
        );
    }
}
