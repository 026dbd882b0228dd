//! Galerkin projection of the random car onto the polynomial-chaos basis
//! (paper Eqs. 19–20, 28; MODEL.md §5) and the solve of the extended system.
//!
//! M(ξ), C(ξ), K(ξ) are written as sums of separable terms, a constant 2×2
//! block times a monomial Π η_i^{e_i} of the centred standard variables
//! η_i = ξ_i − E[ξ_i]. Each term's Galerkin matrix is the product of
//! univariate tables ⟨η^e ψ_a ψ_b⟩, so the extended operator is
//! Σ_e G_e ⊗ B_e with sparse G_e — for any number of variables and any order.

use super::basis::{Basis, Family, RandomVariable};
use crate::config::{MatrixExpansion, PceConfig};
use crate::integrate::{Integrator, Scheme};
use crate::model::ModelError;
use nalgebra::{DMatrix, DVector, Matrix2};
use std::collections::BTreeMap;

/// A polynomial in the centred variables η: exponent vector → coefficient.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Poly(pub BTreeMap<Vec<u8>, f64>);

impl Poly {
    pub fn constant(c: f64, dims: usize) -> Self {
        Poly(BTreeMap::from([(vec![0; dims], c)]))
    }

    /// `c + s·η_i`.
    pub fn affine(c: f64, s: f64, i: usize, dims: usize) -> Self {
        let mut p = Self::constant(c, dims);
        let mut e = vec![0; dims];
        e[i] = 1;
        p.0.insert(e, s);
        p
    }

    pub fn add(&self, other: &Poly) -> Poly {
        let mut out = self.clone();
        for (e, c) in &other.0 {
            *out.0.entry(e.clone()).or_insert(0.0) += c;
        }
        out
    }

    pub fn scale(&self, s: f64) -> Poly {
        Poly(self.0.iter().map(|(e, c)| (e.clone(), c * s)).collect())
    }

    pub fn mul(&self, other: &Poly) -> Poly {
        let mut out = BTreeMap::new();
        for (ea, ca) in &self.0 {
            for (eb, cb) in &other.0 {
                let e: Vec<u8> = ea.iter().zip(eb).map(|(a, b)| a + b).collect();
                *out.entry(e).or_insert(0.0) += ca * cb;
            }
        }
        Poly(out)
    }

    /// Keep the terms of total degree ≤ `degree` (the Taylor polynomial at η = 0).
    pub fn truncate(&self, degree: u8) -> Poly {
        Poly(
            self.0
                .iter()
                .filter(|(e, _)| e.iter().sum::<u8>() <= degree)
                .map(|(e, c)| (e.clone(), *c))
                .collect(),
        )
    }
}

/// A symmetric 2×2 matrix whose entries are polynomials in η.
#[derive(Debug, Clone)]
struct PolyMatrix([[Poly; 2]; 2]);

impl PolyMatrix {
    /// Separable terms: monomial exponent → constant 2×2 block.
    fn terms(&self) -> BTreeMap<Vec<u8>, Matrix2<f64>> {
        let mut out: BTreeMap<Vec<u8>, Matrix2<f64>> = BTreeMap::new();
        for (i, row) in self.0.iter().enumerate() {
            for (j, p) in row.iter().enumerate() {
                for (e, c) in &p.0 {
                    if *c != 0.0 {
                        out.entry(e.clone()).or_insert_with(Matrix2::zeros)[(i, j)] += c;
                    }
                }
            }
        }
        out
    }

    fn truncate(&self, degree: u8) -> Self {
        PolyMatrix(self.0.clone().map(|row| row.map(|p| p.truncate(degree))))
    }
}

/// M, C, K of the car as separable expansions in η.
#[derive(Debug, Clone, PartialEq)]
pub struct CarExpansion {
    pub mass: BTreeMap<Vec<u8>, Matrix2<f64>>,
    pub damping: BTreeMap<Vec<u8>, Matrix2<f64>>,
    pub stiffness: BTreeMap<Vec<u8>, Matrix2<f64>>,
}

