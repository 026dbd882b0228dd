//! The log posterior of the random parameters (and the meter's lag) given
//! a measured lateral acceleration, on the expansion's surrogate
//! `a(t, ξ) = Σ_α a_α(t) ψ_α(ξ)` (docs/calibration.md): Gaussian meter
//! noise of unknown σ under Jeffreys' prior (marginalised: −N/2·ln S) or of
//! a given σ, the scenario's distributions as the prior, a flat prior on
//! the lag. Value and exact gradient, for any sampler.

use crate::stochastic::StochasticResult;
use crate::stochastic::basis::{Basis, Family, RandomVariable};
use crate::stochastic::solve::PceResponse;

/// The expansion of the acceleration as a function of the physical
/// parameters: every sampled term's coefficient trace.
#[derive(Debug, Clone)]
pub struct TraceSurrogate {
    basis: Basis,
    /// The expansion's variables (its centre and scale of each parameter).
    pub variables: Vec<RandomVariable>,
    kept: Vec<usize>,
    /// steps × K column-major: column k is term k's coefficient trace, so
    /// a trace over a run of steps is one strided product with ψ.
    coefficients: Vec<f64>,
    steps: usize,
    pub dt: f64,
}

impl TraceSurrogate {
    pub fn of(result: &StochasticResult, dt: f64) -> Self {
        Self::new(&result.basis, &result.variables, &result.pce, dt)
    }

    /// The surrogate of an expansion `pce` in `basis` over `variables`.
    pub fn new(basis: &Basis, variables: &[RandomVariable], pce: &PceResponse, dt: f64) -> Self {
        let (kept, traces) = pce.sampled();
        let (terms, steps) = (kept.len(), pce.steps());
        // the expansion holds them step by step (row-major)
        let mut coefficients = vec![0.0; terms * steps];
        for (n, row) in traces.chunks_exact(terms.max(1)).enumerate() {
            for (k, &c) in row.iter().enumerate() {
                coefficients[k * steps + n] = c;
            }
        }
        Self {
            basis: basis.clone(),
            variables: variables.to_vec(),
            kept: kept.to_vec(),
            coefficients,
            steps,
            dt,
        }
    }

    /// The surrogate of its terms of total degree ≤ `order` only (the
    /// orthonormal expansion's projection onto them).
    pub fn within_total_degree(mut self, order: usize) -> Self {
        let keep: Vec<bool> = self
            .kept
            .iter()
            .map(|&a| self.basis.indices[a].iter().sum::<usize>() <= order)
            .collect();
        let steps = self.steps.max(1);
        self.coefficients = std::mem::take(&mut self.coefficients)
            .chunks_exact(steps)
            .zip(&keep)
            .filter(|(_, kept)| **kept)
            .flat_map(|(column, _)| column.to_vec())
            .collect();
        self.kept = self
            .kept
            .iter()
            .zip(&keep)
            .filter(|(_, kept)| **kept)
            .map(|(&a, _)| a)
            .collect();
        self
    }

    /// Terms it sums.
    pub fn terms(&self) -> usize {
        self.kept.len()
    }

    pub fn steps(&self) -> usize {
        self.steps
    }

    /// `Σ_k c_{n,k} v_k` for each step n in `first..=last`.
    fn rows_times(&self, v: &[f64], (first, last): (usize, usize)) -> Vec<f64> {
        let mut out = vec![0.0; last + 1 - first];
        if !v.is_empty() {
            let block = &self.coefficients[first..];
            super::kernels::gemv_strided(&mut out, block, self.steps, v);
        }
        out
    }

    /// The expansion's standard variables at physical values `theta`.
    pub fn xi(&self, theta: &[f64]) -> Vec<f64> {
        self.variables
            .iter()
            .zip(theta)
            .map(|(v, &p)| (p - v.mean) / v.scale + v.family.mean())
            .collect()
    }

