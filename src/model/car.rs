//! The 2-DOF car (lateral x, rotation θ about the centroid; paper Eq. 21,
//! docs/model.md §2): its mass, damping and stiffness as functions of the
//! named parameters, in any ring of values — plain numbers for one car,
//! polynomials in the random variables for the Galerkin projection. This is
//! the only place the car's matrices are written down.

use crate::config::{Parameter, ParameterValues};
use crate::integrate::{IntegrateError, Integrator, Scheme};
use nalgebra::{Matrix2, SymmetricEigen};

/// The arithmetic the car's matrices need of their entries.
pub(crate) trait Ring: Clone {
    fn zero() -> Self;
    fn add(&self, other: &Self) -> Self;
    fn mul(&self, other: &Self) -> Self;
    fn scale(&self, s: f64) -> Self;
    fn sub(&self, other: &Self) -> Self {
        self.add(&other.scale(-1.0))
    }
}

impl Ring for f64 {
    fn zero() -> Self {
        0.0
    }
    fn add(&self, other: &Self) -> Self {
        self + other
    }
    fn mul(&self, other: &Self) -> Self {
        self * other
    }
    fn scale(&self, s: f64) -> Self {
        self * s
    }
    fn sub(&self, other: &Self) -> Self {
        self - other
    }
}

/// M, C, K of the car, entries in some ring.
#[derive(Debug, Clone, PartialEq)]
pub struct CarMatrices<T> {
    pub mass: [[T; 2]; 2],
    pub damping: [[T; 2]; 2],
    pub stiffness: [[T; 2]; 2],
}

/// The car's matrices from its parameters: `M = diag(m, J)`; four shoes of
/// stiffness k (damping c), two at +l1 and two at −l2, give
/// `[[4s, −2s(l1 − l2)], [−2s(l1 − l2), 2s(l1² + l2²)]]` for s = k, c.
pub(crate) fn car_matrices<T: Ring>(value: impl Fn(Parameter) -> T) -> CarMatrices<T> {
    let (l1, l2) = (value(Parameter::UpperArm), value(Parameter::LowerArm));
    let lever = l1.sub(&l2);
    let squares = l1.mul(&l1).add(&l2.mul(&l2));
    let shoes = |s: &T| {
        let off = s.mul(&lever).scale(-2.0);
        [
            [s.scale(4.0), off.clone()],
            [off, s.mul(&squares).scale(2.0)],
        ]
    };
    CarMatrices {
        mass: [
            [value(Parameter::Mass), T::zero()],
            [T::zero(), value(Parameter::Inertia)],
        ],
        damping: shoes(&value(Parameter::Damping)),
        stiffness: shoes(&value(Parameter::Stiffness)),
    }
}

/// Physical car parameters (one realization or the means).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarParameters {
    pub m: f64,
    pub j: f64,
    pub k: f64,
    pub c: f64,
    pub l1: f64,
    pub l2: f64,
}

fn matrix(m: [[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1])
}

impl CarParameters {
    /// The car's parameters among every parameter's values.
    pub fn from_values(p: &ParameterValues) -> Self {
        let v = |q: Parameter| p[q.index()];
        Self {
            m: v(Parameter::Mass),
            j: v(Parameter::Inertia),
            k: v(Parameter::Stiffness),
            c: v(Parameter::Damping),
            l1: v(Parameter::UpperArm),
            l2: v(Parameter::LowerArm),
        }
    }

    /// The value of a car parameter (the shoe law's are not the car's).
    pub fn value(&self, p: Parameter) -> f64 {
        match p {
            Parameter::Mass => self.m,
            Parameter::Inertia => self.j,
            Parameter::Stiffness => self.k,
            Parameter::Damping => self.c,
            Parameter::UpperArm => self.l1,
            Parameter::LowerArm => self.l2,
            Parameter::ShoeModulus | Parameter::ShoeSpring => f64::NAN,
        }
    }

    pub fn matrices(&self) -> CarMatrices<f64> {
        car_matrices(|p| self.value(p))
    }

    /// The car stepped by `scheme` at `dt` (its matrices built once).
    pub fn integrator(
        &self,
        dt: f64,
        scheme: Scheme,
    ) -> Result<Integrator<nalgebra::U2>, IntegrateError> {
        let m = self.matrices();
        Integrator::new(
            matrix(m.mass),
            matrix(m.damping),
            matrix(m.stiffness),
            dt,
            scheme,
        )
    }

    pub fn mass(&self) -> Matrix2<f64> {
        matrix(self.matrices().mass)
    }

    pub fn stiffness(&self) -> Matrix2<f64> {
        matrix(self.matrices().stiffness)
    }

    pub fn damping(&self) -> Matrix2<f64> {
        matrix(self.matrices().damping)
    }

    /// Undamped natural frequencies (Hz), ascending: eigenvalues of
    /// M^{-1/2} K M^{-1/2}.
    pub fn natural_frequencies_hz(&self) -> [f64; 2] {
        let s = Matrix2::new(1.0 / self.m.sqrt(), 0.0, 0.0, 1.0 / self.j.sqrt());
        let eig = SymmetricEigen::new(s * self.stiffness() * s);
        let mut w: Vec<f64> = eig.eigenvalues.iter().map(|l| l.sqrt()).collect();
        w.sort_by(f64::total_cmp);
        let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
        [hz(w[0]), hz(w[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;

    #[test]
    fn default_natural_frequencies() {
        // Expected ≈ 0.87 Hz and 1.07 Hz. By hand: M^{-1/2}KM^{-1/2} =
        // [[30, −2.4495], [−2.4495, 45.2]], eigenvalues 29.617 and 45.583.
        let car = CarParameters::from_values(&Scenario::default().parameter_means());
        let f = car.natural_frequencies_hz();
        let expect =
            [29.6172f64.sqrt(), 45.5828f64.sqrt()].map(|w| w / (2.0 * std::f64::consts::PI));
        assert!(
            (f[0] - expect[0]).abs() < 1e-4 && (f[1] - expect[1]).abs() < 1e-4,
            "{f:?}"
        );
        assert!((f[0] - 0.87).abs() < 0.01 && (f[1] - 1.07).abs() < 0.01);
    }

    #[test]
    fn stiffness_is_the_paper_matrix() {
        let car = CarParameters::from_values(&Scenario::default().parameter_means());
        let k = car.stiffness();
        assert_eq!(k[(0, 0)], 30_000.0);
        assert!((k[(0, 1)] + 3_000.0).abs() < 1e-9);
        assert!((k[(1, 1)] - 67_800.0).abs() < 1e-9);
        assert_eq!(k[(0, 1)], k[(1, 0)]);
    }
}