impl CarExpansion {
    /// `means`: the six mean parameters; `vars`: which are random.
    pub fn new(means: [f64; 6], vars: &[RandomVariable], expansion: MatrixExpansion) -> Self {
        let dims = vars.len();
        let param = |i: usize| match vars.iter().position(|v| v.parameter == i) {
            Some(v) => Poly::affine(means[i], vars[v].scale, v, dims),
            None => Poly::constant(means[i], dims),
        };
        let zero = Poly::default();
        let (m, j, k, c, l1, l2) = (param(0), param(1), param(2), param(3), param(4), param(5));
        let mass = PolyMatrix([[m, zero.clone()], [zero.clone(), j]]);
        let lever = l1.add(&l2.scale(-1.0)); // l1 − l2
        let squares = l1.mul(&l1).add(&l2.mul(&l2)); // l1² + l2²
        let shoe = |s: &Poly| {
            let off = s.mul(&lever).scale(-2.0);
            PolyMatrix([
                [s.scale(4.0), off.clone()],
                [off, s.mul(&squares).scale(2.0)],
            ])
        };
        let (damping, stiffness) = (shoe(&c), shoe(&k));
        let pick = |p: PolyMatrix| match expansion {
            MatrixExpansion::Exact => p.terms(),
            MatrixExpansion::FirstOrder => p.truncate(1).terms(),
        };
        Self {
            mass: pick(mass),
            damping: pick(damping),
            stiffness: pick(stiffness),
        }
    }

    fn max_exponent(&self) -> u8 {
        [&self.mass, &self.damping, &self.stiffness]
            .iter()
            .flat_map(|t| t.keys())
            .flat_map(|e| e.iter().copied())
            .max()
            .unwrap_or(0)
    }
}

/// One term `G ⊗ B` of the extended operator; `g` holds (α, β, value).
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorTerm {
    pub exponent: Vec<u8>,
    pub g: Vec<(usize, usize, f64)>,
    pub block: Matrix2<f64>,
}

/// The Galerkin-extended M, C, K as sums of Kronecker terms.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtendedSystem {
    pub basis: Basis,
    pub mass: Vec<OperatorTerm>,
    pub damping: Vec<OperatorTerm>,
    pub stiffness: Vec<OperatorTerm>,
}

impl ExtendedSystem {
    pub fn new(car: &CarExpansion, vars: &[RandomVariable], basis: Basis) -> Self {
        let p = basis.order;
        let e_max = car.max_exponent() as usize;
        // ⟨η^e ψ_a ψ_b⟩ has degree ≤ 2p + e_max: n points are exact to 2n − 1.
        let nq = p + e_max / 2 + 2;
        let tables: Vec<Vec<DMatrix<f64>>> = vars
            .iter()
            .map(|v| {
                (0..=e_max)
                    .map(|e| galerkin_table(v.family, p, e, nq))
                    .collect()
            })
            .collect();
        let project = |terms: &BTreeMap<Vec<u8>, Matrix2<f64>>| {
            terms
                .iter()
                .map(|(exponent, block)| OperatorTerm {
                    exponent: exponent.clone(),
                    g: galerkin_matrix(&basis, &tables, exponent),
                    block: *block,
                })
                .collect()
        };
        Self {
            mass: project(&car.mass),
            damping: project(&car.damping),
            stiffness: project(&car.stiffness),
            basis: basis.clone(),
        }
    }

    /// Degrees of freedom of the extended system (2 per basis term).
    pub fn dofs(&self) -> usize {
        2 * self.basis.len()
    }

    /// `Σ G ⊗ B` as a dense matrix (DOF index = 2·α + dof).
    pub fn dense(&self, terms: &[OperatorTerm]) -> DMatrix<f64> {
        let n = self.dofs();
        let mut out = DMatrix::zeros(n, n);
        for term in terms {
            for &(a, b, g) in &term.g {
                for i in 0..2 {
                    for j in 0..2 {
                        out[(2 * a + i, 2 * b + j)] += g * term.block[(i, j)];
                    }
                }
            }
        }
        out
    }
}

/// The univariate Galerkin table `⟨η^e ψ_a ψ_b⟩`, a, b ≤ order, with
/// η = ξ − E[ξ], by an `points`-point Gauss rule (exact when
/// 2·points − 1 ≥ 2·order + e).
pub fn galerkin_table(family: Family, order: usize, e: usize, points: usize) -> DMatrix<f64> {
    let rule = family.gauss(points);
    let mu = family.mean();
    let mut t = DMatrix::zeros(order + 1, order + 1);
    for (&x, &w) in rule.nodes.iter().zip(&rule.weights) {
        let psi = family.orthonormal(order, x);
        let we = w * (x - mu).powi(e as i32);
        for a in 0..=order {
            for b in 0..=order {
                t[(a, b)] += we * psi[a] * psi[b];
            }
        }
    }
    t
}

