//! Integrating an extended (Galerkin) system under its block loads: one
//! path for every storage of the operators, recording each step into the
//! response's coefficient histories.

use super::basis::Basis;
use super::galerkin::ExtendedSystem;
use super::recorded::{CoefficientHistory, TermMasks, recorded_terms, sampled_terms};
use crate::integrate::{Dense, IntegrateError, Integrator, Operators, Scheme, SolverStats};
use crate::model::{GeneralizedLoad, ModelError};
use crate::sparse::Structured;
use nalgebra::DVector;

/// The expansion of the response at every time step.
#[derive(Debug, Clone, PartialEq)]
pub struct PceResponse {
    /// Number of basis terms P.
    pub terms: usize,
    /// Basis positions whose coefficients are kept.
    pub recorded: Vec<usize>,
    /// Basis positions whose acceleration coefficients the ride surrogate
    /// may sample (every term while they fit `SAMPLED_BUDGET_BYTES`).
    pub sampled: Vec<usize>,
    /// Their coefficients, `[step][k]` flattened; empty when `sampled` is
    /// `recorded` (the kept coefficients serve).
    pub accel_sampled: Vec<f64>,
    /// Observation acceleration (m/s²).
    pub accel: CoefficientHistory,
    /// Lateral displacement (m).
    pub x: CoefficientHistory,
    /// Rotation (rad).
    pub theta: CoefficientHistory,
    /// Means of ẍ (m/s²) and θ̈ (rad/s²).
    pub mean_xdd: Vec<f64>,
    pub mean_thetadd: Vec<f64>,
    /// How the effective stiffness was solved (zero solves: a direct solve).
    pub solver: SolverStats,
    /// The same for the report, filled by whoever chose the solver.
    pub solver_report: Option<SolverReport>,
}

impl PceResponse {
    pub fn steps(&self) -> usize {
        self.accel.mean.len()
    }

    /// An empty response of `terms` terms with room for `steps` steps.
    fn with_capacity(
        terms: usize,
        steps: usize,
        recorded: Vec<usize>,
        sampled: Vec<usize>,
    ) -> Self {
        let kept = recorded.len();
        let stored = if sampled == recorded {
            0
        } else {
            steps * sampled.len()
        };
        Self {
            terms,
            accel: CoefficientHistory::with_capacity(steps, kept),
            x: CoefficientHistory::with_capacity(steps, kept),
            theta: CoefficientHistory::with_capacity(steps, kept),
            mean_xdd: Vec::with_capacity(steps),
            mean_thetadd: Vec::with_capacity(steps),
            accel_sampled: Vec::with_capacity(stored),
            recorded,
            sampled,
            solver: SolverStats::default(),
            solver_report: None,
        }
    }

    /// The terms the ride surrogate may sample and their acceleration
    /// coefficients, `[step][k]` flattened.
    pub fn sampled(&self) -> (&[usize], &[f64]) {
        if self.accel_sampled.is_empty() {
            (&self.recorded, &self.accel.recorded)
        } else {
            (&self.sampled, &self.accel_sampled)
        }
    }
}

/// A generalized load acting on one basis term's block: the α = 0 block
/// for a load that does not depend on ξ, others for its projection
/// `F_α(t) = ⟨F(t, ·) ψ_α⟩` when it does (random shoe parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockLoad {
    pub block: usize,
    pub load: GeneralizedLoad,
}

/// Why an extended system could not be integrated.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("at t = {t} s: {failure}")]
    Solver {
        t: f64,
        failure: crate::integrate::SolveFailure,
    },
    #[error(
        "the {quantity} is not a finite number at t = {t} s (the extended system diverged); \
         lower pce.order or the CVs, or reduce solver.dt"
    )]
    NonFinite { quantity: &'static str, t: f64 },
}

/// How the effective stiffness was solved, for the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverReport {
    /// `dense` (Cholesky inverse), `pcg` or `collocation` (2×2 solves per node).
    pub path: String,
    pub iterations_mean: f64,
    pub iterations_max: usize,
    pub worst_residual: f64,
    pub preconditioner: crate::integrate::Preconditioning,
    pub fallbacks: usize,
}

/// Integrate the extended system under a deterministic generalized load,
/// which acts on the α = 0 block only.
pub fn solve(
    system: &ExtendedSystem,
    load: &GeneralizedLoad,
    h_obs: f64,
    dt: f64,
    scheme: Scheme,
) -> Result<PceResponse, SolveError> {
    let load = BlockLoad {
        block: 0,
        load: load.clone(),
    };
    solve_with(system, &[load], h_obs, dt, scheme, Assembly::Auto)
}

/// How the extended system is stored and solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Assembly {
    /// Sparse operators; dense Cholesky of the effective stiffness up to
    /// `DENSE_MAX_DOFS`, PCG above.
    Auto,
    /// Dense matrices throughout (the reference).
    Dense,
    /// Sparse operators and PCG at any size.
    Structured,
}

/// Integrate under `loads` with a chosen assembly.
pub fn solve_with(
    system: &ExtendedSystem,
    loads: &[BlockLoad],
    h_obs: f64,
    dt: f64,
    scheme: Scheme,
    assembly: Assembly,
) -> Result<PceResponse, SolveError> {
    solve_with_reporting(system, loads, h_obs, dt, scheme, assembly, &|_| {})
}