    /// ψ of the kept terms at ξ, and (with `gradient`) ∂ψ/∂ξ_i for each i.
    fn psi(&self, xi: &[f64], gradient: bool) -> (Vec<f64>, Vec<Vec<f64>>) {
        let order = self.basis.order;
        let tables: Vec<Vec<f64>> = self
            .basis
            .families
            .iter()
            .zip(xi)
            .map(|(f, &x)| f.orthonormal(order, x))
            .collect();
        let value = |alpha: &[usize], skip: Option<(usize, &[f64])>| -> f64 {
            alpha
                .iter()
                .enumerate()
                .map(|(i, &a)| match skip {
                    Some((j, d)) if j == i => d[a],
                    _ => tables[i][a],
                })
                .product()
        };
        let psi = self
            .kept
            .iter()
            .map(|&k| value(&self.basis.indices[k], None))
            .collect();
        let mut grads = Vec::new();
        if gradient {
            for (i, (f, &x)) in self.basis.families.iter().zip(xi).enumerate() {
                let d = f.orthonormal_derivative(order, x);
                grads.push(
                    self.kept
                        .iter()
                        .map(|&k| value(&self.basis.indices[k], Some((i, &d))))
                        .collect(),
                );
            }
        }
        (psi, grads)
    }

    /// The acceleration at physical values `theta` over steps `first..=last`.
    pub fn trace(&self, theta: &[f64], steps: (usize, usize)) -> Vec<f64> {
        let (psi, _) = self.psi(&self.xi(theta), false);
        self.rows_times(&psi, steps)
    }

    /// The trace and its derivative along each physical parameter.
    fn trace_and_gradient(
        &self,
        theta: &[f64],
        steps: (usize, usize),
    ) -> (Vec<f64>, Vec<Vec<f64>>) {
        let (psi, grads) = self.psi(&self.xi(theta), true);
        let trace = self.rows_times(&psi, steps);
        let d = grads
            .iter()
            .zip(&self.variables)
            .map(|(g, v)| {
                let g: Vec<f64> = g.iter().map(|x| x / v.scale).collect();
                self.rows_times(&g, steps)
            })
            .collect();
        (trace, d)
    }
}

/// The log prior density of a parameter under its scenario distribution
/// (up to a constant), −∞ outside its support.
pub(crate) fn log_prior(v: &RandomVariable, value: f64) -> f64 {
    let xi = (value - v.mean) / v.scale + v.family.mean();
    match v.family {
        Family::Hermite => -0.5 * xi * xi,
        Family::Legendre if xi.abs() <= 1.0 => 0.0,
        Family::Laguerre if xi >= 0.0 => -xi,
        _ => f64::NEG_INFINITY,
    }
}

/// The surrogate's trust region in its expansion's SDs.
pub(crate) const TRUST: f64 = 8.0;

/// The measured samples a calibration fits: times on the meter's clock and
/// the lateral acceleration (m/s²).
#[derive(Debug, Clone, PartialEq)]
pub struct Data {
    pub t: Vec<f64>,
    pub y: Vec<f64>,
}

/// The log posterior over `x = [θ_1 … θ_d, τ]` (physical units, τ in s).
#[derive(Debug, Clone, Copy)]
pub struct LogPosterior<'a> {
    pub surrogate: &'a TraceSurrogate,
    /// The prior of each θ_i (the scenario's random variables, in the
    /// surrogate's order).
    pub priors: &'a [RandomVariable],
    pub data: &'a Data,
    /// σ of the meter noise (m/s²) if known; marginalised otherwise.
    pub noise: Option<f64>,
    /// The flat prior's support of τ (s).
    pub lag_range: [f64; 2],
}

impl<'a> LogPosterior<'a> {
    pub fn new(
        surrogate: &'a TraceSurrogate,
        priors: &'a [RandomVariable],
        data: &'a Data,
        noise: Option<f64>,
        lag_range: [f64; 2],
    ) -> Self {
        Self {
            surrogate,
            priors,
            data,
            noise,
            lag_range,
        }
    }

