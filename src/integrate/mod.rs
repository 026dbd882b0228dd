//! Direct time integration of `M ü + C u̇ + K u = R(t)`.
//!
//! Owns the Wilson-θ and Newmark schemes, generic over nalgebra dimensions
//! (`U2` for one sampled car, `Dyn` for the Galerkin-extended system). Knows
//! nothing of elevators: it takes matrices and loads.
//!
//! Wilson-θ: E. L. Wilson, I. Farhoomand, K. J. Bathe, *Nonlinear dynamic
//! analysis of complex structures*, Earthq. Eng. Struct. Dyn. 1 (1973);
//! Newmark: N. M. Newmark, J. Eng. Mech. Div. 85 (1959). Coefficients as in
//! Bathe, *Finite Element Procedures*, §9.2.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DMatrix, DefaultAllocator, Dim, OMatrix, OVector};

use scheme::Coefficients;
pub use scheme::Scheme;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    #[error("the mass matrix is not positive definite")]
    SingularMass,
    #[error("the effective stiffness K + a0·M + a1·C is not positive definite (dt = {dt})")]
    SingularEffectiveStiffness { dt: f64 },
}

/// Displacement, velocity, acceleration.
#[derive(Debug, Clone, PartialEq)]
pub struct State<D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    pub u: OVector<f64, D>,
    pub v: OVector<f64, D>,
    pub a: OVector<f64, D>,
}

/// Statistics of an iterative solver over one integration.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SolverStats {
    /// Iterative solves made (0 for a direct solver).
    pub solves: usize,
    pub mean_iterations: f64,
    pub max_iterations: usize,
    /// Largest relative residual ‖b − Ax‖/‖b‖ a solve stopped at.
    pub worst_residual: f64,
    /// Times a preferred preconditioner could not be built and a simpler
    /// one was used instead.
    pub fallbacks: usize,
    /// The preconditioner of the iterative solves (none for a direct solver).
    pub preconditioner: Preconditioning,
    /// How the products with the matrices were made.
    pub products: ProductForm,
}

/// The preconditioner of an iterative solve of the effective stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preconditioning {
    /// A direct solve, or conjugate gradients unpreconditioned.
    #[default]
    None,
    /// The mass matrix's inverse (exact per group, or by tensor factors).
    MassInverse,
    /// The inverses of the diagonal blocks.
    BlockJacobi,
}

/// How the products with a system's matrices are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProductForm {
    /// Dense matrices.
    #[default]
    Dense,
    /// Block-CSR storage of the assembled matrices.
    BlockCsr,
    /// One factor of the Kronecker sums at a time, never assembled.
    FactorByFactor,
}

/// An iterative solve that did not converge: where a run must stop.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "the conjugate-gradient solve of the effective stiffness did not converge: \
     {iterations} iterations left a relative residual of {residual:.3e} (tolerance {tolerance:.1e})"
)]
pub struct SolveFailure {
    pub iterations: usize,
    pub residual: f64,
    pub tolerance: f64,
}

/// The matrices of `M ü + C u̇ + K u = R` as operators: what a scheme needs
/// of a system, whether it is stored densely or in some structure.
pub trait Operators<D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// The dimension (as nalgebra's shape type).
    fn shape(&self) -> D;
    /// `out += alpha·M·x`.
    fn mul_m(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>);
    /// `out += alpha·C·x`.
    fn mul_c(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>);
    /// `out += alpha·K·x`.
    fn mul_k(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>);
    /// Prepare solves with the effective stiffness `K + c0·M + c1·C`.
    fn prepare_effective(&mut self, c0: f64, c1: f64, dt: f64) -> Result<(), IntegrateError>;
    /// `b ← (K + c0·M + c1·C)⁻¹ b`.
    fn solve_effective(&mut self, b: &mut OVector<f64, D>);
    /// `b ← M⁻¹ b` (used once, for the initial acceleration).
    fn solve_mass(&self, b: &mut OVector<f64, D>);
    /// Iterative solver statistics, for systems solved iteratively.
    fn statistics(&self) -> Option<SolverStats> {
        None
    }
    /// The first solve that failed (an iterative solver that did not
    /// converge), if any: a run must stop there, not return numbers.
    fn failure(&self) -> Option<SolveFailure> {
        None
    }
}

/// Operators chosen at run time (dense or structured) behind one type, so
/// one integration path serves every storage.
impl<D: Dim, S: Operators<D> + ?Sized> Operators<D> for Box<S>
where
    DefaultAllocator: Allocator<D>,
{
    fn shape(&self) -> D {
        (**self).shape()
    }
    fn mul_m(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        (**self).mul_m(alpha, x, out)
    }
    fn mul_c(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        (**self).mul_c(alpha, x, out)
    }
    fn mul_k(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        (**self).mul_k(alpha, x, out)
    }
    fn prepare_effective(&mut self, c0: f64, c1: f64, dt: f64) -> Result<(), IntegrateError> {
        (**self).prepare_effective(c0, c1, dt)
    }
    fn solve_effective(&mut self, b: &mut OVector<f64, D>) {
        (**self).solve_effective(b)
    }
    fn solve_mass(&self, b: &mut OVector<f64, D>) {
        (**self).solve_mass(b)
    }
    fn statistics(&self) -> Option<SolverStats> {
        (**self).statistics()
    }
    fn failure(&self) -> Option<SolveFailure> {
        (**self).failure()
    }
}

