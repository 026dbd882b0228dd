//! What a measured ride says about the car (docs/calibration.md): the
//! scenario's random parameters updated by the aligned measured lateral
//! acceleration, on the expansion's surrogate ([`posterior`]), sampled by
//! adaptive Metropolis ([`sampler`]) with the lag a parameter too, and the
//! surrogate re-centred on the posterior and projected again from
//! deterministic runs (`pass_expansion`) until it is right where the
//! posterior is: its error at the posterior mean (one deterministic run) at
//! most a fifth of the noise, its likelihood within a nat of the model's
//! across the posterior, the posterior no longer moving. Then the
//! diagnostics ([`diagnostics`]), the posterior predictive ride figures
//! and every warning in words.

mod chains;
pub mod diagnostics;
mod error;
mod kernels;
mod pass_expansion;
pub mod posterior;
mod result;
use result::LIKELIHOOD_CHECKS;
pub mod sampler;

pub use chains::{CHAINS, SETTLED, WARMUP};
pub use result::{
    Calibration, CalibrationWarning, Outcome, ParameterPosterior, Pass, Quantiles, Unconverged,
};

use chains::{Moments, sample_pass, sampler_covariance};
pub use error::CalibrationError;
use pass_expansion::{PassExpansion, exact_trace};

use crate::config::{Parameter, Scenario};
use crate::measured::{MeasuredRide, MeterAxis};
use crate::model::Model;
use crate::model::rail::RailProfile;
use crate::stochastic::StochasticResult;
use crate::stochastic::basis::RandomVariable;
use posterior::{Data, LogPosterior, TraceSurrogate};

/// Half-width of the lag's flat prior around the alignment (s): wide
/// enough for the joint hits a 10 % change of l1 or l2 moves at 8 m/s.
pub(crate) const LAG_HALF_WIDTH: f64 = 0.05;
/// Most passes of the refinement.
pub(crate) const MAX_PASSES: usize = 6;
/// The re-centred expansion's SD in posterior SDs at first: the surrogate
/// is then right over ±3 of its own SDs, fifteen posterior SDs. A
/// re-centred pass whose likelihood is still off across its posterior
/// halves it (down to [`NARROWEST`]): a response that is rough in a
/// parameter (the guide distances move the joints' hits in time) needs
/// the expansion over a narrower range.
pub(crate) const WIDENING: f64 = 5.0;
/// The narrowest re-centred expansion in posterior SDs.
pub(crate) const NARROWEST: f64 = 1.25;
/// The surrogate is right enough when its RMS error at the posterior mean
/// is at most this fraction of the noise,
pub(crate) const SURROGATE_TOLERANCE: f64 = 0.2;
/// and its log likelihood differs from the model's by amounts that spread
/// over at most this many nats across the posterior (a constant offset
/// leaves the posterior as it is).
pub const LIKELIHOOD_TOLERANCE: f64 = 1.0;

/// How the sampler runs (from the scenario's `calibration.*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Settings {
    pub stride: usize,
    /// σ of the meter noise (m/s²) when known.
    pub noise: Option<f64>,
    pub seed: u64,
    pub draws: usize,
}

impl Settings {
    pub fn of(s: &Scenario) -> Self {
        Self {
            stride: s.calibration.stride,
            noise: s.calibration.noise_mg.map(|mg| mg * crate::config::MILLI_G),
            seed: s.calibration.seed,
            draws: s.calibration.draws,
        }
    }
}

/// The measured samples inside the ride window on the meter's clock at
/// lag `lag`, less the lag prior's margin at each end, every `stride`-th.
fn data_of(
    model: &Model,
    ride: &MeasuredRide,
    lag: f64,
    stride: usize,
) -> Result<Data, CalibrationError> {
    let axis = MeterAxis::from(model.scenario.measured.axis);
    let y = ride
        .axis(axis)
        .ok_or(CalibrationError::NoAxis(axis.name()))?;
    let [w0, w1] = crate::stochastic::ride::RideContext::of(&model.scenario).window;
    let (a, b) = (w0 + lag + LAG_HALF_WIDTH, w1 + lag - LAG_HALF_WIDTH);
    let (t, y): (Vec<f64>, Vec<f64>) = ride
        .t
        .iter()
        .zip(y)
        .filter(|(t, _)| (a..=b).contains(*t))
        .step_by(stride.max(1))
        .map(|(t, y)| (*t, *y))
        .unzip();
    if t.len() < 20 {
        return Err(CalibrationError::TooFewSamples(t.len()));
    }
    Ok(Data { t, y })
}

