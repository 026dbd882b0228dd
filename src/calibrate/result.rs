//! What a calibration reports (the report's `calibration`, docs/model §16
//! fields): per parameter its prior and posterior in its unit, σ, the lag,
//! the sampler's diagnostics, the posterior predictive ride figures, the
//! surrogate check, the residuals' lag-1 autocorrelation, the warnings and
//! every pass of the refinement.

use super::diagnostics;
use super::pass_expansion::PassExpansion;
use super::posterior::{LogPosterior, TraceSurrogate};
use super::sampler::Chains;
use crate::config::{MILLI_G, Parameter};
use crate::model::Model;
use crate::model::rail::RailProfile;
use crate::stochastic::basis::RandomVariable;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Evenly spaced posterior draws the likelihood is checked at (besides
/// the two farthest from the mean).
pub(crate) const LIKELIHOOD_CHECKS: usize = 8;

/// Draws used for the predictive figures, σ and the band (thinned evenly).
pub(crate) const PREDICTIVE_DRAWS: usize = 1000;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub mean: f64,
    pub sd: f64,
    pub q05: f64,
    pub q50: f64,
    pub q95: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterPosterior {
    pub name: String,
    pub unit: String,
    pub prior: MeanSd,
    pub posterior: Quantiles,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    pub sampler: String,
    pub chains: usize,
    /// Draws kept, all chains.
    pub draws: usize,
    pub acceptance: f64,
    pub rhat: BTreeMap<String, f64>,
    pub ess: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Predictive {
    /// Rated max pk-pk (m/s²).
    pub max_pkpk: Quantiles,
    pub exceedance: crate::stochastic::ride::Exceedance,
}

/// One pass of the refinement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pass {
    pub pass: usize,
    /// The expansion's centre and SD of each parameter.
    pub expansion_mean: Vec<f64>,
    pub expansion_sd: Vec<f64>,
    /// Deterministic runs the expansion was projected from (0: the run's
    /// own Galerkin expansion).
    pub expansion_runs: usize,
    /// Posterior mean and SD of each parameter and (last) the lag.
    pub posterior_mean: Vec<f64>,
    pub posterior_sd: Vec<f64>,
    /// The surrogate against one deterministic run at the posterior mean.
    pub surrogate_rms_mg: f64,
    pub surrogate_relative_rms: f64,
    pub noise_mg: f64,
    /// Spread of the model's less the surrogate's log likelihood over
    /// posterior draws (nats).
    pub log_weight_spread: f64,
}

/// The report's `calibration`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub parameters: Vec<ParameterPosterior>,
    pub sigma_mg: Quantiles,
    pub lag_s: Quantiles,
    pub diagnostics: Diagnostics,
    pub predictive: Predictive,
    pub surrogate_check: SurrogateCheck,
    pub lag1_autocorrelation: f64,
    pub samples_fitted: usize,
    pub passes: Vec<Pass>,
    pub warnings: Vec<CalibrationWarning>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurrogateCheck {
    pub relative_rms: f64,
    pub rms_mg: f64,
}

/// A calibration with what its plots and `--write-scenario` need.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub calibration: Calibration,
    /// Thinned posterior draws `[θ…, τ]`.
    pub draws: Vec<Vec<f64>>,
    pub priors: Vec<RandomVariable>,
    /// Run time of the window's steps and the posterior predictive P5,
    /// mean, P95 of the acceleration there (m/s²).
    pub band: [Vec<f64>; 4],
    /// The record at the posterior mean lag, at the band's times.
    pub measured: Vec<Option<f64>>,
    /// The scenario re-centred on the posterior (means and SDs, normal;
    /// set by `calibrate`).
    pub scenario: crate::config::Scenario,
}