/// A system stored as dense matrices, solved by Cholesky factorisation.
pub struct Dense<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    m: OMatrix<f64, D, D>,
    c: OMatrix<f64, D, D>,
    k: OMatrix<f64, D, D>,
    mass: Cholesky<f64, D>,
    effective: Option<Cholesky<f64, D>>,
}

impl<D: Dim> Dense<D>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// `m`, `c`, `k` symmetric; `m` positive definite.
    pub fn new(
        m: OMatrix<f64, D, D>,
        c: OMatrix<f64, D, D>,
        k: OMatrix<f64, D, D>,
    ) -> Result<Self, IntegrateError> {
        let mass = Cholesky::new(m.clone()).ok_or(IntegrateError::SingularMass)?;
        Ok(Self {
            m,
            c,
            k,
            mass,
            effective: None,
        })
    }
}

impl<D: Dim> Operators<D> for Dense<D>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    fn shape(&self) -> D {
        self.m.shape_generic().0
    }
    fn mul_m(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        out.gemv(alpha, &self.m, x, 1.0);
    }
    fn mul_c(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        out.gemv(alpha, &self.c, x, 1.0);
    }
    fn mul_k(&self, alpha: f64, x: &OVector<f64, D>, out: &mut OVector<f64, D>) {
        out.gemv(alpha, &self.k, x, 1.0);
    }
    fn prepare_effective(&mut self, c0: f64, c1: f64, dt: f64) -> Result<(), IntegrateError> {
        let k_hat = &self.k + &self.m * c0 + &self.c * c1;
        self.effective =
            Some(Cholesky::new(k_hat).ok_or(IntegrateError::SingularEffectiveStiffness { dt })?);
        Ok(())
    }
    fn solve_effective(&mut self, b: &mut OVector<f64, D>) {
        self.effective
            .as_ref()
            .expect("prepared by Integrator::with_system")
            .solve_mut(b);
    }
    fn solve_mass(&self, b: &mut OVector<f64, D>) {
        self.mass.solve_mut(b);
    }
}

/// A linear second-order system ready to step with a fixed dt.
pub struct Integrator<D: Dim, S = Dense<D>>
where
    DefaultAllocator: Allocator<D>,
{
    scheme: Scheme,
    dt: f64,
    system: S,
    /// The scheme's constants at this dt.
    coef: Coefficients,
    rhs: OVector<f64, D>,
    work: OVector<f64, D>,
}

impl<D: Dim> Integrator<D, Dense<D>>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// A dense system: `m`, `c`, `k` symmetric, `m` positive definite.
    pub fn new(
        m: OMatrix<f64, D, D>,
        c: OMatrix<f64, D, D>,
        k: OMatrix<f64, D, D>,
        dt: f64,
        scheme: Scheme,
    ) -> Result<Self, IntegrateError> {
        Self::with_system(Dense::new(m, c, k)?, dt, scheme)
    }
}

