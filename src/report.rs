//! The run's results as one serde structure: the `--report` JSON
//! (`schemas/report.schema.json`) and the summary table printed by the CLI.
//! Field names are a public interface.

use crate::config::{Scenario, value_name};
use crate::model::{Model, Response};
use crate::stochastic::ride::RideQuality;
use crate::stochastic::sensitivity::Sensitivity;
use crate::stochastic::{Agreement, StochasticResult, Verdict};
use serde::Serialize;

/// Everything a run reports.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// elevib version that produced the report.
    pub elevib_version: String,
    /// The fully resolved scenario.
    pub scenario: Scenario,
    pub shoe: ShoeSummary,
    /// Undamped natural frequencies at the mean parameters (Hz).
    pub natural_frequencies_hz: [f64; 2],
    pub random_variables: Vec<VariableSummary>,
    pub basis: BasisSummary,
    pub rail: RailSection,
    pub response: ResponseSection,
    /// Mean, SD and CV at ten equal instants of the run (the paper's Table 1).
    pub instants: Vec<InstantRow>,
    pub peaks: Peaks,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub montecarlo: Option<MonteCarloSection>,
    /// Process mode: share of the shoe-force variance kept by the noise chaos.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_chaos_capture: Option<f64>,
    /// The order kept, the method and the truncation estimate.
    pub expansion: crate::stochastic::expansion::ExpansionInfo,
    /// How the expansion's linear systems were solved.
    pub solver: crate::stochastic::solve::SolverReport,
    /// Ride-quality figures at the mean parameters and their distribution.
    pub ride: RideQuality,
    /// Sobol indices per step, averaged over the ride window, of the ride figures.
    pub sensitivity: Sensitivity,
    /// What to watch in this run's numbers (e.g. a step too coarse for the car's modes).
    pub warnings: Vec<InputWarning>,
    /// A measured ride held against the prediction (`analyse --ride`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<crate::measured::comparison::MeasuredComparison>,
    /// The random parameters updated by the measured ride (`calibrate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<crate::calibrate::Calibration>,
}

/// Steps per period of the car's fastest mode below which a run warns:
/// Wilson-θ's period error is ≈ 1 % at 20 steps a period.
pub(crate) const MIN_STEPS_PER_PERIOD: f64 = 20.0;

/// `x` rounded down to two significant figures, as text (0.04653 → "0.046").
fn two_figures_down(x: f64) -> String {
    let decimals = (1.0 - x.log10().floor()).max(0.0) as usize;
    let scale = 10f64.powi(decimals as i32);
    format!("{:.*}", decimals, (x * scale).floor() / scale)
}

/// What a run's inputs warn of.
#[derive(Debug, Clone, PartialEq)]
pub enum InputWarning {
    /// `solver.dt` takes fewer than 20 steps (`MIN_STEPS_PER_PERIOD`) per
    /// period of the car's fastest mode.
    CoarseStep { dt: f64, fastest_hz: f64 },
}

impl std::fmt::Display for InputWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            InputWarning::CoarseStep { dt, fastest_hz } => write!(
                f,
                "solver.dt = {} s is {:.1} steps per period of the car's {:.3} Hz mode; below {} \
                 the integration's phase error grows (lower solver.dt to {} s or less)",
                crate::text::num(dt),
                1.0 / (fastest_hz * dt),
                fastest_hz,
                MIN_STEPS_PER_PERIOD,
                two_figures_down(1.0 / (fastest_hz * MIN_STEPS_PER_PERIOD))
            ),
        }
    }
}

crate::text::serialize_as_text!(InputWarning);

/// The warnings of a run's inputs.
fn input_warnings(model: &Model) -> Vec<InputWarning> {
    let f = model.car.natural_frequencies_hz();
    let fastest_hz = f[0].max(f[1]);
    let dt = model.scenario.solver.dt;
    let mut out = Vec::new();
    if 1.0 / (fastest_hz * dt) < MIN_STEPS_PER_PERIOD {
        out.push(InputWarning::CoarseStep { dt, fastest_hz });
    }
    out
}