pub(super) fn moments(chains: &Chains) -> (Vec<f64>, Vec<f64>) {
    let d = chains.draws[0][0].len();
    let n = chains.all().count() as f64;
    let mean: Vec<f64> = (0..d)
        .map(|j| chains.all().map(|x| x[j]).sum::<f64>() / n)
        .collect();
    let sd = (0..d)
        .map(|j| (chains.all().map(|x| (x[j] - mean[j]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
        .collect();
    (mean, sd)
}

/// The draws' covariance matrix over every coordinate.
pub(super) fn covariance(chains: &Chains) -> nalgebra::DMatrix<f64> {
    let (mean, _) = moments(chains);
    let d = mean.len();
    let n = chains.all().count() as f64;
    let mut cov = nalgebra::DMatrix::zeros(d, d);
    for x in chains.all() {
        for i in 0..d {
            for j in 0..d {
                cov[(i, j)] += (x[i] - mean[i]) * (x[j] - mean[j]);
            }
        }
    }
    cov / (n - 1.0).max(1.0)
}

fn quantiles(mut v: Vec<f64>) -> Quantiles {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[crate::signal::nearest_rank(v.len(), q)];
    Quantiles {
        mean,
        sd,
        q05: at(0.05),
        q50: at(0.50),
        q95: at(0.95),
    }
}

/// Unit of a parameter's values.
pub fn unit(p: Parameter) -> &'static str {
    match p {
        Parameter::Mass => "kg",
        Parameter::Inertia => "kg·m²",
        Parameter::Stiffness | Parameter::ShoeSpring => "N/m",
        Parameter::Damping => "N·s/m",
        Parameter::UpperArm | Parameter::LowerArm => "m",
        Parameter::ShoeModulus => "Pa",
    }
}

/// What `finish` needs of the last pass.
pub(super) struct Finish<'a> {
    pub model: &'a Model,
    pub rail: Option<&'a RailProfile>,
    pub priors: &'a [RandomVariable],
    pub parameters: &'a [Parameter],
    pub expansion: &'a PassExpansion,
    pub posterior: &'a LogPosterior<'a>,
    pub chains: &'a Chains,
    pub passes: Vec<Pass>,
    pub converged: bool,
}

/// Thinned draws, evenly over all chains.
fn thinned(chains: &Chains) -> Vec<Vec<f64>> {
    let all: Vec<&Vec<f64>> = chains.all().collect();
    let every = (all.len() / PREDICTIVE_DRAWS).max(1);
    all.into_iter().step_by(every).cloned().collect()
}

pub(super) fn finish(f: Finish) -> Outcome {
    let d = f.parameters.len();
    let names: Vec<String> = f
        .parameters
        .iter()
        .map(|p| p.name().to_string())
        .chain(["lag".to_string()])
        .collect();
    let mut rhat = BTreeMap::new();
    let mut ess = BTreeMap::new();
    for (j, name) in names.iter().enumerate() {
        let c = f.chains.coordinate(j);
        rhat.insert(name.clone(), diagnostics::split_rhat(&c));
        ess.insert(name.clone(), diagnostics::bulk_ess(&c));
    }
    let coordinate = |j: usize| f.chains.all().map(|x| x[j]).collect::<Vec<f64>>();
    let parameters: Vec<ParameterPosterior> = f
        .parameters
        .iter()
        .zip(f.priors)
        .enumerate()
        .map(|(j, (p, v))| ParameterPosterior {
            name: p.name().to_string(),
            unit: unit(*p).to_string(),
            prior: MeanSd {
                mean: v.mean,
                sd: v.sd,
            },
            posterior: quantiles(coordinate(j)),
        })
        .collect();
    let lag = quantiles(coordinate(d));
    let draws = thinned(f.chains);
    let sigma = sigma_draws(f.posterior, &draws, f.model.scenario.calibration.seed);
    let (mean, _) = moments(f.chains);
    let residuals = f.posterior.residuals(&mean);
    let lag1 = lag1_autocorrelation(&residuals);
    let surrogate = f.posterior.surrogate;
    let last = f.passes.last().expect("one pass at least");
    let check = SurrogateCheck {
        relative_rms: last.surrogate_relative_rms,
        rms_mg: last.surrogate_rms_mg,
    };
    let predictive = predictive(f.expansion, surrogate, &draws, d);
    let warnings = warnings(&f, &parameters, &rhat, &ess, &check, lag1);
    let band = band(f.model, surrogate, &draws, d);
    let measured = Vec::new();
    let _ = f.rail;
    Outcome {
        calibration: Calibration {
            parameters,
            sigma_mg: sigma,
            lag_s: lag,
            diagnostics: Diagnostics {
                sampler: "adaptive Metropolis (Haario et al. 2001; global scale adapted to 0.234, \
                          Andrieu & Thoms 2008), independent chains from a Nelder–Mead mode"
                    .into(),
                chains: f.chains.draws.len(),
                draws: f.chains.all().count(),
                acceptance: f.chains.acceptance,
                rhat,
                ess,
            },
            predictive,
            surrogate_check: check,
            lag1_autocorrelation: lag1,
            samples_fitted: f.posterior.data.y.len(),
            passes: f.passes.clone(),
            warnings,
        },
        draws,
        priors: f.priors.to_vec(),
        band,
        measured,
        scenario: f.model.scenario.scenario().clone(),
    }
}

/// σ (mg) of each draw: known, or drawn from its conditional
/// inverse-gamma given the draw's residuals (σ² = S / χ²_N).
fn sigma_draws(lp: &LogPosterior, draws: &[Vec<f64>], seed: u64) -> Quantiles {
    let n = lp.data.y.len() as f64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x51);
    let chi = rand_distr::ChiSquared::new(n).expect("n > 0");
    let v: Vec<f64> = draws
        .iter()
        .map(|x| match lp.noise {
            Some(s) => s / MILLI_G,
            None => {
                let s: f64 = lp.residuals(x).iter().map(|r| r * r).sum();
                let c: f64 = rand_distr::Distribution::sample(&chi, &mut rng);
                (s / c).sqrt() / MILLI_G
            }
        })
        .collect();
    quantiles(v)
}

/// Lag-1 autocorrelation of a series.
pub fn lag1_autocorrelation(r: &[f64]) -> f64 {
    let m = r.iter().sum::<f64>() / r.len() as f64;
    let num: f64 = r.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
    let den: f64 = r.iter().map(|x| (x - m) * (x - m)).sum();
    if den > 0.0 { num / den } else { 0.0 }
}

/// The rated max pk-pk and P(exceed) with the parameters drawn from the
/// posterior, through the last expansion.
fn predictive(
    expansion: &PassExpansion,
    surrogate: &TraceSurrogate,
    draws: &[Vec<f64>],
    d: usize,
) -> Predictive {
    use crate::stochastic::ride::{RideContext, RideQuality, RideSource};
    use crate::stochastic::surrogate::Surrogate;
    let ctx = RideContext::of(&expansion.model.scenario);
    let sampler = Surrogate::new(&ctx, &expansion.basis, &expansion.variables, &expansion.pce);
    let points: Vec<Vec<f64>> = draws.iter().map(|x| surrogate.xi(&x[..d])).collect();
    let figures = sampler.figures(&points);
    let summary = ctx.summarise(RideSource::Surrogate, &figures);
    let rated: Vec<f64> = figures
        .iter()
        .map(|f| f.map_or(0.0, |f| RideQuality::rated(ctx.weighting, &f)))
        .collect();
    Predictive {
        max_pkpk: quantiles(rated),
        exceedance: summary.exceedance,
    }
}

/// The posterior predictive P5, mean and P95 of the acceleration at the
/// window's steps (through the surrogate, 200 draws).
fn band(model: &Model, surrogate: &TraceSurrogate, draws: &[Vec<f64>], d: usize) -> [Vec<f64>; 4] {
    let ctx = crate::stochastic::ride::RideContext::of(&model.scenario);
    let every = (draws.len() / 200).max(1);
    let traces: Vec<Vec<f64>> = draws
        .iter()
        .step_by(every)
        .map(|x| surrogate.trace(&x[..d], (ctx.first, ctx.last)))
        .collect();
    let width = ctx.last - ctx.first + 1;
    let mut p5 = Vec::with_capacity(width);
    let mut mean = Vec::with_capacity(width);
    let mut p95 = Vec::with_capacity(width);
    for k in 0..width {
        let mut v: Vec<f64> = traces.iter().map(|t| t[k]).collect();
        mean.push(v.iter().sum::<f64>() / v.len() as f64);
        v.sort_by(f64::total_cmp);
        p5.push(v[crate::signal::nearest_rank(v.len(), 0.05)]);
        p95.push(v[crate::signal::nearest_rank(v.len(), 0.95)]);
    }
    let t = model.excitation.t[ctx.first..=ctx.last].to_vec();
    [t, p5, mean, p95]
}

/// A chain statistic that missed its bound.
#[derive(Debug, Clone, PartialEq)]
pub struct Unconverged {
    pub name: String,
    pub rhat: f64,
    pub ess: f64,
}

/// Every warning of docs/calibration.md.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationWarning {
    /// R̂ above 1.01 or bulk ESS below 400 for these parameters.
    NotConverged(Vec<Unconverged>),
    /// A posterior mean more than 3 prior SDs from the prior mean.
    Extrapolated { name: String, prior_sds: f64 },
    /// The surrogate is more than 2 % (RMS) off a deterministic run at the
    /// posterior mean.
    SurrogateOff { relative_rms: f64 },
    /// The refinement stopped after `passes` passes without settling.
    Unsettled { passes: usize },
    /// The residuals are correlated: `stride` would thin them enough.
    CorrelatedResiduals { lag1: f64, stride: usize },
}

