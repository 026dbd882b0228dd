//! Statistics of the response over the random car parameters (and, in
//! process mode, the rail noise): polynomial chaos by Galerkin projection,
//! Monte Carlo, and the excitation variance.

pub mod band;
pub mod basis;
pub mod expansion;
pub mod figure_sobol;
pub mod galerkin;
pub mod histogram;
pub mod montecarlo;
pub mod noise;
pub(crate) mod poly;
pub mod process;
pub mod recorded;
pub mod ride;
pub mod sampling;
pub mod sensitivity;
pub mod solve;
pub mod surrogate;

use crate::config::StatsMode;
use crate::model::batch::LaneGroup;
use crate::model::{GeneralizedLoad, Model, ModelError};
use crate::progress::{Progress, Stage};
use basis::{Basis, RandomVariable, random_variables};
use expansion::{Expansion, ExpansionInfo};
use montecarlo::{McResult, MonteCarloError};
use noise::NoiseGrid;
use process::ChaosLoads;
use solve::PceResponse;

#[derive(Debug, thiserror::Error)]
pub enum StochasticError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    MonteCarlo(#[from] MonteCarloError),
    #[error(transparent)]
    Solve(#[from] solve::SolveError),
    #[error(transparent)]
    Ride(#[from] ride::RideError),
}

/// Mean and SD of the observation acceleration, and how they were found.
#[derive(Debug, Clone)]
pub struct StochasticResult {
    pub variables: Vec<RandomVariable>,
    pub basis: Basis,
    /// Expansion coefficients (process mode: of the response to the mean load).
    pub pce: PceResponse,
    /// Mean observation acceleration (m/s²), every step.
    pub mean: Vec<f64>,
    /// Total SD, √(sd_param² + sd_exc²).
    pub sd: Vec<f64>,
    /// SD over the car parameters.
    pub sd_param: Vec<f64>,
    /// SD from the rail noise (zero in realization mode).
    pub sd_exc: Vec<f64>,
    /// Means of ẍ (m/s²) and θ̈ (rad/s²).
    pub mean_xdd: Vec<f64>,
    pub mean_thetadd: Vec<f64>,
    pub montecarlo: Option<McResult>,
    /// Ride figures of every Monte Carlo sample, in sample order.
    pub montecarlo_ride: Option<Vec<Option<ride::RideFigures>>>,
    /// Process mode: share of the shoe-force variance the noise chaos keeps.
    pub noise_chaos_capture: Option<f64>,
    /// Order kept, method, truncation estimate.
    pub expansion: ExpansionInfo,
}

/// Run the stochastic analysis of a model, reporting the expansion's steps
/// and the Monte Carlo samples to `progress`.
pub fn response(model: &Model, progress: Progress) -> Result<StochasticResult, StochasticError> {
    let s = &model.scenario;
    let vars = random_variables(s);
    let (chaos, noise) = process_chaos(model);
    let mean_load = match &chaos {
        Some(c) => &c.mean,
        None => &model.excitation.load,
    };
    let Expansion {
        basis,
        response: pce,
        info: expansion,
    } = expansion::expand_reporting(model, &vars, mean_load, progress)?;
    let mean = pce.accel.mean.clone();
    let sd_param = pce.accel.sd.clone();
    let sd_exc = match &chaos {
        Some(c) => process::excitation_variance(model, &vars, c, expansion.order)?
            .into_iter()
            .map(|v| v.max(0.0).sqrt())
            .collect(),
        None => vec![0.0; mean.len()],
    };
    let sd = sd_param
        .iter()
        .zip(&sd_exc)
        .map(|(p, e)| (p * p + e * e).sqrt())
        .collect();
    let (montecarlo, montecarlo_ride) = match s.montecarlo.samples {
        0 => (None, None),
        _ => {
            let (mc, figures) =
                montecarlo_beside(model, &vars, noise.as_ref(), mean.len(), progress)?;
            (Some(mc), Some(figures))
        }
    };
    Ok(StochasticResult {
        variables: vars,
        basis,
        mean_xdd: pce.mean_xdd.clone(),
        mean_thetadd: pce.mean_thetadd.clone(),
        pce,
        mean,
        sd,
        sd_param,
        sd_exc,
        montecarlo,
        montecarlo_ride,
        expansion,
        noise_chaos_capture: chaos.map(|c| {
            if c.total_variance > 0.0 {
                c.captured_variance / c.total_variance
            } else {
                1.0
            }
        }),
    })
}

/// Process mode's chaos of the shoe loads over the rail noise, and the
/// noise grid it is built on; realization mode has neither.
fn process_chaos(model: &Model) -> (Option<ChaosLoads>, Option<NoiseGrid>) {
    match model.scenario.stats.mode {
        StatsMode::Realization => (None, None),
        StatsMode::Process => {
            let noise = NoiseGrid::of(model);
            (
                Some(process::chaos_loads(
                    model,
                    &noise,
                    model.scenario.stats.noise_chaos_degree,
                )),
                Some(noise),
            )
        }
    }
}

/// The Monte Carlo check beside the expansion: the response's mean and SD
/// and every sample's ride figures.
fn montecarlo_beside(
    model: &Model,
    vars: &[RandomVariable],
    noise: Option<&NoiseGrid>,
    steps: usize,
    progress: Progress,
) -> Result<(McResult, Vec<Option<ride::RideFigures>>), StochasticError> {
    let s = &model.scenario;
    let ctx = ride::RideContext::of(s);
    let draw = montecarlo::Draw {
        purpose: crate::random::Purpose::MonteCarloParameters,
        seed: s.montecarlo.seed,
        means: s.parameter_means(),
    };
    let noise = noise.map(|g| (g, crate::random::Purpose::SampleRailNoise, s.rail.seed));
    montecarlo::run_observed(
        0..s.montecarlo.samples,
        steps,
        &draw,
        vars,
        |batch| sample_groups(model, noise, batch, &ctx.filter.sections),
        |_, groups| ctx.figures_groups(groups),
        &|done| {
            progress(Stage {
                label: "Monte Carlo",
                done: done as u64,
                total: s.montecarlo.samples as u64,
            })
        },
    )
    .map_err(Into::into)
}

/// Largest deviations of the expansion from Monte Carlo, relative to the
/// largest |MC mean| and largest MC SD (the docs/model.md §8 measures).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Agreement {
    pub max_mean_deviation: f64,
    pub max_sd_deviation: f64,
    pub mean_relative: f64,
    pub sd_relative: f64,
}

impl StochasticResult {
    pub fn agreement(&self) -> Option<Agreement> {
        let mc = self.montecarlo.as_ref()?;
        let max_abs = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let dev = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        };
        let dm = dev(&self.mean, &mc.mean);
        let ds = dev(&self.sd, &mc.sd);
        Some(Agreement {
            max_mean_deviation: dm,
            max_sd_deviation: ds,
            mean_relative: dm / max_abs(&mc.mean).max(f64::MIN_POSITIVE),
            sd_relative: ds / max_abs(&mc.sd).max(f64::MIN_POSITIVE),
        })
    }
}