/// The scenario with the calibrated parameters' means and spreads set:
/// normal, mean `mean[i]`, SD `sd[i]`.
pub fn recentred(s: &Scenario, parameters: &[Parameter], mean: &[f64], sd: &[f64]) -> Scenario {
    let mut out = s.clone();
    for ((&p, &m), &d) in parameters.iter().zip(mean).zip(sd) {
        out.set_mean(p, m);
        let r = out.random.of_mut(p);
        r.dist = crate::config::Distribution::Normal;
        r.cv = (d / m.abs().max(f64::MIN_POSITIVE)).max(1e-9);
    }
    out
}

/// Draws the surrogate's likelihood is held to deterministic runs at:
/// [`LIKELIHOOD_CHECKS`] spaced evenly through the pooled chains, and the
/// two farthest from the mean in posterior SDs (the ends of a ridge).
fn check_draws(chains: &sampler::Chains, moments: &Moments) -> Vec<Vec<f64>> {
    let all: Vec<&Vec<f64>> = chains.all().collect();
    let every = (all.len() / LIKELIHOOD_CHECKS).max(1);
    let mut picked: Vec<Vec<f64>> = all
        .iter()
        .step_by(every)
        .take(LIKELIHOOD_CHECKS)
        .map(|x| x.to_vec())
        .collect();
    let distance = |x: &[f64]| -> f64 {
        x.iter()
            .zip(&moments.mean)
            .zip(&moments.sd)
            .map(|((v, m), s)| ((v - m) / s.max(f64::MIN_POSITIVE)).powi(2))
            .sum()
    };
    let mut far: Vec<(f64, usize)> = all
        .iter()
        .enumerate()
        .map(|(i, x)| (distance(x), i))
        .collect();
    far.sort_by(|a, b| b.0.total_cmp(&a.0));
    picked.extend(far.iter().take(2).map(|&(_, i)| all[i].to_vec()));
    picked
}

/// How far the surrogate's likelihood is from the model's across the
/// posterior: the spread (largest less smallest) of `log L_exact − log
/// L_surrogate` over [`check_draws`], in nats. A constant offset does not
/// move the posterior; a spread does, by that much in log density.
fn log_weight_spread(
    model: &Model,
    rail: Option<&RailProfile>,
    lp: &LogPosterior,
    parameters: &[Parameter],
    draws: &[Vec<f64>],
) -> Result<f64, CalibrationError> {
    let d = parameters.len();
    let mut weights = Vec::with_capacity(draws.len());
    for x in draws {
        let exact = exact_trace(model, rail, parameters, &x[..d])?;
        let w = lp.log_likelihood_of_trace(&exact, 0, x[d]) - lp.surrogate_log_likelihood(x);
        weights.push(w);
    }
    let (lo, hi) = weights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &w| {
            (a.min(w), b.max(w))
        });
    Ok(if weights.iter().all(|w| w.is_finite()) {
        hi - lo
    } else {
        f64::INFINITY
    })
}

/// The deterministic response at `values` over the window's steps, and the
/// surrogate's there: (RMS of their difference, RMS of the response).
fn surrogate_error(
    model: &Model,
    rail: Option<&RailProfile>,
    surrogate: &TraceSurrogate,
    parameters: &[Parameter],
    values: &[f64],
) -> Result<(f64, f64), CalibrationError> {
    let exact = exact_trace(model, rail, parameters, values)?;
    let ctx = crate::stochastic::ride::RideContext::of(&model.scenario);
    let approx = surrogate.trace(values, (ctx.first, ctx.last));
    let n = approx.len() as f64;
    let err = exact[ctx.first..=ctx.last]
        .iter()
        .zip(&approx)
        .map(|(e, a)| (e - a) * (e - a))
        .sum::<f64>()
        / n;
    let size = exact[ctx.first..=ctx.last]
        .iter()
        .map(|e| e * e)
        .sum::<f64>()
        / n;
    Ok((err.sqrt(), size.sqrt()))
}

/// Where the first pass starts and with what steps: the prior's means and
/// SDs, and the lag with one time step.
fn starting_point(priors: &[RandomVariable], lag: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
    let start = priors.iter().map(|v| v.mean).chain([lag]).collect();
    let scale = priors.iter().map(|v| v.sd).chain([dt]).collect();
    (start, scale)
}

/// σ at x: the given one, or √(S/N) of the residuals there.
fn noise_at(lp: &LogPosterior, x: &[f64]) -> f64 {
    let s: f64 = lp.residuals(x).iter().map(|r| r * r).sum();
    lp.noise.unwrap_or((s / lp.data.y.len() as f64).sqrt())
}