#[derive(Debug, Clone, Serialize)]
pub struct ShoeSummary {
    /// Rubber coefficient A (N/m²).
    pub a_coefficient: f64,
    /// Slope of the fitted linear law (N/m).
    pub k_lin: f64,
    /// Upper end of the linear fit (mm).
    pub z_fit_mm: f64,
}

/// A random variable as the report and `/run/config` describe it.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct VariableSummary {
    pub name: String,
    pub distribution: String,
    pub mean: f64,
    pub sd: f64,
}

/// The summaries of a run's random variables.
pub(crate) fn variable_summaries(
    s: &Scenario,
    vars: &[crate::stochastic::basis::RandomVariable],
) -> Vec<VariableSummary> {
    vars.iter()
        .map(|v| VariableSummary {
            name: v.name().to_string(),
            distribution: value_name(&s.random.of(v.parameter).dist),
            mean: v.mean,
            sd: v.sd,
        })
        .collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct BasisSummary {
    pub kind: String,
    pub order: usize,
    pub terms: usize,
    /// Multi-indices in coefficient order.
    pub indices: Vec<Vec<usize>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RailSection {
    /// Profile sample heights (m).
    pub position_m: Vec<f64>,
    /// Profile samples (mm); process mode: the deterministic part.
    pub deviation_mm: Vec<f64>,
}

/// Observation-point acceleration (m/s²) at every time step.
#[derive(Debug, Clone, Serialize)]
pub struct ResponseSection {
    /// Time (s).
    pub t: Vec<f64>,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub sd_param: Vec<f64>,
    pub sd_exc: Vec<f64>,
    /// Response of the car at its mean parameters (m/s²).
    pub at_mean_parameters: Vec<f64>,
    /// Means of ẍ (m/s²) and θ̈ (rad/s²).
    pub mean_xdd: Vec<f64>,
    pub mean_thetadd: Vec<f64>,
    /// Mean and SD over the car parameters of the lateral displacement (m)
    /// and rotation (rad) of the centroid.
    pub mean_x: Vec<f64>,
    pub sd_x: Vec<f64>,
    pub mean_theta: Vec<f64>,
    pub sd_theta: Vec<f64>,
    /// Nearest-rank P5 and P95 of the acceleration per step (m/s²), from
    /// `ride.band_samples` samples.
    pub p5: Vec<f64>,
    pub p95: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct InstantRow {
    pub t: f64,
    pub at_mean_parameters: f64,
    pub mean: f64,
    pub sd: f64,
    /// SD / |mean|.
    pub cv: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Peaks {
    pub max_abs_mean: f64,
    pub max_sd: f64,
    pub rms_mean: f64,
    pub max_abs_at_mean_parameters: f64,
    pub rms_at_mean_parameters: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct MonteCarloSection {
    pub samples: usize,
    pub seed: u64,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub se_mean: Vec<f64>,
    pub se_sd: Vec<f64>,
    pub agreement: Agreement,
}

pub mod measured;

/// Run the stochastic analysis of a model and assemble its report.
pub fn run(
    model: &Model,
    progress: crate::progress::Progress,
) -> Result<(StochasticResult, Report), crate::stochastic::StochasticError> {
    run_keeping_samples(model, progress).map(|(result, report, _)| (result, report))
}

type RunWithSamples = (
    StochasticResult,
    Report,
    Vec<Option<crate::stochastic::ride::RideFigures>>,
);

/// [`run`], with the figures of the ride distribution's samples.
pub(crate) fn run_keeping_samples(
    model: &Model,
    progress: crate::progress::Progress,
) -> Result<RunWithSamples, crate::stochastic::StochasticError> {
    let deterministic = model.deterministic_response()?;
    let result = crate::stochastic::response(model, progress)?;
    let mut verdict = crate::stochastic::judge(model, &deterministic.accel, &result, progress)?;
    let samples = std::mem::take(&mut verdict.distribution_samples);
    let report = Report::new(model, &deterministic, &result, verdict);
    Ok((result, report, samples))
}

/// Indices of ten equal instants `duration·k/10`, k = 1…10.
pub(crate) fn instant_indices(steps: usize) -> Vec<usize> {
    (1..=10).map(|k| (k * steps + 5) / 10).collect()
}

/// SD/|mean|, finite: 0 where the SD is 0, huge (not ∞) where the mean is 0.
pub(crate) fn coefficient_of_variation(sd: f64, mean: f64) -> f64 {
    if sd == 0.0 {
        0.0
    } else {
        (sd / mean.abs().max(f64::MIN_POSITIVE)).min(f64::MAX)
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

impl Report {
    /// The report's fields gathered from the result in the order of the schema.
    pub fn new(
        model: &Model,
        deterministic: &Response,
        result: &StochasticResult,
        verdict: Verdict,
    ) -> Self {
        let t = &model.excitation.t;
        let s = &model.scenario;
        Report {
            elevib_version: crate::VERSION.to_string(),
            scenario: s.scenario().clone(),
            shoe: ShoeSummary {
                a_coefficient: model.law.hertz.a,
                k_lin: model.law.k_lin,
                z_fit_mm: model.law.z_fit * 1e3,
            },
            natural_frequencies_hz: model.car.natural_frequencies_hz(),
            random_variables: variable_summaries(s, &result.variables),
            basis: BasisSummary {
                kind: value_name(&result.basis.kind),
                order: result.basis.order,
                terms: result.basis.len(),
                indices: result.basis.indices.clone(),
            },
            rail: RailSection {
                position_m: model.rail.position_m.clone(),
                deviation_mm: model.rail.deviation_mm.clone(),
            },
            peaks: Peaks::of(deterministic, result),
            response: ResponseSection::of(t, deterministic, result, verdict.p5, verdict.p95),
            instants: instant_rows(t, deterministic, result),
            montecarlo: result.montecarlo.as_ref().map(|mc| MonteCarloSection {
                samples: mc.samples,
                seed: s.montecarlo.seed,
                mean: mc.mean.clone(),
                sd: mc.sd.clone(),
                se_mean: mc.se_mean.clone(),
                se_sd: mc.se_sd.clone(),
                agreement: result.agreement().expect("MC ran"),
            }),
            noise_chaos_capture: result.noise_chaos_capture,
            expansion: result.expansion.clone(),
            solver: result
                .pce
                .solver_report
                .clone()
                .expect("every expansion path reports its solver"),
            ride: verdict.ride,
            sensitivity: verdict.sensitivity,
            warnings: input_warnings(model),
            measured: None,
            calibration: None,
        }
    }
}

/// The response at the ten instants of the summary table.
fn instant_rows(t: &[f64], deterministic: &Response, result: &StochasticResult) -> Vec<InstantRow> {
    instant_indices(t.len() - 1)
        .into_iter()
        .map(|i| InstantRow {
            t: t[i],
            at_mean_parameters: deterministic.accel[i],
            mean: result.mean[i],
            sd: result.sd[i],
            cv: coefficient_of_variation(result.sd[i], result.mean[i]),
        })
        .collect()
}

impl Peaks {
    fn of(deterministic: &Response, result: &StochasticResult) -> Self {
        Peaks {
            max_abs_mean: max_abs(&result.mean),
            max_sd: max_abs(&result.sd),
            rms_mean: rms(&result.mean),
            max_abs_at_mean_parameters: max_abs(&deterministic.accel),
            rms_at_mean_parameters: rms(&deterministic.accel),
        }
    }
}

impl ResponseSection {
    fn of(
        t: &[f64],
        deterministic: &Response,
        result: &StochasticResult,
        p5: Vec<f64>,
        p95: Vec<f64>,
    ) -> Self {
        ResponseSection {
            t: t.to_vec(),
            mean: result.mean.clone(),
            sd: result.sd.clone(),
            sd_param: result.sd_param.clone(),
            sd_exc: result.sd_exc.clone(),
            at_mean_parameters: deterministic.accel.clone(),
            mean_xdd: result.mean_xdd.clone(),
            mean_thetadd: result.mean_thetadd.clone(),
            mean_x: result.pce.x.mean.clone(),
            sd_x: result.pce.x.sd.clone(),
            mean_theta: result.pce.theta.mean.clone(),
            sd_theta: result.pce.theta.sd.clone(),
            p5,
            p95,
        }
    }
}
