//! The expansion of a run: its order (fixed, or the lowest that meets
//! `pce.tolerance`), its method (Galerkin projection or collocation), the
//! projection of a load that depends on ξ (random shoe parameters), and the
//! truncation estimate every run reports (docs/model.md §10).
//!
//! The estimate compares the SD at order p with the SD at order p + 1:
//! `e_p = max_t |SD_{p+1}(t) − SD_p(t)| / max_t SD_{p+1}(t)`. Where one more
//! order cannot be solved (too many terms, beyond the largest order, or a
//! mass no longer definite there) the indicator is the SD carried by the
//! highest-degree terms, `max_t √(Σ_top a_α²) / max_t SD_p`.

use super::basis::{Basis, RandomVariable};
use super::galerkin::extended_system;
use super::process::parameter_rule;
use super::recorded::{CoefficientHistory, TermMasks, recorded_terms, sampled_terms};
use super::solve::{
    Assembly, BlockLoad, PceResponse, SolveError, SolverReport, solve_with_reporting,
};
use crate::config::{Enters, MAX_BASIS_TERMS, MAX_ORDER, ParameterValues, PceMethod, PceOrder};
use crate::model::car::CarParameters;
use crate::model::{GeneralizedLoad, Model, for_each_step};
use crate::progress::{Progress, Stage};
pub use crate::validate::sizes::{MAX_COLLOCATION_NODES, basis_size, collocation_nodes};
use rayon::prelude::*;
use serde::Serialize;

/// Above this many terms at order p + 1 the estimate uses the indicator
/// (a second solve would cost more than the run itself).
pub(crate) const ONE_MORE_ORDER_MAX_TERMS: usize = 2000;

/// One order tried and the change of the SD to the next order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderTried {
    pub order: usize,
    pub change: f64,
}

/// What the report says of the expansion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExpansionInfo {
    pub method: PceMethod,
    pub order: usize,
    /// The order asked for: a number or `"auto"`.
    pub order_requested: PceOrder,
    pub tolerance: f64,
    /// e_p (or the indicator), a fraction of the peak SD.
    pub truncation_estimate: f64,
    /// Where the estimate peaks (s).
    pub truncation_estimate_t: f64,
    pub estimator: TruncationEstimator,
    pub orders_tried: Vec<OrderTried>,
    /// Gauss points that project the shoe-dependent load (Galerkin) or
    /// deterministic runs (collocation); 0 when not used.
    pub quadrature_points: usize,
    pub warning: Option<TruncationWarning>,
}

/// How the truncation estimate was made (docs/model.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TruncationEstimator {
    /// The SD's change to the next order.
    OneMoreOrder,
    /// The share of the variance in the highest-degree terms (the next
    /// order was too large to solve).
    HighestDegreeShare,
}

/// The expansion's truncation estimate above `pce.tolerance`.
#[derive(Debug, Clone, PartialEq)]
pub struct TruncationWarning {
    /// The estimate, a fraction of the peak SD, and where it peaks (s).
    pub estimate: f64,
    pub at: f64,
    /// The order kept.
    pub order: usize,
    /// `pce.order = auto` stopped at `pce.max_order` (else a fixed order).
    pub auto_stopped_at_max: Option<usize>,
    pub tolerance: f64,
}

impl std::fmt::Display for TruncationWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the SD may be off by about {:.1} % after t = {:.2} s; ",
            100.0 * self.estimate,
            self.at
        )?;
        match self.auto_stopped_at_max {
            Some(max_order) => write!(
                f,
                "pce.order = auto stopped at order {} (pce.max_order = {max_order}) without meeting \
                 pce.tolerance = {}; raise pce.max_order or the tolerance",
                self.order,
                crate::text::num(self.tolerance)
            ),
            None => write!(f, "use pce.order ≥ {} or pce.order=auto", self.order + 1),
        }
    }
}

crate::text::serialize_as_text!(TruncationWarning);

/// The expansion a run keeps.
#[derive(Debug, Clone)]
pub struct Expansion {
    pub basis: Basis,
    pub response: PceResponse,
    pub info: ExpansionInfo,
}