impl std::fmt::Display for CalibrationWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CalibrationWarning::NotConverged(poor) => {
                let poor: Vec<String> = poor
                    .iter()
                    .map(|u| format!("{} (R̂ {:.3}, ESS {:.0})", u.name, u.rhat, u.ess))
                    .collect();
                write!(
                    f,
                    "the chains have not converged for {}: R̂ must be ≤ 1.01 and the bulk ESS ≥ \
                     400; raise calibration.draws",
                    poor.join(", ")
                )
            }
            CalibrationWarning::Extrapolated { name, prior_sds } => write!(
                f,
                "{name}'s posterior mean lies {prior_sds:.1} prior SDs from its prior mean: the prior \
                 is extrapolated; write the re-centred scenario (--write-scenario) and calibrate \
                 again with it"
            ),
            CalibrationWarning::SurrogateOff { relative_rms } => write!(
                f,
                "the surrogate is {:.1} % (RMS) off a deterministic run at the posterior mean",
                100.0 * relative_rms
            ),
            CalibrationWarning::Unsettled { passes } => write!(
                f,
                "the refinement stopped after {passes} passes without the surrogate's error at the \
                 posterior mean below a fifth of the noise, its log likelihood within 1 nat of the \
                 model's across the posterior and the posterior settled (a parameter the ride does \
                 not inform, or a ridge of parameters it cannot tell apart, e.g. m, J and every \
                 stiffness and damping scaled together, needs more of the expansion than its prior \
                 range allows: fix one of them, e.g. random.m.cv=0)"
            ),
            CalibrationWarning::CorrelatedResiduals { lag1, stride } => write!(
                f,
                "the residuals' lag-1 autocorrelation is {lag1:.2}: the samples are not independent \
                 and the intervals are too narrow; set calibration.stride to {stride} or more"
            ),
        }
    }
}

