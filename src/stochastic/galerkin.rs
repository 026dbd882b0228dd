//! Galerkin projection of the random car onto the polynomial-chaos basis
//! (paper Eqs. 19–20, 28; docs/model.md §5): the extended system.
//!
//! M(ξ), C(ξ), K(ξ) are written as sums of separable terms, a constant 2×2
//! block times a monomial Π η_i^{e_i} of the centred standard variables
//! η_i = ξ_i − E\[ξ_i\]. Each term's Galerkin matrix is the product of
//! univariate tables ⟨η^e ψ_a ψ_b⟩, so the extended operator is
//! Σ_e G_e ⊗ B_e with sparse G_e — for any number of variables and any
//! order. Integrating it is `stochastic::solve`'s; storing and solving it,
//! `crate::sparse`'s.

use super::basis::{Basis, Family, RandomVariable};
use super::poly::{Poly, PolyMatrix};
use crate::config::{BasisKind, MatrixExpansion, Parameter, ParameterValues, PceConfig};
use crate::model::car::car_matrices;
use crate::sparse::{KroneckerSystem, TensorFactors};
use nalgebra::{DMatrix, Matrix2};
use std::collections::BTreeMap;

/// M, C, K of the car as separable expansions in η.
#[derive(Debug, Clone, PartialEq)]
pub struct CarExpansion {
    pub mass: BTreeMap<Vec<u8>, Matrix2<f64>>,
    pub damping: BTreeMap<Vec<u8>, Matrix2<f64>>,
    pub stiffness: BTreeMap<Vec<u8>, Matrix2<f64>>,
}

impl CarExpansion {
    /// `means`: every parameter's mean; `vars`: which are random. The car's
    /// matrices come from `model::car::car_matrices` evaluated in polynomials.
    pub fn new(
        means: &ParameterValues,
        vars: &[RandomVariable],
        expansion: MatrixExpansion,
    ) -> Self {
        let dims = vars.len();
        let param = |p: Parameter| match vars.iter().position(|v| v.parameter == p) {
            Some(v) => Poly::affine(means[p.index()], vars[v].scale, v, dims),
            None => Poly::constant(means[p.index()], dims),
        };
        let car = car_matrices(param);
        let pick = |p: [[Poly; 2]; 2]| match expansion {
            MatrixExpansion::Exact => PolyMatrix(p).terms(),
            MatrixExpansion::FirstOrder => PolyMatrix(p).truncate(1).terms(),
        };
        Self {
            mass: pick(car.mass),
            damping: pick(car.damping),
            stiffness: pick(car.stiffness),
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

/// The Galerkin-extended M, C, K as sums `Σ_e G_e ⊗ B_e`: pattern i is
/// `G_e[α, β] = ⟨η^e ψ_α ψ_β⟩` for the monomial `exponents[i]`; patterns
/// are shared between M, C, K.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtendedSystem {
    pub basis: Basis,
    pub exponents: Vec<Vec<u8>>,
    pub operator: KroneckerSystem,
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
        let mut exponents: Vec<Vec<u8>> = [&car.mass, &car.damping, &car.stiffness]
            .iter()
            .flat_map(|t| t.keys().cloned())
            .collect();
        exponents.sort();
        exponents.dedup();
        let lookup = IndexLookup::new(&basis);
        let patterns: Vec<Vec<(u32, u32, f64)>> = exponents
            .iter()
            .map(|e| galerkin_matrix(&basis, &lookup, &tables, e))
            .collect();
        let refer = |terms: &BTreeMap<Vec<u8>, Matrix2<f64>>| {
            terms
                .iter()
                .map(|(e, block)| (exponents.binary_search(e).expect("collected above"), *block))
                .collect()
        };
        let factors =
            (basis.kind == BasisKind::Tensor).then(|| tensor_factors(&basis, &tables, &exponents));
        let operator = KroneckerSystem {
            rows: basis.len(),
            patterns,
            mass: refer(&car.mass),
            damping: refer(&car.damping),
            stiffness: refer(&car.stiffness),
            factors,
        };
        Self {
            basis,
            exponents,
            operator,
        }
    }

    /// Degrees of freedom of the extended system (2 per basis term).
    pub fn dofs(&self) -> usize {
        self.operator.dofs()
    }

    /// Stored nonzeros of all patterns.
    pub fn nonzeros(&self) -> usize {
        self.operator.nonzeros()
    }

    /// `Σ G ⊗ B` as a dense matrix (DOF index = 2·α + dof).
    pub fn dense(&self, terms: &[(usize, Matrix2<f64>)]) -> DMatrix<f64> {
        self.operator.dense(terms)
    }
}

/// Position of a multi-index in the basis.
enum IndexLookup {
    /// Tensor basis: mixed radix, last variable fastest.
    Tensor {
        radix: usize,
        dims: usize,
    },
    Map(std::collections::HashMap<Vec<usize>, usize>),
}

impl IndexLookup {
    fn new(basis: &Basis) -> Self {
        match basis.kind {
            BasisKind::Tensor => IndexLookup::Tensor {
                radix: basis.order + 1,
                dims: basis.dims(),
            },
            BasisKind::Total => IndexLookup::Map(
                basis
                    .indices
                    .iter()
                    .enumerate()
                    .map(|(i, a)| (a.clone(), i))
                    .collect(),
            ),
        }
    }