fn method_ok(model: &Model, vars: &[RandomVariable], order: usize) -> bool {
    let s = &model.scenario;
    let terms = basis_size(vars.len(), order, s.pce.basis);
    order <= MAX_ORDER
        && terms <= MAX_BASIS_TERMS
        && crate::validate::expansion::definite_at(s, order).is_ok()
        && (s.pce.method == PceMethod::Galerkin
            || collocation_nodes(vars.len(), order) <= MAX_COLLOCATION_NODES)
}

/// The expansion at one order, by the scenario's method.
pub fn solve_order(
    model: &Model,
    vars: &[RandomVariable],
    load: &GeneralizedLoad,
    order: usize,
) -> Result<(Basis, PceResponse, usize), SolveError> {
    solve_order_reporting(model, vars, load, order, &crate::progress::silent)
}

/// [`solve_order`], reporting its steps (Galerkin) or deterministic runs
/// (collocation) as the stage "expansion".
pub(crate) fn solve_order_reporting(
    model: &Model,
    vars: &[RandomVariable],
    load: &GeneralizedLoad,
    order: usize,
    progress: Progress,
) -> Result<(Basis, PceResponse, usize), SolveError> {
    let s = &model.scenario;
    let report = |(done, total): (usize, usize)| {
        progress(Stage {
            label: "expansion",
            done: done as u64,
            total: total as u64,
        })
    };
    match s.pce.method {
        PceMethod::Galerkin => {
            let system = extended_system(&s.parameter_means(), vars, &s.pce, order);
            let (loads, points) = if s.random.shoe_is_random() {
                project_shoe_load(model, vars, &system.basis)
            } else {
                (
                    vec![BlockLoad {
                        block: 0,
                        load: load.clone(),
                    }],
                    0,
                )
            };
            let h = model.observation_height();
            let mut r = solve_with_reporting(
                &system,
                &loads,
                h,
                s.solver.dt,
                model.scheme,
                Assembly::Auto,
                &report,
            )?;
            r.solver_report = Some(SolverReport {
                path: if r.solver.solves > 0 { "pcg" } else { "dense" }.into(),
                iterations_mean: r.solver.mean_iterations,
                iterations_max: r.solver.max_iterations,
                worst_residual: r.solver.worst_residual,
                preconditioner: if r.solver.solves > 0 {
                    r.solver.preconditioner
                } else {
                    crate::integrate::Preconditioning::None
                },
                fallbacks: r.solver.fallbacks,
            });
            Ok((system.basis, r, points))
        }
        PceMethod::Collocation => {
            let basis = Basis::new(vars.iter().map(|v| v.family).collect(), order, s.pce.basis);
            let (r, nodes) = collocate_reporting(model, vars, &basis, load, &report)?;
            Ok((basis, r, nodes))
        }
    }
}

/// Every parameter's value at the standard variables `xi` (means elsewhere).
pub(crate) fn parameters_at(model: &Model, vars: &[RandomVariable], xi: &[f64]) -> ParameterValues {
    let mut p = model.scenario.parameter_means();
    for (v, &x) in vars.iter().zip(xi) {
        p[v.parameter.index()] = v.value(x);
    }
    p
}

/// `F_α(t) = ⟨F(t, ·) ψ_α⟩` for the α that vary only in the shoe
/// variables, by the tensor Gauss rule of order + 1 points per shoe
/// variable (exact for the polynomial part; with these points Galerkin and
/// collocation take the load identically). Returns the loads and the
/// number of points.
pub(crate) fn project_shoe_load(
    model: &Model,
    vars: &[RandomVariable],
    basis: &Basis,
) -> (Vec<BlockLoad>, usize) {
    let shoe: Vec<usize> = (0..vars.len())
        .filter(|&i| vars[i].parameter.enters() == Enters::ShoeLaw)
        .collect();
    let shoe_vars: Vec<RandomVariable> = shoe.iter().map(|&i| vars[i].clone()).collect();
    let rule = parameter_rule(&shoe_vars, basis.order + 1);
    let blocks: Vec<usize> = (0..basis.len())
        .filter(|&a| {
            basis.indices[a]
                .iter()
                .enumerate()
                .all(|(i, &ai)| ai == 0 || shoe.contains(&i))
        })
        .collect();
    let steps = model.excitation.load.steps();
    let mut loads: Vec<BlockLoad> = blocks
        .iter()
        .map(|&block| BlockLoad {
            block,
            load: GeneralizedLoad::zeros(steps),
        })
        .collect();
    // every node in all variables: the car's at their means
    let nodes: Vec<Vec<f64>> = rule
        .iter()
        .map(|(xi_shoe, _)| {
            let mut xi: Vec<f64> = vars.iter().map(|v| v.family.mean()).collect();
            for (k, &i) in shoe.iter().enumerate() {
                xi[i] = xi_shoe[k];
            }
            xi
        })
        .collect();
    let node_loads: Vec<GeneralizedLoad> = nodes
        .par_iter()
        .map(|xi| {
            let p = parameters_at(model, vars, xi);
            model.load_at(&p)
        })
        .collect();
    for ((xi, (_, w)), node_load) in nodes.iter().zip(&rule).zip(&node_loads) {
        let psi = basis.evaluate(xi);
        for block in &mut loads {
            block.load.add_scaled(w * psi[block.block], node_load);
        }
    }
    (loads, rule.len())
}

