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

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scheme {
    /// Wilson-θ; unconditionally stable for θ ≥ (1+√3)/2.
    Wilson { theta: f64 },
    /// Newmark with parameters β, γ (average acceleration: ¼, ½).
    Newmark { beta: f64, gamma: f64 },
}

impl Scheme {
    pub const NEWMARK_AVERAGE: Scheme = Scheme::Newmark {
        beta: 0.25,
        gamma: 0.5,
    };
}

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

/// A linear second-order system ready to step with a fixed dt.
pub struct Integrator<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    scheme: Scheme,
    dt: f64,
    m: OMatrix<f64, D, D>,
    c: OMatrix<f64, D, D>,
    k: OMatrix<f64, D, D>,
    effective: Cholesky<f64, D>,
    mass: Cholesky<f64, D>,
    /// Scheme constants; see `new`.
    coef: [f64; 9],
    rhs: OVector<f64, D>,
    work: OVector<f64, D>,
}

impl<D: Dim> Integrator<D>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// `m`, `c`, `k` symmetric; `m` positive definite.
    pub fn new(
        m: OMatrix<f64, D, D>,
        c: OMatrix<f64, D, D>,
        k: OMatrix<f64, D, D>,
        dt: f64,
        scheme: Scheme,
    ) -> Result<Self, IntegrateError> {
        let coef = match scheme {
            Scheme::Wilson { theta } => {
                let tau = theta * dt;
                let a0 = 6.0 / (tau * tau);
                let a1 = 3.0 / tau;
                [
                    a0,
                    a1,
                    2.0 * a1,
                    tau / 2.0,
                    a0 / theta,
                    -2.0 * a1 / theta,
                    1.0 - 3.0 / theta,
                    dt / 2.0,
                    dt * dt / 6.0,
                ]
            }
            Scheme::Newmark { beta, gamma } => [
                1.0 / (beta * dt * dt),
                gamma / (beta * dt),
                1.0 / (beta * dt),
                1.0 / (2.0 * beta) - 1.0,
                gamma / beta - 1.0,
                dt / 2.0 * (gamma / beta - 2.0),
                0.0,
                0.0,
                0.0,
            ],
        };
        let k_hat = &k + &m * coef[0] + &c * coef[1];
        let effective =
            Cholesky::new(k_hat).ok_or(IntegrateError::SingularEffectiveStiffness { dt })?;
        let mass = Cholesky::new(m.clone()).ok_or(IntegrateError::SingularMass)?;
        let (rows, _) = m.shape_generic();
        let zeros = OVector::<f64, D>::zeros_generic(rows, nalgebra::Const::<1>);
        Ok(Self {
            scheme,
            dt,
            m,
            c,
            k,
            effective,
            mass,
            coef,
            rhs: zeros.clone(),
            work: zeros,
        })
    }

    pub fn dim(&self) -> usize {
        self.m.nrows()
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Start from `u0`, `v0` with the acceleration the equation of motion
    /// gives under the load `r0` (Wilson-θ overshoots otherwise).
    pub fn initial_state(
        &self,
        u0: OVector<f64, D>,
        v0: OVector<f64, D>,
        r0: &OVector<f64, D>,
    ) -> State<D> {
        let mut a = r0.clone();
        a.gemv(-1.0, &self.c, &v0, 1.0);
        a.gemv(-1.0, &self.k, &u0, 1.0);
        self.mass.solve_mut(&mut a);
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
                // R̂ = R_t + θ(R_{t+dt} − R_t) + M(a0 u + a2 v + 2a) + C(a1 u + 2v + a3 a)
                self.rhs.copy_from(r_now);
                self.rhs.axpy(theta, r_next, 1.0 - theta);
                self.work.copy_from(&s.u);
                self.work.axpy(c[2], &s.v, c[0]);
                self.work.axpy(2.0, &s.a, 1.0);
                self.rhs.gemv(1.0, &self.m, &self.work, 1.0);
                self.work.copy_from(&s.u);
                self.work.axpy(2.0, &s.v, c[1]);
                self.work.axpy(c[3], &s.a, 1.0);
                self.rhs.gemv(1.0, &self.c, &self.work, 1.0);
                self.effective.solve_mut(&mut self.rhs);
                // rhs = u(t + θdt); a_new = a4(u_θ − u) + a5 v + a6 a
                self.rhs.axpy(-1.0, &s.u, 1.0);
                self.work.copy_from(&s.a);
                self.work.axpy(c[4], &self.rhs, c[6]);
                self.work.axpy(c[5], &s.v, 1.0);
                // u += dt v + a8 (a_new + 2a); v += a7 (a_new + a)
                s.u.axpy(self.dt, &s.v, 1.0);
                s.u.axpy(c[8], &self.work, 1.0);
                s.u.axpy(2.0 * c[8], &s.a, 1.0);
                s.v.axpy(c[7], &self.work, 1.0);
                s.v.axpy(c[7], &s.a, 1.0);
                s.a.copy_from(&self.work);
            }
            Scheme::Newmark { gamma, .. } => {
                // R̂ = R_{t+dt} + M(c0 u + c2 v + c3 a) + C(c1 u + c4 v + c5 a)
                self.rhs.copy_from(r_next);
                self.work.copy_from(&s.u);
                self.work.axpy(c[2], &s.v, c[0]);
                self.work.axpy(c[3], &s.a, 1.0);
                self.rhs.gemv(1.0, &self.m, &self.work, 1.0);
                self.work.copy_from(&s.u);
                self.work.axpy(c[4], &s.v, c[1]);
                self.work.axpy(c[5], &s.a, 1.0);
                self.rhs.gemv(1.0, &self.c, &self.work, 1.0);
                self.effective.solve_mut(&mut self.rhs);
                // a_new = c0 (u_new − u) − c2 v − c3 a
                self.work.copy_from(&self.rhs);
                self.work.axpy(-1.0, &s.u, 1.0);
                self.work.scale_mut(c[0]);
                self.work.axpy(-c[2], &s.v, 1.0);
                self.work.axpy(-c[3], &s.a, 1.0);
                s.v.axpy(self.dt * (1.0 - gamma), &s.a, 1.0);
                s.v.axpy(self.dt * gamma, &self.work, 1.0);
                s.u.copy_from(&self.rhs);
                s.a.copy_from(&self.work);
            }
        }
    }

    /// The step as a linear map on the stacked state z = [u; v; a]:
    /// `z_{n+1} = T z_n + L0 r_n + L1 r_{n+1}`, found by stepping unit vectors.
    pub fn transition(&mut self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let n = self.dim();
        let (rows, _) = self.m.shape_generic();
        let zero = OVector::<f64, D>::zeros_generic(rows, nalgebra::Const::<1>);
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

#[cfg(test)]
mod tests;
