//! The expansion each pass of the refinement samples (docs/calibration.md):
//! the run's own first, then expansions re-centred on the posterior and
//! projected from deterministic runs at their Gauss nodes, each run at its
//! node's own parameters — the shoes' stations included. The run's Galerkin
//! expansion reads the rail at its centre's stations (docs/model.md §4);
//! across a posterior a fraction of a millimetre wide in l1 or l2 the
//! difference is what the likelihood sees, so the re-centred surrogate is
//! fitted to the model itself.

use super::error::CalibrationError;
use super::posterior::TraceSurrogate;
use crate::config::{BasisKind, Parameter, Scenario};
use crate::model::Model;
use crate::model::rail::RailProfile;
use crate::stochastic::StochasticResult;
use crate::stochastic::basis::{Basis, RandomVariable, random_variables};
use crate::stochastic::expansion::{
    NodeState, collocation_nodes, collocation_rule, project_runs, run_states,
};
use crate::stochastic::solve::PceResponse;

/// Most deterministic runs a re-centred projection takes: above it the
/// order is lowered (to 1 at the least).
pub(crate) const MAX_PROJECTION_RUNS: usize = crate::stochastic::expansion::MAX_COLLOCATION_NODES;

/// A pass's expansion of the acceleration over the calibrated parameters.
#[derive(Debug, Clone)]
pub(crate) struct PassExpansion {
    /// The scenario centred where the expansion is.
    pub model: Model,
    pub basis: Basis,
    pub variables: Vec<RandomVariable>,
    pub pce: PceResponse,
    /// Deterministic runs it was projected from (0: the run's own).
    pub runs: usize,
}

impl PassExpansion {
    /// The run's own expansion (the prior's).
    pub fn of_run(model: &Model, result: &StochasticResult) -> Self {
        Self {
            model: model.clone(),
            basis: result.basis.clone(),
            variables: result.variables.clone(),
            pce: result.pce.clone(),
            runs: 0,
        }
    }

    /// The surrogate the pass samples: of the run's own expansion, its
    /// terms of total degree ≤ its order only (a tensor basis's higher
    /// cross terms — 729 − 28 of them for six variables at order 2 — cost
    /// in every evaluation, while the first pass only finds where the
    /// posterior is); of a projection, every term.
    pub fn surrogate(&self) -> TraceSurrogate {
        let all = TraceSurrogate::new(
            &self.basis,
            &self.variables,
            &self.pce,
            self.model.scenario.solver.dt,
        );
        match self.runs {
            0 => all.within_total_degree(self.basis.order),
            _ => all,
        }
    }

    /// The expansion of `centred` (the calibrated parameters normal at
    /// their re-centred means and SDs) in the total-degree basis of `order`,
    /// projected from deterministic runs on the tensor Gauss rule of
    /// order + 1 points per variable (the order lowered until the runs are
    /// at most [`MAX_PROJECTION_RUNS`]).
    pub fn projected(
        centred: &Scenario,
        rail: Option<&RailProfile>,
        parameters: &[Parameter],
        order: usize,
        progress: crate::progress::Progress,
    ) -> Result<Self, CalibrationError> {
        let model = built(centred, rail)?;
        let variables = random_variables(&model.scenario);
        debug_assert!(
            variables
                .iter()
                .map(|v| v.parameter)
                .eq(parameters.iter().copied())
        );
        let mut order = order.max(1);
        while order > 1 && collocation_nodes(variables.len(), order) > MAX_PROJECTION_RUNS {
            order -= 1;
        }
        let families = variables.iter().map(|v| v.family).collect();
        let basis = Basis::new(families, order, BasisKind::Total);
        let rule = collocation_rule(&variables, &basis);
        let run = |xi: &[f64]| -> Result<Vec<NodeState>, CalibrationError> {
            let values: Vec<f64> = variables.iter().zip(xi).map(|(v, &x)| v.value(x)).collect();
            let node = built(&at_values(&model.scenario, parameters, &values), rail)?;
            let scheme = (node.scheme, node.scenario.solver.dt);
            run_states(
                &node.car,
                &node.excitation.load,
                scheme,
                node.observation_height(),
            )
            .map_err(|e| CalibrationError::Stochastic(e.into()))
        };
        let report = |(done, total): (usize, usize)| {
            progress(crate::progress::Stage {
                label: "expansion",
                done: done as u64,
                total: total as u64,
            })
        };
        let steps = model.excitation.load.steps();
        let pce = project_runs(&basis, &rule, steps, &run, &report)?;
        pce.check_finite(model.scenario.solver.dt)
            .map_err(|e| CalibrationError::Stochastic(e.into()))?;
        Ok(Self {
            model,
            basis,
            variables,
            pce,
            runs: rule.len(),
        })
    }
}