/// `w_q ψ_α(ξ_q)` for every α: what a node's value adds to each coefficient.
pub fn projection_weights(basis: &Basis, node: &(Vec<f64>, f64)) -> Vec<f64> {
    let (xi, w) = node;
    basis.evaluate(xi).into_iter().map(|psi| w * psi).collect()
}

/// The collocation rule of a basis: order + 1 Gauss points per variable.
pub fn collocation_rule(vars: &[RandomVariable], basis: &Basis) -> Vec<(Vec<f64>, f64)> {
    parameter_rule(vars, basis.order + 1)
}

/// Nodes computed at once before they are accumulated (bounds memory; the
/// accumulation runs in node order, so results do not depend on threads).
const NODES_IN_FLIGHT: usize = 64;

/// Pseudo-spectral projection: deterministic runs at the tensor Gauss
/// nodes (order + 1 per variable), coefficients
/// `a_α(t) = Σ_q w_q a(t, ξ_q) ψ_α(ξ_q)`.
pub fn collocate(
    model: &Model,
    vars: &[RandomVariable],
    basis: &Basis,
    load: &GeneralizedLoad,
) -> Result<(PceResponse, usize), SolveError> {
    collocate_reporting(model, vars, basis, load, &|_| {})
}

/// The histories of acceleration, displacement and rotation from the
/// coefficient arrays `coeff[q][step · terms + α]` (q = 0, 1, 2 for them).
fn coefficient_histories(
    coeff: &[Vec<f64>],
    steps: usize,
    masks: &TermMasks,
    recorded: &[usize],
) -> [CoefficientHistory; 3] {
    let terms = masks.keep.len();
    let mut histories: [CoefficientHistory; 3] =
        std::array::from_fn(|_| CoefficientHistory::with_capacity(steps, recorded.len()));
    for n in 0..steps {
        let row = |q: usize| &coeff[q][n * terms..(n + 1) * terms];
        let [accel, x, theta] = &mut histories;
        CoefficientHistory::push_step([accel, x, theta], masks, recorded, [row(0), row(1), row(2)]);
    }
    histories
}

/// [`collocate`], reporting `(runs done, runs)` after each batch of nodes.
pub(crate) fn collocate_reporting(
    model: &Model,
    vars: &[RandomVariable],
    basis: &Basis,
    load: &GeneralizedLoad,
    runs_done: &(dyn Fn((usize, usize)) + Sync),
) -> Result<(PceResponse, usize), SolveError> {
    let s = &model.scenario;
    let rule = collocation_rule(vars, basis);
    let h = model.observation_height();
    let run = |xi: &[f64]| -> Result<Vec<NodeState>, SolveError> {
        let p = parameters_at(model, vars, xi);
        let car = CarParameters::from_values(&p);
        let own;
        let node_load = if s.random.shoe_is_random() {
            own = model.load_at(&p);
            &own
        } else {
            load
        };
        Ok(run_states(&car, node_load, (model.scheme, s.solver.dt), h)?)
    };
    let out = project_runs(basis, &rule, load.steps(), &run, runs_done)?;
    out.check_finite(s.solver.dt)?;
    Ok((out, rule.len()))
}

/// What a deterministic run gives a projection at each step: the
/// observation acceleration, x, θ, ẍ and θ̈.
pub(crate) type NodeState = [f64; 5];