    fn find(&self, beta: &[usize]) -> Option<usize> {
        match self {
            IndexLookup::Tensor { radix, dims } => {
                debug_assert_eq!(beta.len(), *dims);
                Some(beta.iter().fold(0, |acc, &b| acc * radix + b))
            }
            IndexLookup::Map(m) => m.get(beta).copied(),
        }
    }
}

/// The univariate Galerkin table `⟨η^e ψ_a ψ_b⟩`, a, b ≤ order, with
/// η = ξ − E\[ξ\], by an `points`-point Gauss rule (exact when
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

/// Nonzeros of G_e. The univariate tables are banded (⟨η^e ψ_a ψ_b⟩ = 0 for
/// |a − b| > e), so row α has candidates β_i ∈ [α_i − e_i, α_i + e_i] only;
/// entries below 1e-13 are the quadrature's rendering of exact zeros.
fn galerkin_matrix(
    basis: &Basis,
    lookup: &IndexLookup,
    tables: &[Vec<DMatrix<f64>>],
    exponent: &[u8],
) -> Vec<(u32, u32, f64)> {
    let order = basis.order;
    let dims = basis.dims();
    let mut out = Vec::new();
    let mut beta = vec![0usize; dims];
    for (a, alpha) in basis.indices.iter().enumerate() {
        let lo: Vec<usize> = (0..dims)
            .map(|v| alpha[v].saturating_sub(exponent[v] as usize))
            .collect();
        let hi: Vec<usize> = (0..dims)
            .map(|v| (alpha[v] + exponent[v] as usize).min(order))
            .collect();
        beta.copy_from_slice(&lo);
        loop {
            let mut g = 1.0;
            for v in 0..dims {
                g *= tables[v][exponent[v] as usize][(alpha[v], beta[v])];
            }
            if g.abs() >= 1e-13
                && let Some(b) = lookup.find(&beta)
            {
                out.push((a as u32, b as u32, g));
            }
            // odometer over the candidate box
            let mut v = dims;
            loop {
                if v == 0 {
                    break;
                }
                v -= 1;
                if beta[v] < hi[v] {
                    beta[v] += 1;
                    break;
                }
                beta[v] = lo[v];
            }
            if v == 0 && beta == lo {
                break;
            }
        }
    }
    out.sort_by_key(|&(a, b, _)| (a, b));
    out
}

/// The patterns of a tensor basis as Kronecker products of the univariate
/// tables (the factor of an exponent-0 variable is the identity and is left
/// out); table entries below 1e-13 are zeros, as in `galerkin_matrix`.
fn tensor_factors(
    basis: &Basis,
    tables: &[Vec<DMatrix<f64>>],
    exponents: &[Vec<u8>],
) -> TensorFactors {
    let n = basis.order + 1;
    let mut index: BTreeMap<(usize, u8), usize> = BTreeMap::new();
    let mut flat = Vec::new();
    let patterns = exponents
        .iter()
        .map(|e| {
            e.iter()
                .enumerate()
                .filter(|&(_, &k)| k > 0)
                .map(|(v, &k)| {
                    let t = *index.entry((v, k)).or_insert_with(|| {
                        let table = &tables[v][k as usize];
                        flat.push(
                            (0..n * n)
                                .map(|i| table[(i / n, i % n)])
                                .map(|g| if g.abs() >= 1e-13 { g } else { 0.0 })
                                .collect(),
                        );
                        flat.len() - 1
                    });
                    (v, t)
                })
                .collect()
        })
        .collect();
    TensorFactors {
        radix: n,
        modes: basis.dims(),
        tables: flat,
        patterns,
    }
}

/// Build the extended system a scenario asks for.
pub fn extended_system(
    means: &ParameterValues,
    vars: &[RandomVariable],
    pce: &PceConfig,
    order: usize,
) -> ExtendedSystem {
    let car = CarExpansion::new(means, vars, pce.matrices);
    let basis = Basis::new(vars.iter().map(|v| v.family).collect(), order, pce.basis);
    ExtendedSystem::new(&car, vars, basis)
}
