//! The second-order operators of a [`KroneckerSystem`] kept in its
//! structure, for `integrate::Integrator`: products by merged block-CSR
//! matrices, the effective stiffness solved densely when small and by
//! preconditioned conjugate gradients when large.

use super::block::{BlockCsr, KroneckerSystem};
use super::precond::Preconditioner;
use super::tensor_modes::ModeOperator;
use super::vector;
use crate::integrate::{Operators, Preconditioning, ProductForm, SolveFailure, SolverStats};
use nalgebra::{DMatrix, DVector, Matrix2};
use std::collections::BTreeMap;

/// Above this many DOF the effective stiffness is solved by PCG; below it one
/// product with its dense inverse is faster (measured crossover ≈ 150 DOF on
/// the benchmark machine, docs/performance.md, "Choices these figures rest on").
pub const DENSE_MAX_DOFS: usize = 160;

/// From this many basis terms up, tensor-basis operators solved by PCG are
/// applied factor by factor rather than as merged block-CSR matrices.
const TENSOR_MODES_MIN_ROWS: usize = 256;

/// How the products by C, K and the effective stiffness are made.
enum Products {
    /// Merged block-CSR matrices.
    Csr {
        damping: BlockCsr,
        stiffness: BlockCsr,
        effective: Option<BlockCsr>,
    },
    /// Factor by factor (tensor bases from `TENSOR_MODES_MIN_ROWS` terms): M, C, K
    /// and the effective stiffness; no merged matrix is kept.
    TensorModes {
        operators: Box<[ModeOperator; 3]>,
        effective: Option<Box<ModeOperator>>,
    },
}

/// What PCG needs of an operator: `out += alpha·A·x`.
trait Product {
    fn product(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>);
}

impl Product for BlockCsr {
    fn product(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.apply(alpha, x, out);
    }
}

impl Product for ModeOperator {
    fn product(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.apply(alpha, x, out);
    }
}

/// The extended system kept in its structure: `Σ G_e ⊗ B_e` applied as
/// merged sparse block matrices; the effective stiffness solved with its
/// dense inverse up to `DENSE_MAX_DOFS` (faster there) and above it by
/// preconditioned conjugate gradients (block-Jacobi preconditioner, warm
/// start from the previous step), never forming an (nP)² matrix.
pub struct Structured {
    system: KroneckerSystem,
    /// The mass as block-CSR whatever the products (its preconditioner
    /// and the initial solve read it).
    mass: BlockCsr,
    products: Products,
    /// Inverse of the effective stiffness (from its Cholesky factor), for
    /// small systems: one matrix-vector product per step vectorises better
    /// than two dependent triangular solves.
    inverse: Option<DMatrix<f64>>,
    iterative: bool,
    effective_precond: Option<Preconditioner>,
    mass_precond: Preconditioner,
    /// The last two solutions: the next solve starts from their linear
    /// extrapolation (u(t + θdt) moves smoothly from step to step).
    previous: [DVector<f64>; 2],
    guess: DVector<f64>,
    work: [DVector<f64>; 4],
    /// Relative residual at which PCG stops: 1e-11 keeps the accelerations
    /// (u_θ amplified by 6/(θ³dt²) ≈ 2e6) to ~1e-8 of their size.
    pub tolerance: f64,
    /// Iterations a PCG solve may take (default 10 per DOF): one that needs
    /// more is a failure, never a silent answer.
    pub max_iterations: Option<usize>,
    pub stats: SolverStats,
    total_iterations: usize,
    failure: Option<SolveFailure>,
}

impl Structured {
    /// `iterative`: solve by PCG whatever the size (otherwise only above `DENSE_MAX_DOFS`).
    pub fn new(
        system: KroneckerSystem,
        iterative: bool,
    ) -> Result<Self, crate::integrate::IntegrateError> {
        let n = system.dofs();
        let mass = BlockCsr::new(&system, &system.mass);
        let coupled = mass.couples_terms();
        let (mass_precond, mass_fallback) = match Preconditioner::mass_groups(&mass, 1.0) {
            Some(groups) => (groups, 0),
            None => (
                Preconditioner::BlockJacobi(
                    mass.diagonal_inverses()
                        .ok_or(crate::integrate::IntegrateError::SingularMass)?,
                ),
                // a coupled mass whose exact inverse could not be built
                usize::from(coupled),
            ),
        };
        let iterative = iterative || n > DENSE_MAX_DOFS;
        let products = match &system.factors {
            Some(f) if iterative && system.rows >= TENSOR_MODES_MIN_ROWS => Products::TensorModes {
                operators: Box::new([
                    ModeOperator::new(f, &system.mass),
                    ModeOperator::new(f, &system.damping),
                    ModeOperator::new(f, &system.stiffness),
                ]),
                effective: None,
            },
            _ => Products::Csr {
                damping: BlockCsr::new(&system, &system.damping),
                stiffness: BlockCsr::new(&system, &system.stiffness),
                effective: None,
            },
        };
        let stats = SolverStats {
            fallbacks: mass_fallback,
            products: match products {
                Products::TensorModes { .. } => ProductForm::FactorByFactor,
                Products::Csr { .. } => ProductForm::BlockCsr,
            },
            ..SolverStats::default()
        };
        Ok(Self {
            products,
            mass,
            inverse: None,
            iterative,
            effective_precond: None,
            mass_precond,
            previous: [DVector::zeros(n), DVector::zeros(n)],
            guess: DVector::zeros(n),
            work: std::array::from_fn(|_| DVector::zeros(n)),
            tolerance: 1e-11,
            max_iterations: None,
            stats,
            total_iterations: 0,
            failure: None,
            system,
        })
    }