/// What a pass found: its expansion, the posterior, the surrogate check.
fn pass_of(
    pass: usize,
    surrogate: &TraceSurrogate,
    (mean, sd): (&[f64], &[f64]),
    (error, size): (f64, f64),
    (sigma, spread): (f64, f64),
) -> Pass {
    Pass {
        pass,
        expansion_mean: surrogate.variables.iter().map(|v| v.mean).collect(),
        expansion_sd: surrogate.variables.iter().map(|v| v.sd).collect(),
        expansion_runs: 0,
        posterior_mean: mean.to_vec(),
        posterior_sd: sd.to_vec(),
        surrogate_rms_mg: error / crate::config::MILLI_G,
        surrogate_relative_rms: error / size.max(f64::MIN_POSITIVE),
        noise_mg: sigma / crate::config::MILLI_G,
        log_weight_spread: spread,
    }
}

/// The re-centred scenario and the measured trace of a finished outcome.
fn complete(
    outcome: &mut Outcome,
    model: &Model,
    ride: &MeasuredRide,
    parameters: &[Parameter],
    mean: &[f64],
) -> Result<(), CalibrationError> {
    let sd: Vec<f64> = outcome
        .calibration
        .parameters
        .iter()
        .map(|p| p.posterior.sd)
        .collect();
    outcome.scenario = recentred(&model.scenario, parameters, mean, &sd);
    outcome.measured = measured_at(model, ride, outcome)?;
    Ok(())
}

/// The record's lateral axis at the band's times, at the posterior lag.
fn measured_at(
    model: &Model,
    ride: &MeasuredRide,
    outcome: &Outcome,
) -> Result<Vec<Option<f64>>, CalibrationError> {
    let axis = MeterAxis::from(model.scenario.measured.axis);
    let y = ride
        .axis(axis)
        .ok_or(CalibrationError::NoAxis(axis.name()))?;
    let tau = outcome.calibration.lag_s.mean;
    Ok(outcome.band[0]
        .iter()
        .map(|&t| crate::measured::comparison::interpolate(&ride.t, y, t + tau))
        .collect())
}

/// A pass's checks of its surrogate: against a deterministic run at the
/// posterior mean, and the log likelihood against the model's at posterior
/// draws (its `pass` number left 0).
fn assess(
    model: &Model,
    rail: Option<&RailProfile>,
    lp: &LogPosterior,
    parameters: &[Parameter],
    (chains, moments): (&sampler::Chains, &Moments),
) -> Result<Pass, CalibrationError> {
    let values = &moments.mean[..parameters.len()];
    let (error, size) = surrogate_error(model, rail, lp.surrogate, parameters, values)?;
    let sigma = noise_at(lp, &moments.mean);
    let draws = check_draws(chains, moments);
    let spread = log_weight_spread(model, rail, lp, parameters, &draws)?;
    Ok(pass_of(
        0,
        lp.surrogate,
        (&moments.mean, &moments.sd),
        (error, size),
        (sigma, spread),
    ))
}

/// The next expansion's SD of each parameter: `widening` posterior SDs, or
/// as far as the posterior moved from this expansion's centre when it moved
/// more than half the trust region (so a posterior pressed against the edge
/// can go on); never wider than the prior (whose expansion was the first
/// pass's) nor than a CV of 0.2 (a normal parameter stays positive over ±5
/// SDs).
fn recentred_sds(
    sd: &[f64],
    priors: &[RandomVariable],
    (values, centre): (&[f64], &[f64]),
    surrogate: &TraceSurrogate,
    widening: f64,
) -> Vec<f64> {
    sd.iter()
        .zip(priors)
        .zip(values.iter().zip(&surrogate.variables))
        .zip(centre)
        .map(|(((s, p), (m, v)), c)| {
            let moved = (m - v.mean).abs();
            let edge = moved > 0.5 * posterior::TRUST * v.sd;
            let wide = if edge {
                moved.max(s * widening)
            } else {
                s * widening
            };
            // the posterior mean stays inside the next expansion
            let wide = wide.max(1.5 * (c - m).abs());
            wide.min(p.sd).min(0.2 * m.abs())
        })
        .collect()
}

/// Where the next expansion is centred: the posterior mean, or, where a
/// parameter's mean has moved the same way over the last two passes by
/// shrinking steps (a surrogate centred behind its posterior pulls it back
/// towards its centre, so a ridge is climbed pass by pass), the limit of
/// those steps by Aitken's Δ², at most two more steps ahead.
fn extrapolated_centre(values: &[f64], history: &[Vec<f64>]) -> Vec<f64> {
    let [.., before, last] = history else {
        return values.to_vec();
    };
    values
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let (step, earlier) = (x - last[i], last[i] - before[i]);
            let shrinking = step * earlier > 0.0 && step.abs() < earlier.abs();
            if shrinking {
                let ahead = step * step / (earlier - step);
                x + ahead.clamp(-2.0 * step.abs(), 2.0 * step.abs())
            } else {
                x
            }
        })
        .collect()
}