/// A node's deterministic run: its [`NodeState`] every step, from ξ.
pub(crate) type NodeRun<'a, E> = dyn Fn(&[f64]) -> Result<Vec<NodeState>, E> + Sync + 'a;

/// Every step's [`NodeState`] of one car under `load`.
pub(crate) fn run_states(
    car: &CarParameters,
    load: &GeneralizedLoad,
    (scheme, dt): (crate::integrate::Scheme, f64),
    h: f64,
) -> Result<Vec<NodeState>, crate::model::ModelError> {
    let mut out = Vec::with_capacity(load.steps());
    for_each_step(car, load, scheme, dt, |st| {
        out.push([st.a[0] - h * st.a[1], st.u[0], st.u[1], st.a[0], st.a[1]])
    })?;
    Ok(out)
}

/// Pseudo-spectral projection of deterministic runs: `run(ξ_q)` at every
/// node of `rule` (`steps` states each), coefficients
/// `a_α(t) = Σ_q w_q a(t, ξ_q) ψ_α(ξ_q)`, accumulated in node order (so
/// the result does not depend on the threads), reporting `(runs done,
/// runs)` after each batch.
pub(crate) fn project_runs<E: Send>(
    basis: &Basis,
    rule: &[(Vec<f64>, f64)],
    steps: usize,
    run: &NodeRun<E>,
    runs_done: &(dyn Fn((usize, usize)) + Sync),
) -> Result<PceResponse, E> {
    let terms = basis.len();
    // coefficient arrays [quantity][step * terms + α]: accel, x, θ, ẍ, θ̈
    let mut coeff = vec![vec![0.0; steps * terms]; 5];
    for (b, batch) in rule.chunks(NODES_IN_FLIGHT).enumerate() {
        let runs: Vec<Vec<NodeState>> = batch
            .par_iter()
            .map(|(xi, _)| run(xi))
            .collect::<Result<_, E>>()?;
        for (node, run) in batch.iter().zip(&runs) {
            let weights = projection_weights(basis, node);
            for (n, values) in run.iter().enumerate().take(steps) {
                for (q, &y) in values.iter().enumerate() {
                    let row = &mut coeff[q][n * terms..(n + 1) * terms];
                    for (c, &wp) in row.iter_mut().zip(&weights) {
                        *c += wp * y;
                    }
                }
            }
        }
        runs_done(((b * NODES_IN_FLIGHT + batch.len()), rule.len()));
    }
    let recorded = recorded_terms(basis);
    let sampled = sampled_terms(basis, steps);
    let masks = TermMasks::new(basis, &recorded);
    let [accel, x, theta] = coefficient_histories(&coeff, steps, &masks, &recorded);
    let accel_sampled = sampled_history(&coeff[0], terms, &sampled, &recorded);
    Ok(PceResponse {
        terms,
        accel,
        x,
        theta,
        mean_xdd: (0..steps).map(|n| coeff[3][n * terms]).collect(),
        mean_thetadd: (0..steps).map(|n| coeff[4][n * terms]).collect(),
        recorded,
        sampled,
        accel_sampled,
        solver: Default::default(),
        solver_report: Some(SolverReport {
            path: "collocation".into(),
            iterations_mean: 0.0,
            iterations_max: 0,
            worst_residual: 0.0,
            preconditioner: crate::integrate::Preconditioning::None,
            fallbacks: 0,
        }),
    })
}

/// The acceleration coefficients `[step][k]` of the `sampled` terms from
/// every term's, `all[step · terms + α]`; empty when they are the
/// recorded ones (whose history serves).
fn sampled_history(all: &[f64], terms: usize, sampled: &[usize], recorded: &[usize]) -> Vec<f64> {
    if sampled == recorded {
        return Vec::new();
    }
    all.chunks_exact(terms)
        .flat_map(|row| sampled.iter().map(move |&a| row[a]))
        .collect()
}

/// `max_t |SD_b − SD_a| / max_t SD_b` and where it peaks.
pub fn sd_change(a: &[f64], b: &[f64], dt: f64) -> (f64, f64) {
    relative_peak(a.iter().zip(b).map(|(x, y)| (x - y).abs()), b, dt)
}