crate::text::serialize_as_text!(CalibrationWarning);

/// Every warning of docs/calibration.md that the calibration gives.
fn warnings(
    f: &Finish,
    parameters: &[ParameterPosterior],
    rhat: &BTreeMap<String, f64>,
    ess: &BTreeMap<String, f64>,
    check: &SurrogateCheck,
    lag1: f64,
) -> Vec<CalibrationWarning> {
    let mut out = Vec::new();
    let poor: Vec<Unconverged> = rhat
        .iter()
        .filter(|(name, r)| **r > 1.01 || ess[*name] < 400.0)
        .map(|(name, r)| Unconverged {
            name: name.clone(),
            rhat: *r,
            ess: ess[name],
        })
        .collect();
    if !poor.is_empty() {
        out.push(CalibrationWarning::NotConverged(poor));
    }
    for p in parameters {
        let z = (p.posterior.mean - p.prior.mean) / p.prior.sd;
        if z.abs() > 3.0 {
            out.push(CalibrationWarning::Extrapolated {
                name: p.name.clone(),
                prior_sds: z.abs(),
            });
        }
    }
    if check.relative_rms > 0.02 {
        out.push(CalibrationWarning::SurrogateOff {
            relative_rms: check.relative_rms,
        });
    }
    if !f.converged {
        out.push(CalibrationWarning::Unsettled {
            passes: f.passes.len(),
        });
    }
    if lag1 > 0.5 {
        let stride = ((1.0 / (1.0 - lag1)).ceil() as usize).max(2);
        out.push(CalibrationWarning::CorrelatedResiduals { lag1, stride });
    }
    out
}