    /// Solve `A x = b` by PCG from `x` with at most `limit` iterations;
    /// returns the iterations taken, the relative residual reached and
    /// whether it met `tolerance`.
    fn pcg(
        a: &dyn Product,
        precond: &Preconditioner,
        b: &DVector<f64>,
        x: &mut DVector<f64>,
        work: &mut [DVector<f64>; 4],
        tolerance: f64,
        limit: usize,
    ) -> PcgOutcome {
        let [r, z, p, ap] = work;
        let precondition = |r: &DVector<f64>, z: &mut DVector<f64>| precond.apply(r, z);
        r.as_mut_slice().copy_from_slice(b.as_slice());
        a.product(-1.0, x, r);
        let b_norm = vector::norm(b.as_slice()).max(f64::MIN_POSITIVE);
        let mut residual = vector::norm(r.as_slice()) / b_norm;
        if residual <= tolerance {
            return PcgOutcome {
                iterations: 0,
                residual,
                converged: true,
            };
        }
        precondition(r, z);
        p.as_mut_slice().copy_from_slice(z.as_slice());
        let mut rz = vector::dot(r.as_slice(), z.as_slice());
        for it in 1..=limit {
            ap.as_mut_slice().fill(0.0);
            a.product(1.0, p, ap);
            let step = rz / vector::dot(p.as_slice(), ap.as_slice());
            let (xs, rs) = (x.as_mut_slice(), r.as_mut_slice());
            residual = vector::step_and_norm(xs, rs, step, p.as_slice(), ap.as_slice()) / b_norm;
            if residual <= tolerance {
                return PcgOutcome {
                    iterations: it,
                    residual,
                    converged: true,
                };
            }
            precondition(r, z);
            let rz_next = vector::dot(r.as_slice(), z.as_slice());
            vector::axpy_into(p.as_mut_slice(), 1.0, z.as_slice(), rz_next / rz);
            rz = rz_next;
        }
        PcgOutcome {
            iterations: limit,
            residual,
            converged: false,
        }
    }

    /// The iteration limit of one PCG solve.
    fn limit(&self, n: usize) -> usize {
        self.max_iterations.unwrap_or(10 * n.max(10))
    }
}

/// How one PCG solve ended.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PcgOutcome {
    iterations: usize,
    residual: f64,
    converged: bool,
}

impl Structured {
    /// The preconditioner used for the effective stiffness.
    pub fn preconditioner(&self) -> Preconditioning {
        match &self.effective_precond {
            Some(Preconditioner::MassGroups { .. } | Preconditioner::MassByTensorModes { .. }) => {
                Preconditioning::MassInverse
            }
            Some(Preconditioner::BlockJacobi(_)) => Preconditioning::BlockJacobi,
            None => Preconditioning::None,
        }
    }
}