/// [`solve_with`], reporting the steps done to `steps_done(done, total)`.
pub(crate) fn solve_with_reporting(
    system: &ExtendedSystem,
    loads: &[BlockLoad],
    h_obs: f64,
    dt: f64,
    scheme: Scheme,
    assembly: Assembly,
    steps_done: &(dyn Fn((usize, usize)) + Sync),
) -> Result<PceResponse, SolveError> {
    let map = |e: IntegrateError| SolveError::Model(e.into());
    let it = Integrator::with_system(operators(system, assembly).map_err(map)?, dt, scheme)
        .map_err(map)?;
    solve_on_reporting(it, &system.basis, loads, h_obs, dt, steps_done)
}

/// The extended system's operators in the storage `assembly` asks for.
fn operators(
    system: &ExtendedSystem,
    assembly: Assembly,
) -> Result<Box<dyn Operators<nalgebra::Dyn>>, IntegrateError> {
    Ok(match assembly {
        Assembly::Dense => Box::new(Dense::new(
            system.dense(&system.operator.mass),
            system.dense(&system.operator.damping),
            system.dense(&system.operator.stiffness),
        )?),
        Assembly::Auto | Assembly::Structured => Box::new(Structured::new(
            system.operator.clone(),
            assembly == Assembly::Structured,
        )?),
    })
}

/// Integrate an extended system held by any operator (dense or structured,
/// with any solver settings) under `loads`, stopping at the first failed
/// solve or non-finite state.
pub fn solve_on<S: Operators<nalgebra::Dyn>>(
    it: Integrator<nalgebra::Dyn, S>,
    basis: &Basis,
    loads: &[BlockLoad],
    h_obs: f64,
    dt: f64,
) -> Result<PceResponse, SolveError> {
    solve_on_reporting(it, basis, loads, h_obs, dt, &|_| {})
}

/// [`solve_on`], reporting `(steps done, steps)` every few hundred steps.
pub(crate) fn solve_on_reporting<S: Operators<nalgebra::Dyn>>(
    mut it: Integrator<nalgebra::Dyn, S>,
    basis: &Basis,
    loads: &[BlockLoad],
    h_obs: f64,
    dt: f64,
    steps_done: &(dyn Fn((usize, usize)) + Sync),
) -> Result<PceResponse, SolveError> {
    let p = basis.len();
    let recorded = recorded_terms(basis);
    let n = 2 * p;
    let steps = loads.first().map_or(0, |l| l.load.steps());
    let masks = TermMasks::new(basis, &recorded);
    let mut out = PceResponse::with_capacity(p, steps, recorded, sampled_terms(basis, steps));
    let store_sampled = out.sampled != out.recorded;

    // each step's coefficients of the three quantities, term by term
    let mut step_coefficients = [vec![0.0; p], vec![0.0; p], vec![0.0; p]];
    let mut record = |s: &crate::integrate::State<nalgebra::Dyn>| {
        let [accel, x, theta] = &mut step_coefficients;
        for a in 0..p {
            accel[a] = s.a[2 * a] - h_obs * s.a[2 * a + 1];
            x[a] = s.u[2 * a];
            theta[a] = s.u[2 * a + 1];
        }
        CoefficientHistory::push_step(
            [&mut out.accel, &mut out.x, &mut out.theta],
            &masks,
            &out.recorded,
            [accel, x, theta],
        );
        if store_sampled {
            out.accel_sampled
                .extend(out.sampled.iter().map(|&a| accel[a]));
        }
        out.mean_xdd.push(s.a[0]);
        out.mean_thetadd.push(s.a[1]);
    };
    let fill = |r: &mut DVector<f64>, k: usize| {
        for l in loads {
            [r[2 * l.block], r[2 * l.block + 1]] = l.load.at(k);
        }
    };
    let mut r_now = DVector::zeros(n);
    fill(&mut r_now, 0);
    let mut r_next = r_now.clone();
    let mut state = it.rest(&r_now);
    record(&state);
    for k in 1..steps {
        fill(&mut r_next, k);
        it.step(&mut state, &r_now, &r_next);
        if let Some(failure) = it.system().failure() {
            return Err(SolveError::Solver {
                t: k as f64 * dt,
                failure,
            });
        }
        record(&state);
        std::mem::swap(&mut r_now, &mut r_next);
        if k % crate::progress::STEPS_PER_REPORT == 0 {
            steps_done((k, steps));
        }
    }
    out.check_finite(dt)?;
    out.solver = it.system().statistics().unwrap_or_default();
    Ok(out)
}

impl PceResponse {
    /// Error at the first step where a statistic is not finite.
    pub(crate) fn check_finite(&self, dt: f64) -> Result<(), SolveError> {
        for (quantity, values) in [
            ("mean acceleration", &self.accel.mean),
            ("SD of the acceleration", &self.accel.sd),
            ("mean displacement", &self.x.mean),
            ("mean rotation", &self.theta.mean),
        ] {
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(SolveError::NonFinite {
                    quantity,
                    t: k as f64 * dt,
                });
            }
        }
        Ok(())
    }
}