/// A value in a parameter's unit as people write it (MPa for moduli).
fn in_unit(unit: &str, v: f64) -> (f64, &str) {
    match unit {
        "Pa" => (v / 1e6, "MPa"),
        _ => (v, unit),
    }
}

fn short(v: f64) -> String {
    crate::text::significant(v, 5)
}

impl Calibration {
    /// The calibration in words, a line each.
    pub fn describe(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .parameters
            .iter()
            .map(|p| {
                let (m, u) = in_unit(&p.unit, p.prior.mean);
                let (s, _) = in_unit(&p.unit, p.prior.sd);
                let q = &p.posterior;
                let (pm, _) = in_unit(&p.unit, q.mean);
                let (lo, _) = in_unit(&p.unit, q.q05);
                let (hi, _) = in_unit(&p.unit, q.q95);
                let (psd, _) = in_unit(&p.unit, q.sd);
                format!(
                    "{}: prior {} ± {} {u} → posterior {} [{}, {}] {u} (SD {}, 90 % interval)",
                    p.name,
                    short(m),
                    short(s),
                    short(pm),
                    short(lo),
                    short(hi),
                    short(psd)
                )
            })
            .collect();
        out.push(format!(
            "meter noise σ {:.3} mg [{:.3}, {:.3}]; lag {:.5} s [{:.5}, {:.5}]",
            self.sigma_mg.mean,
            self.sigma_mg.q05,
            self.sigma_mg.q95,
            self.lag_s.mean,
            self.lag_s.q05,
            self.lag_s.q95
        ));
        let d = &self.diagnostics;
        let worst_rhat = d.rhat.values().copied().fold(1.0, f64::max);
        let least_ess = d.ess.values().copied().fold(f64::INFINITY, f64::min);
        out.push(format!(
            "{} chains, {} draws, acceptance {:.2}; split-R̂ ≤ {:.3}, bulk ESS ≥ {:.0}; {} samples fitted",
            d.chains, d.draws, d.acceptance, worst_rhat, least_ess, self.samples_fitted
        ));
        let p = &self.predictive;
        out.push(format!(
            "posterior predictive max pk-pk P50 [P5, P95] {:.2} [{:.2}, {:.2}] mg; P(exceed) {:.2} % [{:.2}, {:.2}]",
            p.max_pkpk.q50 / MILLI_G,
            p.max_pkpk.q05 / MILLI_G,
            p.max_pkpk.q95 / MILLI_G,
            100.0 * p.exceedance.probability,
            100.0 * p.exceedance.ci95[0],
            100.0 * p.exceedance.ci95[1]
        ));
        out.push(format!(
            "surrogate at the posterior mean: {:.2e} relative RMS against a deterministic run, its log likelihood within {:.2e} nats of the model's over {} posterior draws ({} passes); residuals' lag-1 autocorrelation {:.2}",
            self.surrogate_check.relative_rms,
            self.passes.last().map_or(f64::NAN, |p| p.log_weight_spread),
            LIKELIHOOD_CHECKS + 2,
            self.passes.len(),
            self.lag1_autocorrelation
        ));
        out.extend(self.warnings.iter().map(|w| format!("warning: {w}")));
        out
    }
}