/// Samples' observation accelerations, `(i, parameters)` each: on the run's
/// load, on the load of random shoe parameters, or (process mode) on the
/// deterministic profile plus rail noise stream i of `(purpose, seed)`.
/// The error names the position in `samples` of the one that failed.
pub fn sample_histories(
    model: &Model,
    noise: Option<(&NoiseGrid, crate::random::Purpose, u64)>,
    samples: &[(usize, crate::config::ParameterValues)],
) -> Result<Vec<Vec<f64>>, (usize, ModelError)> {
    Ok(LaneGroup::accels(&sample_groups(
        model,
        noise,
        samples,
        &[],
    )?))
}

/// The generalized load of each sample when the samples do
/// not share the run's: a random shoe gives each its own law, process mode
/// its own rail noise (stream i of `purpose` and `seed`). `None`: every
/// sample feels the run's excitation.
pub fn sample_loads(
    model: &Model,
    noise: Option<(&NoiseGrid, crate::random::Purpose, u64)>,
    samples: &[(usize, crate::config::ParameterValues)],
) -> Option<Vec<GeneralizedLoad>> {
    match noise {
        None if model.scenario.random.shoe_is_random() => {
            Some(samples.iter().map(|(_, p)| model.load_at(p)).collect())
        }
        None => None,
        Some((grid, purpose, seed)) => {
            let positions = grid.positions(model);
            let load = |i: usize| {
                let field = grid.sample_from(&mut crate::random::stream(purpose, seed, i as u64));
                noise::noisy_load_at(model, &positions, &field)
            };
            Some(samples.iter().map(|&(i, _)| load(i)).collect())
        }
    }
}

