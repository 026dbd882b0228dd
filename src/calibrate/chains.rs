//! One pass's sampling (docs/calibration.md, "The sampler"): the
//! sampler's coordinates (logarithms of the parameters), the Laplace
//! approximation the proposal starts from, the chains, and their moments
//! with the test of whether a pass has settled.

use super::posterior::LogPosterior;
use super::{diagnostics, result, sampler};
use nalgebra::{DMatrix, DVector};

/// Chains of the sampler.
pub const CHAINS: usize = 4;
/// Warm-up iterations of a chain at most (the proposal has adapted long
/// before on the posteriors of rides).
pub const WARMUP: usize = 2000;
/// The posterior has settled when no mean moved by more than this many
/// posterior SDs from the pass before (beyond the passes' Monte Carlo
/// errors).
pub const SETTLED: f64 = 0.2;
/// A pass's posterior means, SDs and the means' Monte Carlo errors.
pub(super) struct Moments {
    pub(super) mean: Vec<f64>,
    pub(super) sd: Vec<f64>,
    pub(super) error: Vec<f64>,
}

impl Moments {
    pub(super) fn of(chains: &sampler::Chains) -> Self {
        let (mean, sd) = result::moments(chains);
        let error = sd
            .iter()
            .enumerate()
            .map(|(j, s)| s / diagnostics::bulk_ess(&chains.coordinate(j)).max(1.0).sqrt())
            .collect();
        Self { mean, sd, error }
    }

    /// Whether the pass's expansion was centred where its posterior is:
    /// no mean moved from the pass before's (the expansion's centre) by
    /// more than [`SETTLED`] of this pass's SDs beyond three of its own
    /// Monte Carlo errors (a move the chains cannot resolve is no reason to
    /// solve again; the short pass before's errors do not count).
    pub(super) fn settled_since(&self, previous: Option<&Moments>) -> bool {
        previous.is_some_and(|p| {
            (0..self.mean.len()).all(|j| {
                let moved = (self.mean[j] - p.mean[j]).abs();
                moved <= SETTLED * self.sd[j] + 3.0 * self.error[j]
            })
        })
    }
}

/// The sampler's coordinates: the logarithm of each (positive) physical
/// parameter, the lag as it is. The ride pins ratios of the parameters
/// (frequencies are √(k/m), damping ratios c/√(km)), so the posterior's
/// ridges are straight lines in logarithms where they curve in the
/// parameters themselves; a random walk follows a straight ridge at any
/// narrowness once its proposal has the ridge's covariance.
#[derive(Debug, Clone, Copy)]
struct LogCoordinates {
    parameters: usize,
}

impl LogCoordinates {
    fn to_sampler(self, x: &[f64]) -> Vec<f64> {
        self.map_parameters(x, f64::ln)
    }

    fn to_physical(self, u: &[f64]) -> Vec<f64> {
        self.map_parameters(u, f64::exp)
    }

    /// `f` applied to the parameters, the rest (the lag, σ) as they are.
    fn map_parameters(self, x: &[f64], f: fn(f64) -> f64) -> Vec<f64> {
        let d = self.parameters;
        x.iter()
            .enumerate()
            .map(|(i, &v)| if i < d { f(v) } else { v })
            .collect()
    }

    /// The density over the sampler's coordinates: the posterior's times
    /// the Jacobian `Π θ_i`.
    fn log_density(self, lp: &LogPosterior, u: &[f64]) -> f64 {
        let jacobian: f64 = u[..self.parameters].iter().sum();
        lp.log_density(&self.to_physical(u)) + jacobian
    }

    fn chains_to_sampler(self, chains: &sampler::Chains) -> sampler::Chains {
        sampler::Chains {
            draws: chains
                .draws
                .iter()
                .map(|c| c.iter().map(|x| self.to_sampler(x)).collect())
                .collect(),
            acceptance: chains.acceptance,
        }
    }
}

/// The Laplace approximation's covariance at `x` in the sampler's
/// coordinates (`∂/∂ln θ = θ ∂/∂θ`), if the Gauss–Newton matrix factors.
fn laplace_covariance(lp: &LogPosterior, x: &[f64]) -> Option<DMatrix<f64>> {
    let d = lp.priors.len();
    let scale = DVector::from_iterator(
        x.len(),
        x.iter()
            .enumerate()
            .map(|(i, &v)| if i < d { v } else { 1.0 }),
    );
    let h = lp.gauss_newton(x);
    let hu = DMatrix::from_fn(h.nrows(), h.ncols(), |i, j| h[(i, j)] * scale[i] * scale[j]);
    let cov = hu.cholesky()?.inverse();
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

/// The covariance of a pass's draws in the sampler's coordinates, the next
/// pass's starting proposal.
pub(super) fn sampler_covariance(chains: &sampler::Chains, parameters: usize) -> DMatrix<f64> {
    result::covariance(&LogCoordinates { parameters }.chains_to_sampler(chains))
}

/// One pass's chains (in physical units): from the mode Nelder–Mead finds
/// near `start`, sampled in [`LogCoordinates`]; `informed` is the pass
/// before's covariance in those coordinates.
pub(super) fn sample_pass(
    lp: &LogPosterior,
    (start, scale, informed): (&[f64], &[f64], Option<&DMatrix<f64>>),
    (draws, seed): (usize, u64),
) -> sampler::Chains {
    let coordinates = LogCoordinates {
        parameters: lp.priors.len(),
    };
    let density = |u: &[f64]| coordinates.log_density(lp, u);
    let (start, scale): (Vec<f64>, Vec<f64>) = (
        coordinates.to_sampler(start),
        scale
            .iter()
            .zip(start)
            .enumerate()
            .map(|(i, (s, x))| if i < lp.priors.len() { s / x.abs() } else { *s })
            .collect(),
    );
    let mode = sampler::maximise(&density, &start, &scale, 600 * lp.dims());
    // the Laplace approximation at the mode, else the pass before's draws
    let informed = laplace_covariance(lp, &coordinates.to_physical(&mode)).or(informed.cloned());
    let warmup = WARMUP.min(draws);
    let schedule = sampler::Schedule {
        chains: CHAINS,
        warmup,
        draws,
        seed,
        prior_weight: if informed.is_some() { warmup } else { 0 },
    };
    let proposal = informed.unwrap_or_else(|| {
        let step: Vec<f64> = scale.iter().map(|s| s / 10.0).collect();
        sampler::diagonal(&step)
    });
    let chains = sampler::sample(&density, &mode, &proposal, &schedule);
    sampler::Chains {
        draws: chains
            .draws
            .iter()
            .map(|c| c.iter().map(|u| coordinates.to_physical(u)).collect())
            .collect(),
        acceptance: chains.acceptance,
    }
}
