//! What a measured ride says about the car (docs/calibration.md): the
//! scenario's random parameters updated by the aligned measured lateral
//! acceleration, on the expansion's surrogate ([`posterior`]), sampled by
//! adaptive Metropolis ([`sampler`]) with the lag a parameter too, and the
//! surrogate re-centred on the posterior and solved again until it is
//! right where the posterior is: its error at the posterior mean (one
//! deterministic run) at most a fifth of the noise, the posterior no longer
//! moving. Then the diagnostics ([`diagnostics`]), the posterior predictive
//! ride figures and every warning in words.

pub mod diagnostics;
pub mod posterior;
mod result;
pub mod sampler;

pub use result::{Calibration, Outcome, ParameterPosterior, Pass, Quantiles};

use crate::config::{Parameter, Scenario};
use crate::measured::{MeasuredRide, MeterAxis};
use crate::model::Model;
use crate::model::rail::RailProfile;
use crate::stochastic::basis::RandomVariable;
use crate::stochastic::{StochasticError, StochasticResult};
use posterior::{Data, LogPosterior, TraceSurrogate};

/// Half-width of the lag's flat prior around the alignment (s): wide
/// enough for the joint hits a 10 % change of l1 or l2 moves at 8 m/s.
pub const LAG_HALF_WIDTH: f64 = 0.05;
/// Chains of the sampler.
pub const CHAINS: usize = 4;
/// Warm-up iterations of a chain at most (the proposal has adapted long
/// before on the posteriors of rides).
pub const WARMUP: usize = 2000;
/// Most passes of the refinement.
pub const MAX_PASSES: usize = 6;
/// The re-centred expansion's SD in posterior SDs: the surrogate is then
/// right over ±3 of its own SDs, fifteen posterior SDs.
pub const WIDENING: f64 = 5.0;
/// The posterior has settled when no mean moved by more than this many
/// posterior SDs from the pass before.
pub const SETTLED: f64 = 0.2;
/// The surrogate is right enough when its RMS error at the posterior mean
/// is at most this fraction of the noise.
pub const SURROGATE_TOLERANCE: f64 = 0.2;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(
        "the scenario has no random parameter to calibrate: give one or more a spread, e.g. \
         --set random.k.cv=0.1"
    )]
    NothingRandom,
    #[error(
        "the measured ride has no {0} axis (measured.axis): set measured.axis to the meter's \
         lateral axis"
    )]
    NoAxis(&'static str),
    #[error(
        "the ride window holds {0} measured samples after the lag's margin and \
         calibration.stride; a calibration needs 20 or more: lower calibration.stride or widen \
         ride.window"
    )]
    TooFewSamples(usize),
    #[error(transparent)]
    Stochastic(#[from] StochasticError),
    #[error("the re-centred scenario is refused: {0}")]
    Recentred(String),
}

/// How the sampler runs (from the scenario's `calibration.*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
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

/// The scenario at fixed parameter values (no random parameter left).
fn at_values(s: &Scenario, parameters: &[Parameter], values: &[f64]) -> Scenario {
    let mut out = s.clone();
    for (&p, &v) in parameters.iter().zip(values) {
        out.set_mean(p, v);
    }
    out
}

/// The expansion of a scenario on the run's rail.
fn expansion(
    s: &Scenario,
    rail: Option<&RailProfile>,
    progress: crate::progress::Progress,
) -> Result<(Model, StochasticResult), CalibrationError> {
    let validated = s
        .validate()
        .map_err(|e| CalibrationError::Recentred(e.to_string()))?;
    let model =
        Model::build(&validated, rail).map_err(|e| CalibrationError::Recentred(e.to_string()))?;
    let result = crate::stochastic::analyse(&model, progress)?;
    Ok((model, result))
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
    let s = at_values(&model.scenario, parameters, values);
    let (exact_model, _) = (
        Model::build(
            &s.validate()
                .map_err(|e| CalibrationError::Recentred(e.to_string()))?,
            rail,
        )
        .map_err(|e| CalibrationError::Recentred(e.to_string()))?,
        (),
    );
    let exact = exact_model
        .deterministic_response()
        .map_err(|e| CalibrationError::Stochastic(e.into()))?
        .accel;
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
    sigma: f64,
) -> Pass {
    Pass {
        pass,
        expansion_mean: surrogate.variables.iter().map(|v| v.mean).collect(),
        expansion_sd: surrogate.variables.iter().map(|v| v.sd).collect(),
        posterior_mean: mean.to_vec(),
        posterior_sd: sd.to_vec(),
        surrogate_rms_mg: error / crate::config::MILLI_G,
        surrogate_relative_rms: error / size.max(f64::MIN_POSITIVE),
        noise_mg: sigma / crate::config::MILLI_G,
    }
}