/// [`sample_histories`] in lane layout, the cars stepped together
/// (`model::batch`), each acceleration also filtered through `sections`
/// in the same pass.
pub fn sample_groups(
    model: &Model,
    noise: Option<(&NoiseGrid, crate::random::Purpose, u64)>,
    samples: &[(usize, crate::config::ParameterValues)],
    sections: &[crate::signal::Biquad],
) -> Result<Vec<LaneGroup>, (usize, ModelError)> {
    use crate::model::batch::{Loads, observation_groups};
    let s = &model.scenario;
    let (h, dt) = (model.observation_height(), s.solver.dt);
    let cars: Vec<_> = samples
        .iter()
        .map(|(_, p)| crate::model::car::CarParameters::from_values(p))
        .collect();
    let own = sample_loads(model, noise, samples);
    let loads = match &own {
        Some(own) => Loads::PerCar(own),
        None => Loads::Shared(&model.excitation.load),
    };
    observation_groups(&cars, loads, h, model.scheme, dt, sections)
}

/// The ride distribution's samples on the surrogate by the scenario's
/// rule: their standard variables, figures and how they were counted.
fn surrogate_samples(
    s: &crate::config::Scenario,
    ctx: &ride::RideContext,
    surrogate: &surrogate::Surrogate,
    progress: Progress,
) -> (
    Vec<Vec<f64>>,
    Vec<Option<ride::RideFigures>>,
    sampling::Sampling,
) {
    let total = s.ride.samples.at_most(s.ride.max_samples) as u64;
    let stage = |done| Stage {
        label: "ride samples",
        done,
        total,
    };
    progress(stage(0));
    let mut points = Vec::new();
    let (figures, sampling) = sampling::draw(
        &s.ride,
        ctx.limit,
        |range| {
            let batch = surrogate.ride_points(s.ride.seed, range);
            let figures = surrogate.figures(&batch);
            points.extend(batch);
            progress(stage(points.len() as u64));
            Ok::<_, std::convert::Infallible>(figures)
        },
        |f| f.map_or(0.0, |f| ride::RideQuality::rated(ctx.weighting, &f)),
    )
    .unwrap_or_else(|never| match never {});
    (points, figures, sampling)
}

/// Process mode's joint samples of parameters and rail noise by the
/// scenario's rule, each integrated: their figures, how they were counted
/// and the per-step band of the first `BAND_SAMPLES`.
#[allow(clippy::type_complexity)]
fn joint_samples(
    model: &Model,
    result: &StochasticResult,
    ctx: &ride::RideContext,
    progress: Progress,
) -> Result<
    (
        Vec<Option<ride::RideFigures>>,
        sampling::Sampling,
        Vec<f64>,
        Vec<f64>,
    ),
    StochasticError,
