//! `/calibration/posterior`: what `calibrate` found, once at the end of
//! its run file.

use super::Topic;
use serde::{Deserialize, Serialize};

pub(crate) const CALIBRATION_POSTERIOR: Topic = Topic {
    topic: "/calibration/posterior",
    schema_name: "elevib.CalibrationPosterior",
    schema: include_str!("../../schemas/calibration-posterior.schema.json"),
};

/// `/calibration/posterior`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CalibrationPosteriorMsg {
    pub parameters: Vec<String>,
    pub units: Vec<String>,
    pub prior_mean: Vec<f64>,
    pub prior_sd: Vec<f64>,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub q05: Vec<f64>,
    pub q50: Vec<f64>,
    pub q95: Vec<f64>,
    pub rhat: Vec<f64>,
    pub ess: Vec<f64>,
    pub sigma_mg: f64,
    pub lag_s: f64,
    pub lag_sd_s: f64,
    pub acceptance: f64,
    pub draws: u64,
    pub predictive_p5: f64,
    pub predictive_p50: f64,
    pub predictive_p95: f64,
    pub exceedance: f64,
    pub exceedance_ci95: Vec<f64>,
    pub surrogate_relative_rms: f64,
    pub lag1_autocorrelation: f64,
    pub passes: u64,
    pub verdict: Vec<String>,
}

impl CalibrationPosteriorMsg {
    pub fn of(c: &crate::calibrate::Calibration) -> Self {
        let each = |f: fn(&crate::calibrate::ParameterPosterior) -> f64| {
            c.parameters.iter().map(f).collect::<Vec<f64>>()
        };
        let by_name = |m: &std::collections::BTreeMap<String, f64>| {
            c.parameters
                .iter()
                .map(|p| m[&p.name])
                .collect::<Vec<f64>>()
        };
        Self {
            parameters: c.parameters.iter().map(|p| p.name.clone()).collect(),
            units: c.parameters.iter().map(|p| p.unit.clone()).collect(),
            prior_mean: each(|p| p.prior.mean),
            prior_sd: each(|p| p.prior.sd),
            mean: each(|p| p.posterior.mean),
            sd: each(|p| p.posterior.sd),
            q05: each(|p| p.posterior.q05),
            q50: each(|p| p.posterior.q50),
            q95: each(|p| p.posterior.q95),
            rhat: by_name(&c.diagnostics.rhat),
            ess: by_name(&c.diagnostics.ess),
            sigma_mg: c.sigma_mg.mean,
            lag_s: c.lag_s.mean,
            lag_sd_s: c.lag_s.sd,
            acceptance: c.diagnostics.acceptance,
            draws: c.diagnostics.draws as u64,
            predictive_p5: c.predictive.max_pkpk.q05,
            predictive_p50: c.predictive.max_pkpk.q50,
            predictive_p95: c.predictive.max_pkpk.q95,
            exceedance: c.predictive.exceedance.probability,
            exceedance_ci95: c.predictive.exceedance.ci95.to_vec(),
            surrogate_relative_rms: c.surrogate_check.relative_rms,
            lag1_autocorrelation: c.lag1_autocorrelation,
            passes: c.passes.len() as u64,
            verdict: c.describe(),
        }
    }
}