/// A scenario's model on the run's rail (`None`: its generated one).
fn built(s: &Scenario, rail: Option<&RailProfile>) -> Result<Model, CalibrationError> {
    let validated = s
        .validate()
        .map_err(|e| CalibrationError::Recentred(e.to_string()))?;
    Model::build(&validated, rail).map_err(|e| CalibrationError::Recentred(e.to_string()))
}

/// The scenario at fixed parameter values.
pub(crate) fn at_values(s: &Scenario, parameters: &[Parameter], values: &[f64]) -> Scenario {
    let mut out = s.clone();
    for (&p, &v) in parameters.iter().zip(values) {
        out.set_mean(p, v);
    }
    out
}

/// The car-floor acceleration of a deterministic run of `model`'s scenario
/// at `values`, every step.
pub(crate) fn exact_trace(
    model: &Model,
    rail: Option<&RailProfile>,
    parameters: &[Parameter],
    values: &[f64],
) -> Result<Vec<f64>, CalibrationError> {
    let exact = built(&at_values(&model.scenario, parameters, values), rail)?;
    Ok(exact
        .deterministic_response()
        .map_err(|e| CalibrationError::Stochastic(e.into()))?
        .accel)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Relative RMS of `a` against `b`.
    fn relative_rms(a: &[f64], b: &[f64]) -> f64 {
        let err: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        let size: f64 = b.iter().map(|y| y * y).sum();
        (err / size).sqrt()
    }

    /// A draw 1.5 SDs from the centre in l1 (no node of the rule there)
    /// moves the upper shoes' station by 1.5 mm: the projection of
    /// deterministic runs follows the model there, the run's Galerkin
    /// expansion (stations at the centre's l1) does not.
    #[test]
    fn the_projection_follows_the_stations_where_galerkin_cannot() {
        let s = Scenario::default()
            .with_overrides(&[
                "motion.duration=3".to_string(),
                "random.l2.cv=0".to_string(),
                format!("random.l1.cv={}", 1e-3 / 1.6),
            ])
            .unwrap();
        let validated = s.validate().unwrap();
        let model = Model::build(&validated, None).unwrap();
        let parameters: Vec<Parameter> = random_variables(&model.scenario)
            .iter()
            .map(|v| v.parameter)
            .collect();
        assert_eq!(parameters, [Parameter::UpperArm]);
        let projected =
            PassExpansion::projected(&s, None, &parameters, 2, &crate::progress::silent).unwrap();
        assert_eq!(projected.runs, 3);
        let run = crate::stochastic::response(&model, &crate::progress::silent).unwrap();
        let galerkin = PassExpansion::of_run(&model, &run);
        let at = [1.6 + 1.5e-3];
        let exact = exact_trace(&model, None, &parameters, &at).unwrap();
        let steps = (0, exact.len() - 1);
        let off = |e: &PassExpansion| relative_rms(&e.surrogate().trace(&at, steps), &exact);
        let (projection, own) = (off(&projected), off(&galerkin));
        eprintln!("relative RMS at l1 + 1.5 mm: projection {projection:.2e}, Galerkin {own:.2e}");
        // a fifth of 4 mm/s² of meter noise on this 0.1 m/s² ride is 8e-3;
        // the order-2 projection's error is its third-order remainder
        assert!(projection < 1e-4, "{projection}");
        assert!(own > 10.0 * projection, "{own} vs {projection}");
    }

    /// Of the first pass's surrogate: a tensor basis cut to total degree 0 is
    /// the expansion's mean, whatever the parameters; to its own order it keeps
    /// the C(d + p, p) total-degree terms.
    #[test]
    fn the_first_pass_keeps_the_total_degree_terms() {
        let s = Scenario::default()
            .with_overrides(&[
                "motion.duration=1".to_string(),
                "random.l1.cv=0".to_string(),
                "random.l2.cv=0".to_string(),
                "random.k.cv=0.1".to_string(),
                "random.c.cv=0.2".to_string(),
                "pce.basis=tensor".to_string(),
                "pce.order=3".to_string(),
            ])
            .unwrap();
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let run = crate::stochastic::response(&model, &crate::progress::silent).unwrap();
        assert_eq!(run.basis.len(), 16);
        let first = PassExpansion::of_run(&model, &run);
        let all = TraceSurrogate::new(&first.basis, &first.variables, &first.pce, 1e-3);
        let steps = (0, run.mean.len() - 1);
        let mean = all.within_total_degree(0).trace(&[9_000.0, 80.0], steps);
        assert_eq!(mean, run.mean);
        assert_eq!(first.surrogate().terms(), 10);
    }
}