> {
    let s = &model.scenario;
    let grid = NoiseGrid::of(model);
    let draw = montecarlo::Draw {
        purpose: crate::random::Purpose::RideParameters,
        seed: s.ride.seed,
        means: s.parameter_means(),
    };
    let noise = Some((&grid, crate::random::Purpose::RideRailNoise, s.ride.seed));
    let total = s.ride.samples.at_most(s.ride.max_samples);
    let mut traces: Vec<Vec<f32>> = Vec::new();
    let (figures, sampling) = sampling::draw(
        &s.ride,
        ctx.limit,
        |range| {
            let start = range.start;
            let (_, observed) = montecarlo::run_observed(
                range,
                result.mean.len(),
                &draw,
                &result.variables,
                |batch| sample_groups(model, noise, batch, &ctx.filter.sections),
                |samples, groups| {
                    let figures = ctx.figures_groups(groups);
                    let lanes = groups.iter().flat_map(|g| (0..g.cars).map(move |s| (g, s)));
                    figures
                        .into_iter()
                        .zip(samples.iter().zip(lanes))
                        .map(|(figures, (&(i, _), (g, s)))| {
                            let trace = (i < ride::BAND_SAMPLES)
                                .then(|| g.accel.iter().map(|a| a[s] as f32).collect::<Vec<f32>>());
                            (figures, trace)
                        })
                        .collect()
                },
                &|done| {
                    progress(Stage {
                        label: "joint samples",
                        done: (start + done) as u64,
                        total: total as u64,
                    })
                },
            )?;
            let (figures, batch_traces): (Vec<_>, Vec<_>) = observed.into_iter().unzip();
            traces.extend(batch_traces.into_iter().flatten());
            Ok::<_, StochasticError>(figures)
        },
        |f| f.map_or(0.0, |f| ride::RideQuality::rated(ctx.weighting, &f)),
    )?;
    let (p5, p95) = band::band_of_traces(&traces);
    Ok((figures, sampling, p5, p95))
}

/// The run's verdict: ride quality, the acceleration's P5–P95 band and the
/// sensitivity indices.
#[derive(Debug, Clone)]
pub struct Verdict {
    pub ride: ride::RideQuality,
    pub p5: Vec<f64>,
    pub p95: Vec<f64>,
    pub sensitivity: sensitivity::Sensitivity,
    /// The figures of every sample of the distribution, in sample order
    /// (what a measured ride is ranked among).
    pub distribution_samples: Vec<Option<ride::RideFigures>>,
}

/// Judge a run: `at_mean` is the acceleration at the mean parameters.
/// `progress` hears of the ride samples (process mode: the joint samples,
/// each an integration). The ride figures' distribution is drawn per
/// statistics mode; the band, the sensitivities and the Monte Carlo
/// figures beside it follow.
pub fn judge(
    model: &Model,
    at_mean: &[f64],
    result: &StochasticResult,
    progress: Progress,
) -> Result<Verdict, StochasticError> {
    use ride::{RideContext, RideQuality, RideSource};
    use surrogate::Surrogate;
    let s = &model.scenario;
    let ctx = RideContext::of(s);
    let (at_mean_parameters, short_window) = ctx.at_mean(at_mean)?;
    let surrogate = Surrogate::new(&ctx, &result.basis, &result.variables, &result.pce);
    let Distribution {
        points,
        figures,
        sampled,
        p5,
        p95,
        samples: distribution_samples,
    } = match s.stats.mode {
        StatsMode::Realization => realization_distribution(s, &ctx, &surrogate, progress),
        StatsMode::Process => process_distribution(model, result, &ctx, &surrogate, progress)?,
    };
    let band_samples = points.len().min(ride::BAND_SAMPLES);
    let montecarlo = result
        .montecarlo_ride
        .as_ref()
        .map(|f| ctx.summarise(RideSource::Montecarlo, f));
    let families: Vec<_> = result.variables.iter().map(|v| v.family).collect();
    let figure_sensitivity =
        sensitivity::RideSensitivity::of(&families, &points, &figures, ctx.weighting);
    let warnings = ride_warnings(s, short_window, &surrogate, result.basis.len());
    let sensitivity = sensitivity::Sensitivity::of(
        result
            .variables
            .iter()
            .map(|v| v.name().to_string())
            .collect(),
        &result.pce.accel,
        (ctx.first, ctx.last),
        (s.stats.mode == StatsMode::Process).then_some(&result.sd_exc[..]),
        figure_sensitivity,
    );
    Ok(Verdict {
        ride: RideQuality {
            weighting: s.ride.weighting,
            window: ctx.window,
            limit_mg: s.ride.limit_mg,
            at_mean_parameters,
            distribution: sampled.distribution,
            exceedance: sampled.exceedance,
            montecarlo,
            surrogate: surrogate.info,
            band_samples,
            warnings,
        },
        p5,
        p95,
        sensitivity,
        distribution_samples,
    })
}