/// The largest move of a posterior mean from the pass before, in that
/// pass's posterior SDs (infinite for the first pass).
fn moved_by(previous: Option<&(Vec<f64>, Vec<f64>)>, mean: &[f64]) -> f64 {
    previous.map_or(f64::INFINITY, |(m, s)| {
        m.iter()
            .zip(mean)
            .zip(s)
            .map(|((a, b), s)| (a - b).abs() / s.max(f64::MIN_POSITIVE))
            .fold(0.0, f64::max)
    })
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

/// One pass's chains: from the mode Nelder–Mead finds near `start`.
fn sample_pass(
    lp: &LogPosterior,
    (start, scale): (&[f64], &[f64]),
    (settings, last): (&Settings, bool),
    (pass, progress): (usize, crate::progress::Progress),
) -> sampler::Chains {
    // a pass that will be refined needs the posterior's mean and SD only
    let draws = if last {
        settings.draws
    } else {
        settings.draws.div_ceil(8).max(250)
    };
    let seed = settings.seed.wrapping_add(pass as u64);
    progress(crate::progress::Stage {
        label: "calibration pass",
        done: pass as u64,
        total: MAX_PASSES as u64,
    });
    let density = |x: &[f64]| lp.log_density(x);
    let mode = sampler::maximise(&density, start, scale, 600 * lp.dims());
    let schedule = sampler::Schedule {
        chains: CHAINS,
        warmup: draws.min(WARMUP),
        draws,
        seed,
    };
    let step: Vec<f64> = scale.iter().map(|s| s / 10.0).collect();
    sampler::sample(&density, &mode, &step, &schedule)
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
    let data = data_of(model, ride, lag, settings.stride)?;
    let parameters: Vec<Parameter> = priors.iter().map(|v| v.parameter).collect();
    let lag_range = [lag - LAG_HALF_WIDTH, lag + LAG_HALF_WIDTH];
    let mut current: (Model, StochasticResult) = (model.clone(), result.clone());
    // the prior's means and SDs, the lag to a step
    let (mut start, mut scale) = starting_point(&priors, lag, model.scenario.solver.dt);
    let mut passes: Vec<Pass> = Vec::new();
    let mut previous: Option<(Vec<f64>, Vec<f64>)> = None;
    loop {
        let surrogate = TraceSurrogate::of(&current.1, current.0.scenario.solver.dt);
        let lp = LogPosterior::new(&surrogate, &priors, &data, settings.noise, lag_range);
        let last = passes.len() + 1 >= MAX_PASSES || previous.is_some();
        let chains = sample_pass(
            &lp,
            (&start, &scale),
            (&settings, last),
            (passes.len(), progress),
        );
        let (mean, sd) = result::moments(&chains);
        let values = &mean[..parameters.len()];
        let (error, size) = surrogate_error(&current.0, rail, &surrogate, &parameters, values)?;
        let sigma = noise_at(&lp, &mean);
        let moved = moved_by(previous.as_ref(), &mean);
        passes.push(pass_of(
            passes.len() + 1,
            &surrogate,
            (&mean, &sd),
            (error, size),
            sigma,
        ));
        let good = error <= SURROGATE_TOLERANCE * sigma;
        // the posterior of a re-centred expansion must confirm the last one's
        let settled = moved < SETTLED;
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
        previous = Some((mean.clone(), sd.clone()));
        let widened: Vec<f64> = sd[..parameters.len()]
            .iter()
            .map(|s| s * WIDENING)
            .collect();
        let next = recentred(&model.scenario, &parameters, values, &widened);
        current = expansion(&next, rail, progress)?;
        start = mean;
        scale = sd.iter().map(|s| s * 3.0).collect();
    }
}