impl Operators<nalgebra::Dyn> for Structured {
    fn shape(&self) -> nalgebra::Dyn {
        nalgebra::Dyn(self.system.dofs())
    }
    fn mul_m(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        match &self.products {
            Products::TensorModes { operators, .. } => operators[0].apply(alpha, x, out),
            Products::Csr { .. } => self.mass.apply(alpha, x, out),
        }
    }
    fn mul_c(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        match &self.products {
            Products::TensorModes { operators, .. } => operators[1].apply(alpha, x, out),
            Products::Csr { damping, .. } => damping.apply(alpha, x, out),
        }
    }
    fn mul_k(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        match &self.products {
            Products::TensorModes { operators, .. } => operators[2].apply(alpha, x, out),
            Products::Csr { stiffness, .. } => stiffness.apply(alpha, x, out),
        }
    }
    fn prepare_effective(
        &mut self,
        c0: f64,
        c1: f64,
        dt: f64,
    ) -> Result<(), crate::integrate::IntegrateError> {
        let mut blocks: BTreeMap<usize, Matrix2<f64>> = BTreeMap::new();
        for (terms, scale) in [
            (&self.system.stiffness, 1.0),
            (&self.system.mass, c0),
            (&self.system.damping, c1),
        ] {
            for (pattern, block) in terms {
                *blocks.entry(*pattern).or_insert_with(Matrix2::zeros) += block * scale;
            }
        }
        let terms: Vec<(usize, Matrix2<f64>)> = blocks.into_iter().collect();
        let singular = crate::integrate::IntegrateError::SingularEffectiveStiffness { dt };
        if self.iterative {
            let merged = match &self.products {
                Products::Csr { .. } => Some(BlockCsr::new(&self.system, &terms)),
                Products::TensorModes { .. } => None,
            };
            // A random mass dominates the effective stiffness (c0 = 6/(θdt)² ≈
            // 3e6 s⁻²): invert it exactly; otherwise the block diagonal.
            let by_modes = match (&self.products, &self.system.factors) {
                (Products::TensorModes { .. }, Some(f)) => {
                    Preconditioner::mass_by_modes(f, &self.system.mass, 1.0 / c0)
                }
                _ => None,
            };
            self.effective_precond = Some(
                match by_modes.or_else(|| Preconditioner::mass_groups(&self.mass, 1.0 / c0)) {
                    Some(groups) => groups,
                    None => {
                        if self.mass.couples_terms() {
                            self.stats.fallbacks += 1;
                        }
                        let inverses = match &merged {
                            Some(m) => m.diagonal_inverses(),
                            // factor-by-factor products keep no merged matrix
                            None => BlockCsr::new(&self.system, &terms).diagonal_inverses(),
                        };
                        Preconditioner::BlockJacobi(inverses.ok_or(singular)?)
                    }
                },
            );
            match &mut self.products {
                Products::Csr { effective, .. } => *effective = merged,
                Products::TensorModes { effective, .. } => {
                    let factors = self.system.factors.as_ref().expect("modes need factors");
                    *effective = Some(Box::new(ModeOperator::new(factors, &terms)));
                }
            }
            self.stats.preconditioner = self.preconditioner();
        } else {
            let factor = nalgebra::Cholesky::new(self.system.dense(&terms)).ok_or(singular)?;
            self.inverse = Some(factor.inverse());
        }
        Ok(())
    }
    fn solve_effective(&mut self, b: &mut DVector<f64>) {
        if let Some(inverse) = &self.inverse {
            let out = &mut self.work[0];
            vector::gemv(out.as_mut_slice(), 1.0, inverse.as_slice(), b.as_slice());
            b.as_mut_slice().copy_from_slice(out.as_slice());
            return;
        }
        let a: &dyn Product = match &self.products {
            Products::Csr {
                effective: Some(a), ..
            } => a,
            Products::TensorModes {
                effective: Some(a), ..
            } => a.as_ref(),
            _ => unreachable!("prepared by Integrator::with_system"),
        };
        let limit = self.limit(b.len());
        let [older, last] = &mut self.previous;
        // guess = 2·last − older (just `last` for the first solves)
        self.guess.as_mut_slice().copy_from_slice(last.as_slice());
        if self.stats.solves >= 2 {
            vector::axpy_into(self.guess.as_mut_slice(), -1.0, older.as_slice(), 2.0);
        }
        let outcome = Self::pcg(
            a,
            self.effective_precond
                .as_ref()
                .expect("prepared with the operator"),
            b,
            &mut self.guess,
            &mut self.work,
            self.tolerance,
            limit,
        );
        let it = outcome.iterations;
        self.total_iterations += it;
        self.stats.solves += 1;
        self.stats.max_iterations = self.stats.max_iterations.max(it);
        self.stats.mean_iterations = self.total_iterations as f64 / self.stats.solves as f64;
        self.stats.worst_residual = self.stats.worst_residual.max(outcome.residual);
        if !outcome.converged && self.failure.is_none() {
            self.failure = Some(SolveFailure {
                iterations: it,
                residual: outcome.residual,
                tolerance: self.tolerance,
            });
        }
        b.as_mut_slice().copy_from_slice(self.guess.as_slice());
        std::mem::swap(older, last);
        last.as_mut_slice().copy_from_slice(self.guess.as_slice());
    }
    fn solve_mass(&self, b: &mut DVector<f64>) {
        let mut x = DVector::zeros(b.len());
        let mut work = std::array::from_fn(|_| DVector::zeros(b.len()));
        // the initial acceleration only; 1e-14 may be out of reach in
        // rounding, so this solve takes what the iterations reach
        let limit = self.limit(b.len());
        Self::pcg(
            &self.mass,
            &self.mass_precond,
            b,
            &mut x,
            &mut work,
            1e-14,
            limit,
        );
        b.copy_from(&x);
    }
    fn failure(&self) -> Option<SolveFailure> {
        self.failure
    }
    fn statistics(&self) -> Option<SolverStats> {
        Some(self.stats)
    }
}