/// One pass's chains on `lp`: short while it will be refined (it needs the
/// posterior's mean and SD only), seeded by the pass.
fn run_pass(
    lp: &LogPosterior,
    proposal: (&[f64], &[f64], Option<&nalgebra::DMatrix<f64>>),
    settings: &Settings,
    (pass, last): (usize, bool),
    progress: crate::progress::Progress,
) -> sampler::Chains {
    let draws = if last {
        settings.draws
    } else {
        settings.draws.div_ceil(8).max(250)
    };
    progress(crate::progress::Stage {
        label: "calibration pass",
        done: pass as u64,
        total: MAX_PASSES as u64,
    });
    sample_pass(
        lp,
        proposal,
        (draws, settings.seed.wrapping_add(pass as u64)),
    )
}

/// Calibrate the random parameters of `result` (the run of `model` on
/// `rail`, `None` for its generated rail) to the measured ride aligned at
/// `lag`.
pub fn calibrate(
    model: &Model,
    rail: Option<&RailProfile>,
    result: &StochasticResult,
    ride: &MeasuredRide,
    lag: f64,
    progress: crate::progress::Progress,
) -> Result<Outcome, CalibrationError> {
    let priors = result.variables.clone();
    if priors.is_empty() {
        return Err(CalibrationError::NothingRandom);
    }
    let settings = Settings::of(&model.scenario);
    // the re-centred expansions' order: the run's (the one `auto` kept)
    let order = result.expansion.order;
    let data = data_of(model, ride, lag, settings.stride)?;
    let parameters: Vec<Parameter> = priors.iter().map(|v| v.parameter).collect();
    let lag_range = [lag - LAG_HALF_WIDTH, lag + LAG_HALF_WIDTH];
    let mut current = PassExpansion::of_run(model, result);
    // the prior's means and SDs, the lag to a step
    let (mut start, mut scale) = starting_point(&priors, lag, model.scenario.solver.dt);
    let mut passes: Vec<Pass> = Vec::new();
    let mut previous: Option<Moments> = None;
    // the posterior means of the passes before, for the extrapolated centre
    let mut history: Vec<Vec<f64>> = Vec::new();
    let mut covariance: Option<nalgebra::DMatrix<f64>> = None;
    let mut widening = WIDENING;
    loop {
        let surrogate = current.surrogate();
        let lp = LogPosterior::new(&surrogate, &priors, &data, settings.noise, lag_range);
        let last = passes.len() + 1 >= MAX_PASSES || previous.is_some();
        let proposal = (&start[..], &scale[..], covariance.as_ref());
        let chains = run_pass(&lp, proposal, &settings, (passes.len(), last), progress);
        let moments = Moments::of(&chains);
        let (mean, sd) = (&moments.mean, &moments.sd);
        let values = &mean[..parameters.len()];
        let pass = assess(&current.model, rail, &lp, &parameters, (&chains, &moments))?;
        let good = pass.surrogate_rms_mg <= SURROGATE_TOLERANCE * pass.noise_mg
            && pass.log_weight_spread <= LIKELIHOOD_TOLERANCE;
        let spread = pass.log_weight_spread;
        passes.push(Pass {
            pass: passes.len() + 1,
            expansion_runs: current.runs,
            ..pass
        });
        // the posterior of a re-centred expansion must confirm the last one's
        let settled = moments.settled_since(previous.as_ref());
        if previous.is_some() && spread > LIKELIHOOD_TOLERANCE {
            widening = (widening / 2.0).max(NARROWEST);
        }
        if (good && settled) || passes.len() >= MAX_PASSES {
            let mut outcome = result::finish(result::Finish {
                model,
                rail,
                priors: &priors,
                parameters: &parameters,
                expansion: &current,
                posterior: &lp,
                chains: &chains,
                passes,
                converged: good && settled,
            });
            complete(&mut outcome, model, ride, &parameters, values)?;
            return Ok(outcome);
        }
        let centre = extrapolated_centre(values, &history);
        let widened = recentred_sds(sd, &priors, (values, &centre), &surrogate, widening);
        let next = recentred(&model.scenario, &parameters, &centre, &widened);
        history.push(values.to_vec());
        current = PassExpansion::projected(&next, rail, &parameters, order, progress)?;
        covariance = Some(sampler_covariance(&chains, parameters.len()));
        start = mean.clone();
        scale = sd.iter().map(|s| s * 3.0).collect();
        previous = Some(moments);
    }
}