impl<D: Dim, S: Operators<D>> Integrator<D, S>
where
    DefaultAllocator: Allocator<D>,
{
    pub fn with_system(mut system: S, dt: f64, scheme: Scheme) -> Result<Self, IntegrateError> {
        let coef = Coefficients::of(scheme, dt);
        system.prepare_effective(coef.mass[0], coef.damping[0], dt)?;
        let zeros = OVector::<f64, D>::zeros_generic(system.shape(), nalgebra::Const::<1>);
        Ok(Self {
            scheme,
            dt,
            system,
            coef,
            rhs: zeros.clone(),
            work: zeros,
        })
    }

    /// The system being integrated.
    pub fn system(&self) -> &S {
        &self.system
    }

    pub(crate) fn dim(&self) -> usize {
        self.rhs.len()
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Start from `u0`, `v0` with the acceleration the equation of motion
    /// gives under the load `r0` (Wilson-θ overshoots otherwise).
    pub(crate) fn initial_state(
        &self,
        u0: OVector<f64, D>,
        v0: OVector<f64, D>,
        r0: &OVector<f64, D>,
    ) -> State<D> {
        let mut a = r0.clone();
        self.system.mul_c(-1.0, &v0, &mut a);
        self.system.mul_k(-1.0, &u0, &mut a);
        self.system.solve_mass(&mut a);
        State { u: u0, v: v0, a }
    }

    /// A state of rest under the load `r0`.
    pub fn rest(&self, r0: &OVector<f64, D>) -> State<D> {
        let zeros = r0.clone() * 0.0;
        self.initial_state(zeros.clone(), zeros, r0)
    }

    /// Advance one step from the load `r_now` at t to `r_next` at t + dt.
    pub fn step(&mut self, s: &mut State<D>, r_now: &OVector<f64, D>, r_next: &OVector<f64, D>) {
        let c = self.coef;
        match self.scheme {
            Scheme::Wilson { theta } => {
                // R̂ = R_t + θ(R_{t+dt} − R_t) + M(a0 u + a2 v + 2a) + C(a1 u + 2v + a3 a),
                // each vector phase one pass (vector.rs, element by element
                // the arithmetic of nalgebra's axpy sequence)
                let (u, v, a) = (s.u.as_slice(), s.v.as_slice(), s.a.as_slice());
                let operands = [r_now.as_slice(), r_next.as_slice(), u, v, a];
                let (rhs, work) = (self.rhs.as_mut_slice(), self.work.as_mut_slice());
                vector::wilson_load(rhs, work, operands, theta, c.mass);
                self.system.mul_m(1.0, &self.work, &mut self.rhs);
                vector::operand(self.work.as_mut_slice(), [u, v, a], c.damping);
                self.system.mul_c(1.0, &self.work, &mut self.rhs);
                self.system.solve_effective(&mut self.rhs);
                // rhs = u(t + θdt); a_new = a4(u_θ − u) + a5 v + a6 a;
                // u += dt v + a8 (a_new + 2a); v += a7 (a_new + a)
                let state = [s.u.as_mut_slice(), s.v.as_mut_slice(), s.a.as_mut_slice()];
                let (rhs, work) = (self.rhs.as_mut_slice(), self.work.as_mut_slice());
                vector::wilson_update(rhs, work, state, self.dt, &c.wilson);
            }
            Scheme::Newmark { gamma, .. } => {
                // R̂ = R_{t+dt} + M(c0 u + c2 v + c3 a) + C(c1 u + c4 v + c5 a)
                let (u, v, a) = (s.u.as_slice(), s.v.as_slice(), s.a.as_slice());
                self.rhs.as_mut_slice().copy_from_slice(r_next.as_slice());
                vector::operand(self.work.as_mut_slice(), [u, v, a], c.mass);
                self.system.mul_m(1.0, &self.work, &mut self.rhs);
                vector::operand(self.work.as_mut_slice(), [u, v, a], c.damping);
                self.system.mul_c(1.0, &self.work, &mut self.rhs);
                self.system.solve_effective(&mut self.rhs);
                // a_new = c0 (u_new − u) − c2 v − c3 a; v += dt((1 − γ) a + γ a_new)
                let state = [s.u.as_mut_slice(), s.v.as_mut_slice(), s.a.as_mut_slice()];
                let (rhs, work) = (self.rhs.as_slice(), self.work.as_mut_slice());
                vector::newmark_update(rhs, work, state, c.mass, self.dt, gamma);
            }
        }
    }

    /// The step as a linear map on the stacked state z = [u; v; a]:
    /// `z_{n+1} = T z_n + L0 r_n + L1 r_{n+1}`, found by stepping unit vectors.
    pub fn transition(&mut self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let n = self.dim();
        let zero = OVector::<f64, D>::zeros_generic(self.system.shape(), nalgebra::Const::<1>);
        let mut t = DMatrix::zeros(3 * n, 3 * n);
        let mut l0 = DMatrix::zeros(3 * n, n);
        let mut l1 = DMatrix::zeros(3 * n, n);
        let column = |s: &State<D>, out: &mut DMatrix<f64>, j: usize| {
            for i in 0..n {
                out[(i, j)] = s.u[i];
                out[(n + i, j)] = s.v[i];
                out[(2 * n + i, j)] = s.a[i];
            }
        };
        for j in 0..3 * n {
            let mut s = State {
                u: zero.clone(),
                v: zero.clone(),
                a: zero.clone(),
            };
            match j / n {
                0 => s.u[j % n] = 1.0,
                1 => s.v[j % n] = 1.0,
                _ => s.a[j % n] = 1.0,
            }
            self.step(&mut s, &zero, &zero);
            column(&s, &mut t, j);
        }
        for j in 0..n {
            let mut unit = zero.clone();
            unit[j] = 1.0;
            let mut s = State {
                u: zero.clone(),
                v: zero.clone(),
                a: zero.clone(),
            };
            self.step(&mut s, &unit, &zero);
            column(&s, &mut l0, j);
            let mut s = State {
                u: zero.clone(),
                v: zero.clone(),
                a: zero.clone(),
            };
            self.step(&mut s, &zero, &unit);
            column(&s, &mut l1, j);
        }
        (t, l0, l1)
    }
}

mod scheme;
pub(crate) mod vector;

#[cfg(test)]
mod tests;