/// The ride figures' distribution and what is drawn from the same samples.
struct Distribution {
    /// The surrogate's sample points (the sensitivities' inputs).
    points: Vec<Vec<f64>>,
    /// The surrogate's figures at those points.
    figures: Vec<Option<ride::RideFigures>>,
    sampled: ride::SampledRide,
    p5: Vec<f64>,
    p95: Vec<f64>,
    /// The figures the distribution is made of, in sample order.
    samples: Vec<Option<ride::RideFigures>>,
}

/// Realization mode: the distribution, its band and its indices all from
/// the surrogate's samples.
fn realization_distribution(
    s: &crate::config::Scenario,
    ctx: &ride::RideContext,
    surrogate: &surrogate::Surrogate,
    progress: Progress,
) -> Distribution {
    let (points, figures, sampling) = surrogate_samples(s, ctx, surrogate, progress);
    let band_points = points.len().min(ride::BAND_SAMPLES);
    let (p5, p95) = surrogate.band(&points[..band_points]);
    let mut sampled = ctx.summarise(ride::RideSource::Surrogate, &figures);
    sampled.distribution.sampling = Some(sampling);
    let samples = figures.clone();
    Distribution {
        points,
        figures,
        sampled,
        p5,
        p95,
        samples,
    }
}

/// Process mode: the distribution and band from joint samples of the
/// parameters and the rail noise (each an integration); the figures'
/// indices from the surrogate (which does not hold the rail noise) at as
/// many draws.
fn process_distribution(
    model: &Model,
    result: &StochasticResult,
    ctx: &ride::RideContext,
    surrogate: &surrogate::Surrogate,
    progress: Progress,
) -> Result<Distribution, StochasticError> {
    let (joint, sampling, p5, p95) = joint_samples(model, result, ctx, progress)?;
    let mut sampled = ctx.summarise(ride::RideSource::JointSampling, &joint);
    sampled.distribution.sampling = Some(sampling);
    let points = surrogate.ride_points(model.scenario.ride.seed, 0..joint.len());
    let figures = surrogate.figures(&points);
    Ok(Distribution {
        points,
        figures,
        sampled,
        p5,
        p95,
        samples: joint,
    })
}

/// What the ride verdict warns of: a short window, a weighting distorted
/// near Nyquist, a surrogate that samples too little of the variance.
fn ride_warnings(
    s: &crate::config::Scenario,
    short_window: Option<ride::RideWarning>,
    surrogate: &surrogate::Surrogate,
    basis_terms: usize,
) -> Vec<ride::RideWarning> {
    let mut warnings: Vec<_> = short_window.into_iter().collect();
    if 100.0 > 0.5 / s.solver.dt / 3.0 {
        warnings.push(ride::RideWarning::WeightingNearNyquist { dt: s.solver.dt });
    }
    if surrogate.info.variance_share < recorded::SAMPLED_VARIANCE_SHARE {
        warnings.push(ride::RideWarning::SurrogateShare {
            terms: surrogate.info.terms,
            basis_terms,
            share: surrogate.info.variance_share,
        });
    }
    warnings
}