/// The indicator of a basis too large to solve at one more order:
/// `max_t top(t) / (2·SD(t)) / max_t SD`, the change of the SD if a next
/// shell of terms carried as much variance as the highest-degree shell
/// (`top`) does now (ΔSD ≈ ΔVar / 2SD). While the coefficients decay with
/// degree it exceeds the true change; measured 1–4× e_p (docs/model.md §10).
pub fn highest_degree_share(h: &CoefficientHistory, dt: f64) -> (f64, f64) {
    let change = h
        .top_energy
        .iter()
        .zip(&h.sd)
        .map(|(e, sd)| if *sd > 0.0 { e / (2.0 * sd) } else { 0.0 });
    relative_peak(change, &h.sd, dt)
}

/// The largest of `values` relative to the largest SD, and its time.
fn relative_peak(values: impl Iterator<Item = f64>, sd: &[f64], dt: f64) -> (f64, f64) {
    let peak = sd.iter().fold(0.0f64, |m, v| m.max(*v));
    let (k, worst) = values.enumerate().fold(
        (0, 0.0f64),
        |(km, m), (k, d)| if d > m { (k, d) } else { (km, m) },
    );
    if peak > 0.0 {
        (worst / peak, k as f64 * dt)
    } else {
        (0.0, 0.0)
    }
}

/// Whether order p + 1 can be solved as cheaply as the estimate should be.
fn one_more_order_affordable(model: &Model, vars: &[RandomVariable], order: usize) -> bool {
    method_ok(model, vars, order + 1)
        && basis_size(vars.len(), order + 1, model.scenario.pce.basis) <= ONE_MORE_ORDER_MAX_TERMS
}

/// The expansion a scenario asks for, with its truncation estimate.
pub fn expand(
    model: &Model,
    vars: &[RandomVariable],
    load: &GeneralizedLoad,
) -> Result<Expansion, SolveError> {
    expand_reporting(model, vars, load, &crate::progress::silent)
}

/// [`expand`], reporting each order's solve as the stage "expansion".
pub(crate) fn expand_reporting(
    model: &Model,
    vars: &[RandomVariable],
    load: &GeneralizedLoad,
    progress: Progress,
) -> Result<Expansion, SolveError> {
    let s = &model.scenario;
    let dt = s.solver.dt;
    let tol = s.pce.tolerance;
    let start = s.pce.first_order();
    let last = s.pce.order.at_most(s.pce.max_order);
    let mut tried = Vec::new();
    let (mut basis, mut response, mut points) =
        solve_order_reporting(model, vars, load, start, progress)?;
    let mut order = start;
    let (estimate, at, estimator) = loop {
        if vars.is_empty() {
            break (0.0, 0.0, TruncationEstimator::OneMoreOrder);
        }
        // auto solves the next order whenever it can (it may keep it);
        // a fixed order solves it only when that is cheap
        let next_ok = match s.pce.order {
            PceOrder::Auto => method_ok(model, vars, order + 1),
            PceOrder::Fixed(_) => one_more_order_affordable(model, vars, order),
        };
        if !next_ok {
            let (e, t) = highest_degree_share(&response.accel, dt);
            tried.push(OrderTried { order, change: e });
            break (e, t, TruncationEstimator::HighestDegreeShare);
        }
        let (b, r, pts) = solve_order_reporting(model, vars, load, order + 1, progress)?;
        let (e, t) = sd_change(&response.accel.sd, &r.accel.sd, dt);
        tried.push(OrderTried { order, change: e });
        if e <= tol || order >= last {
            break (e, t, TruncationEstimator::OneMoreOrder);
        }
        (basis, response, points) = (b, r, pts);
        order += 1;
    };
    let warning = (estimate > tol).then(|| TruncationWarning {
        estimate,
        at,
        order,
        auto_stopped_at_max: (s.pce.order == PceOrder::Auto).then_some(s.pce.max_order),
        tolerance: tol,
    });
    Ok(Expansion {
        basis,
        response,
        info: ExpansionInfo {
            method: s.pce.method,
            order,
            order_requested: s.pce.order,
            tolerance: tol,
            truncation_estimate: estimate,
            truncation_estimate_t: at,
            estimator,
            orders_tried: tried,
            quadrature_points: points,
            warning,
        },
    })
}