/// Entries of G_e above a relative threshold (exact zeros come back from
/// quadrature as ~1e-17).
fn galerkin_matrix(
    basis: &Basis,
    tables: &[Vec<DMatrix<f64>>],
    exponent: &[u8],
) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for (a, alpha) in basis.indices.iter().enumerate() {
        for (b, beta) in basis.indices.iter().enumerate() {
            let mut g = 1.0;
            for (v, table) in tables.iter().enumerate() {
                g *= table[exponent[v] as usize][(alpha[v], beta[v])];
                if g.abs() < 1e-13 {
                    g = 0.0;
                    break;
                }
            }
            if g != 0.0 {
                out.push((a, b, g));
            }
        }
    }
    out
}

/// Expansion coefficients of the response at every time step.
#[derive(Debug, Clone, PartialEq)]
pub struct PceResponse {
    /// Number of basis terms P.
    pub terms: usize,
    /// Observation acceleration coefficients, `[step][α]` flattened (m/s²).
    pub accel: Vec<f64>,
    /// Lateral displacement coefficients (m).
    pub x: Vec<f64>,
    /// Rotation coefficients (rad).
    pub theta: Vec<f64>,
    /// Coefficients of ẍ and θ̈.
    pub xdd: Vec<f64>,
    pub thetadd: Vec<f64>,
}

impl PceResponse {
    pub fn steps(&self) -> usize {
        self.accel.len() / self.terms
    }

    /// Mean (the α = 0 coefficient) of a coefficient history.
    pub fn mean_of(&self, coeffs: &[f64]) -> Vec<f64> {
        coeffs.chunks(self.terms).map(|c| c[0]).collect()
    }

    /// SD (root sum of squares of the α ≠ 0 coefficients).
    pub fn sd_of(&self, coeffs: &[f64]) -> Vec<f64> {
        coeffs
            .chunks(self.terms)
            .map(|c| c[1..].iter().map(|v| v * v).sum::<f64>().sqrt())
            .collect()
    }
}

/// Integrate the extended system under the deterministic generalized load
/// `(force_x[n], moment[n])`, which acts on the α = 0 block only.
pub fn solve(
    system: &ExtendedSystem,
    force_x: &[f64],
    moment: &[f64],
    h_obs: f64,
    dt: f64,
    scheme: Scheme,
) -> Result<PceResponse, ModelError> {
    let mut it = Integrator::new(
        system.dense(&system.mass),
        system.dense(&system.damping),
        system.dense(&system.stiffness),
        dt,
        scheme,
    )?;
    let p = system.basis.len();
    let n = system.dofs();
    let load = |k: usize| {
        let mut r = DVector::zeros(n);
        r[0] = force_x[k];
        r[1] = moment[k];
        r
    };
    let steps = force_x.len();
    let mut out = PceResponse {
        terms: p,
        accel: Vec::with_capacity(steps * p),
        x: Vec::with_capacity(steps * p),
        theta: Vec::with_capacity(steps * p),
        xdd: Vec::with_capacity(steps * p),
        thetadd: Vec::with_capacity(steps * p),
    };
    let mut record = |s: &crate::integrate::State<nalgebra::Dyn>| {
        for a in 0..p {
            out.x.push(s.u[2 * a]);
            out.theta.push(s.u[2 * a + 1]);
            out.xdd.push(s.a[2 * a]);
            out.thetadd.push(s.a[2 * a + 1]);
            out.accel.push(s.a[2 * a] - h_obs * s.a[2 * a + 1]);
        }
    };
    let mut r_now = load(0);
    let mut r_next = load(0);
    let mut state = it.rest(&r_now);
    record(&state);
    for k in 1..steps {
        r_next[0] = force_x[k];
        r_next[1] = moment[k];
        it.step(&mut state, &r_now, &r_next);
        record(&state);
        std::mem::swap(&mut r_now, &mut r_next);
    }
    Ok(out)
}

/// Build the extended system a scenario asks for.
pub fn extended_system(
    means: [f64; 6],
    vars: &[RandomVariable],
    pce: &PceConfig,
) -> ExtendedSystem {
    let car = CarExpansion::new(means, vars, pce.matrices);
    let basis = Basis::new(
        vars.iter().map(|v| v.family).collect(),
        pce.order,
        pce.basis,
    );
    ExtendedSystem::new(&car, vars, basis)
}