    pub(crate) fn dims(&self) -> usize {
        self.priors.len() + 1
    }

    /// Run steps the model is read at for every τ in the lag range.
    fn steps(&self) -> (usize, usize) {
        let dt = self.surrogate.dt;
        let t0 = self.data.t[0] - self.lag_range[1];
        let t1 = self.data.t[self.data.t.len() - 1] - self.lag_range[0];
        let first = ((t0 / dt).floor().max(0.0)) as usize;
        let last = ((t1 / dt).ceil() as usize + 1).min(self.surrogate.steps() - 1);
        (first, last)
    }

    /// The model at every data time, with ∂/∂τ, from a trace over `steps`.
    fn at_data<'t>(
        &'t self,
        trace: &'t [f64],
        first: usize,
        tau: f64,
    ) -> impl Iterator<Item = (f64, f64, usize, f64)> + 't {
        let dt = self.surrogate.dt;
        let n_max = trace.len() - 2;
        self.data.t.iter().map(move |&t| {
            let u = (t - tau) / dt - first as f64;
            // `as` truncates, which is the floor for u ≥ 0 (and NaN → 0),
            // without the baseline target's call to libm's floor.
            let n = if u > 0.0 { u as usize } else { 0 }.min(n_max);
            let f = (u - n as f64).clamp(0.0, 1.0);
            let value = (1.0 - f) * trace[n] + f * trace[n + 1];
            let slope = (trace[n + 1] - trace[n]) / dt;
            (value, -slope, n, f)
        })
    }

    /// Residuals y − a(t − τ, θ) at the data times.
    pub(crate) fn residuals(&self, x: &[f64]) -> Vec<f64> {
        let (theta, tau) = x.split_at(self.priors.len());
        let steps = self.steps();
        let trace = self.surrogate.trace(theta, steps);
        self.at_data(&trace, steps.0, tau[0])
            .zip(&self.data.y)
            .map(|((m, ..), &y)| y - m)
            .collect()
    }

    /// The log prior, −∞ outside its support or outside the surrogate's
    /// trust region: [`TRUST`] of its expansion's SDs around its centre,
    /// beyond which the polynomial is an extrapolation, not the model (a
    /// posterior pressed against that edge is re-centred by the next pass).
    fn log_prior(&self, x: &[f64]) -> f64 {
        let (theta, tau) = x.split_at(self.priors.len());
        if !(self.lag_range[0]..=self.lag_range[1]).contains(&tau[0]) {
            return f64::NEG_INFINITY;
        }
        let trusted = self
            .surrogate
            .variables
            .iter()
            .zip(theta)
            .all(|(v, &p)| (p - v.mean).abs() <= TRUST * v.sd);
        if !trusted {
            return f64::NEG_INFINITY;
        }
        self.priors
            .iter()
            .zip(theta)
            .map(|(v, &p)| log_prior(v, p))
            .sum()
    }

    fn log_likelihood_of(&self, s: f64) -> f64 {
        let n = self.data.y.len() as f64;
        match self.noise {
            Some(sigma) => -0.5 * s / (sigma * sigma),
            None => -0.5 * n * s.max(f64::MIN_POSITIVE).ln(),
        }
    }

    /// The log likelihood (up to the constant of log p) of an
    /// acceleration trace whose first value is run step `first`, at lag
    /// `tau`: a deterministic run's (`first` 0) or the surrogate's.
    pub(crate) fn log_likelihood_of_trace(&self, trace: &[f64], first: usize, tau: f64) -> f64 {
        let scale = 1.0 / self.surrogate.dt;
        let shift = tau * scale + first as f64;
        let s =
            super::kernels::interpolated_squares(trace, &self.data.t, &self.data.y, scale, shift);
        self.log_likelihood_of(s)
    }

    /// The surrogate's log likelihood at `x` (its log density less the
    /// prior).
    pub(crate) fn surrogate_log_likelihood(&self, x: &[f64]) -> f64 {
        let (theta, tau) = x.split_at(self.priors.len());
        let steps = self.steps();
        let trace = self.surrogate.trace(theta, steps);
        self.log_likelihood_of_trace(&trace, steps.0, tau[0])
    }

    /// log p(x | data) up to a constant.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        let prior = self.log_prior(x);
        if !prior.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return f64::NEG_INFINITY;
        }
        prior + self.surrogate_log_likelihood(x)
    }

    /// The Gauss–Newton approximation of −∇² log p at x (the residuals'
    /// Jacobian squared over the noise variance, plus the prior's
    /// curvature): the covariance of a Laplace approximation when
    /// inverted, which a sampler's proposal can start from.
    pub(crate) fn gauss_newton(&self, x: &[f64]) -> nalgebra::DMatrix<f64> {
        let d = self.priors.len();
        let (theta, tau) = x.split_at(d);
        let steps = self.steps();
        let (trace, dtrace) = self.surrogate.trace_and_gradient(theta, steps);
        let mut jtj = nalgebra::DMatrix::<f64>::zeros(d + 1, d + 1);
        let mut s = 0.0;
        let mut row = vec![0.0; d + 1];
        for ((m, dm_dtau, n, f), &y) in self.at_data(&trace, steps.0, tau[0]).zip(&self.data.y) {
            s += (y - m) * (y - m);
            for (r, g) in row.iter_mut().zip(&dtrace) {
                *r = (1.0 - f) * g[n] + f * g[n + 1];
            }
            row[d] = dm_dtau;
            for i in 0..=d {
                for j in 0..=d {
                    jtj[(i, j)] += row[i] * row[j];
                }
            }
        }
        let nobs = self.data.y.len() as f64;
        // −∂²/∂m² of −S/(2σ²), or of −N/2·ln S at its stationary S
        let weight = match self.noise {
            Some(sigma) => 1.0 / (sigma * sigma),
            None => nobs / s.max(f64::MIN_POSITIVE),
        };
        let mut h = jtj * weight;
        for (i, v) in self.priors.iter().enumerate() {
            // a flat or exponential prior has no curvature; its spread
            // stands in so that an unidentified direction stays bounded
            let spread = match v.family {
                Family::Hermite => v.scale,
                Family::Legendre | Family::Laguerre => v.sd,
            };
            h[(i, i)] += 1.0 / (spread * spread);
        }
        h
    }

    /// The log density and its exact gradient along x.
    pub fn gradient(&self, x: &[f64]) -> (f64, Vec<f64>) {
        let d = self.priors.len();
        let (theta, tau) = x.split_at(d);
        let steps = self.steps();
        let (trace, dtrace) = self.surrogate.trace_and_gradient(theta, steps);
        let mut s = 0.0;
        let mut ds = vec![0.0; d + 1];
        for ((m, dm_dtau, n, f), &y) in self.at_data(&trace, steps.0, tau[0]).zip(&self.data.y) {
            let r = y - m;
            s += r * r;
            for (i, g) in dtrace.iter().enumerate() {
                ds[i] -= 2.0 * r * ((1.0 - f) * g[n] + f * g[n + 1]);
            }
            ds[d] -= 2.0 * r * dm_dtau;
        }
        let nobs = self.data.y.len() as f64;
        let dl_ds = match self.noise {
            Some(sigma) => -0.5 / (sigma * sigma),
            None => -0.5 * nobs / s.max(f64::MIN_POSITIVE),
        };
        let mut grad: Vec<f64> = ds.iter().map(|v| dl_ds * v).collect();
        for (i, (v, &p)) in self.priors.iter().zip(theta).enumerate() {
            let xi = (p - v.mean) / v.scale + v.family.mean();
            grad[i] += match v.family {
                Family::Hermite => -xi / v.scale,
                Family::Legendre => 0.0,
                Family::Laguerre => -1.0 / v.scale,
            };
        }
        (self.log_prior(x) + self.log_likelihood_of(s), grad)
    }
}
