//! A run with a measured ride held against its prediction: the report's
//! `measured` and its words.

use super::{Report, run_keeping_samples};
use crate::model::Model;
use crate::stochastic::StochasticResult;

/// A run that failed: in the analysis, or holding a measured ride against it.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Stochastic(#[from] crate::stochastic::StochasticError),
    #[error(transparent)]
    Measured(#[from] crate::measured::comparison::ComparisonError),
}

/// A measured ride to hold a run against, and how to align it.
#[derive(Debug, Clone, Copy)]
pub struct MeasuredInput<'a> {
    pub ride: &'a crate::measured::MeasuredRide,
    pub alignment: crate::measured::comparison::Alignment,
}

/// `run`, and the measured ride held against the prediction (the
/// report's `measured`).
pub fn run_with_ride(
    model: &Model,
    measured: Option<MeasuredInput>,
    progress: crate::progress::Progress,
) -> Result<(StochasticResult, Report), RunError> {
    let (result, mut report, samples) = run_keeping_samples(model, progress)?;
    if let Some(input) = measured {
        report.measured = Some(compare_measured(model, &report, &samples, input)?);
    }
    Ok((result, report))
}

impl Report {
    /// The measured ride against the prediction in words (empty without one).
    pub fn measured_lines(&self) -> Vec<String> {
        let Some(m) = &self.measured else {
            return Vec::new();
        };
        let d = &self.ride.distribution;
        let (max, a95) = match self.ride.weighting {
            crate::config::RideWeighting::Wd => (&d.max_pkpk, &d.a95_pkpk),
            crate::config::RideWeighting::None => (&d.max_pkpk_unweighted, &d.a95_pkpk_unweighted),
        };
        m.describe(self.ride.weighting, max, a95)
    }
}

fn compare_measured(
    model: &Model,
    report: &Report,
    samples: &[Option<crate::stochastic::ride::RideFigures>],
    input: MeasuredInput,
) -> Result<crate::measured::comparison::MeasuredComparison, RunError> {
    use crate::config::RideWeighting;
    let s = &model.scenario;
    let ctx = crate::stochastic::ride::RideContext::of(s);
    let d = &report.ride.distribution;
    let (max_spread, a95_spread) = match s.ride.weighting {
        RideWeighting::Wd => (d.max_pkpk, d.a95_pkpk),
        RideWeighting::None => (d.max_pkpk_unweighted, d.a95_pkpk_unweighted),
    };
    let r = &report.response;
    let prediction = crate::measured::comparison::Prediction {
        t: &r.t,
        dt: s.solver.dt,
        mean: &r.mean,
        sd: &r.sd,
        p5: &r.p5,
        p95: &r.p95,
        window: (ctx.first, ctx.last),
        weighting: s.ride.weighting,
        samples,
        max_spread,
        a95_spread,
    };
    Ok(crate::measured::comparison::compare(
        &prediction,
        input.ride,
        s.measured.axis.into(),
        input.alignment,
    )?)
}
