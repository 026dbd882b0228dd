//! Statistics of the response over the random car parameters (and, in
//! process mode, the rail noise): polynomial chaos by Galerkin projection,
//! Monte Carlo, and the excitation variance.

pub mod basis;
pub mod checks;
pub mod expansion;
pub mod galerkin;
pub mod montecarlo;
pub mod process;

use crate::config::StatsMode;
use crate::model::{Model, ModelError, observation_accel};
use basis::{Basis, RandomVariable, random_variables};
use expansion::{Expansion, ExpansionInfo};
use galerkin::PceResponse;
use montecarlo::{McResult, MonteCarloError};
use process::{ChaosLoads, NoiseGrid};

#[derive(Debug, thiserror::Error)]
pub enum StochasticError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    MonteCarlo(#[from] MonteCarloError),
    #[error(transparent)]
    Solve(#[from] galerkin::SolveError),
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
    /// Process mode: share of the shoe-force variance the noise chaos keeps.
    pub noise_chaos_capture: Option<f64>,
    /// Order kept, method, truncation estimate.
    pub expansion: ExpansionInfo,
}

/// Run the stochastic analysis of a model. `progress(samples_done)` reports
/// Monte Carlo progress.
pub fn analyse(
    model: &Model,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<StochasticResult, StochasticError> {
    let s = &model.scenario;
    let vars = random_variables(s);
    let dt = s.solver.dt;
    let h = model.observation_height();
    let (chaos, noise): (Option<ChaosLoads>, Option<NoiseGrid>) = match s.stats.mode {
        StatsMode::Realization => (None, None),
        StatsMode::Process => {
            let noise = NoiseGrid::of(model);
            (
                Some(process::chaos_loads(
                    model,
                    &noise,
                    s.stats.noise_chaos_degree,
                )),
                Some(noise),
            )
        }
    };
    let (fx, mt) = match &chaos {
        Some(c) => (&c.mean_force_x, &c.mean_moment),
        None => (&model.excitation.force_x, &model.excitation.moment),
    };
    let Expansion {
        basis,
        response: pce,
        info: expansion,
    } = expansion::expand(model, &vars, fx, mt)?;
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
    let montecarlo = if s.montecarlo.samples > 0 {
        let len = mean.len();
        let response = |i: usize, p: &[f64; crate::config::PARAMETERS]| {
            let car = crate::model::car::CarParameters::from_array(std::array::from_fn(|k| p[k]));
            match &noise {
                None if s.random.shoe_is_random() => {
                    let first = crate::config::FIRST_SHOE_PARAMETER;
                    let [fx, mt] = model.load_with(&model.law_with(p[first], p[first + 1]));
                    observation_accel(&car, &fx, &mt, h, model.scheme, dt)
                }
                None => observation_accel(
                    &car,
                    &model.excitation.force_x,
                    &model.excitation.moment,
                    h,
                    model.scheme,
                    dt,
                ),
                Some(grid) => {
                    let field = grid.sample(s.rail.seed, 1 + i as u64);
                    let (fx, mt) = process::noisy_load(model, grid, &field);
                    observation_accel(&car, &fx, &mt, h, model.scheme, dt)
                }
            }
        };
        Some(montecarlo::run(
            s.montecarlo.samples,
            len,
            s.montecarlo.seed,
            s.parameter_means(),
            &vars,
            response,
            progress,
        )?)
    } else {
        None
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
