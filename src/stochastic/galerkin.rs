//! Galerkin projection of the random car onto the polynomial-chaos basis
//! (paper Eqs. 19–20, 28; docs/model.md §5) and the solve of the extended system.
//!
//! M(ξ), C(ξ), K(ξ) are written as sums of separable terms, a constant 2×2
//! block times a monomial Π η_i^{e_i} of the centred standard variables
//! η_i = ξ_i − E[ξ_i]. Each term's Galerkin matrix is the product of
//! univariate tables ⟨η^e ψ_a ψ_b⟩, so the extended operator is
//! Σ_e G_e ⊗ B_e with sparse G_e — for any number of variables and any order.

use super::basis::{Basis, Family, RandomVariable};
use crate::config::{MatrixExpansion, PceConfig};
use crate::integrate::{Integrator, Operators, Scheme, SolverStats};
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

/// One sparse Galerkin matrix `G_e[α, β] = ⟨η^e ψ_α ψ_β⟩` (a monomial's pattern).
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    pub exponent: Vec<u8>,
    /// (α, β, value), rows ascending.
    pub entries: Vec<(u32, u32, f64)>,
}

/// The Galerkin-extended M, C, K as sums `Σ_e G_e ⊗ B_e`: each matrix is a
/// list of (pattern index, 2×2 block); patterns are shared between M, C, K.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtendedSystem {
    pub basis: Basis,
    pub patterns: Vec<Pattern>,
    pub mass: Vec<(usize, Matrix2<f64>)>,
    pub damping: Vec<(usize, Matrix2<f64>)>,
    pub stiffness: Vec<(usize, Matrix2<f64>)>,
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
        let patterns: Vec<Pattern> = exponents
            .iter()
            .map(|e| Pattern {
                exponent: e.clone(),
                entries: galerkin_matrix(&basis, &lookup, &tables, e),
            })
            .collect();
        let refer = |terms: &BTreeMap<Vec<u8>, Matrix2<f64>>| {
            terms
                .iter()
                .map(|(e, block)| (exponents.binary_search(e).expect("collected above"), *block))
                .collect()
        };
        Self {
            mass: refer(&car.mass),
            damping: refer(&car.damping),
            stiffness: refer(&car.stiffness),
            patterns,
            basis,
        }
    }

    /// Degrees of freedom of the extended system (2 per basis term).
    pub fn dofs(&self) -> usize {
        2 * self.basis.len()
    }

    /// Stored nonzeros of all patterns.
    pub fn nonzeros(&self) -> usize {
        self.patterns.iter().map(|p| p.entries.len()).sum()
    }

    /// `Σ G ⊗ B` as a dense matrix (DOF index = 2·α + dof).
    pub fn dense(&self, terms: &[(usize, Matrix2<f64>)]) -> DMatrix<f64> {
        let n = self.dofs();
        let mut out = DMatrix::zeros(n, n);
        for (pattern, block) in terms {
            for &(a, b, g) in &self.patterns[*pattern].entries {
                let (a, b) = (a as usize, b as usize);
                for i in 0..2 {
                    for j in 0..2 {
                        out[(2 * a + i, 2 * b + j)] += g * block[(i, j)];
                    }
                }
            }
        }
        out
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
            crate::config::BasisKind::Tensor => IndexLookup::Tensor {
                radix: basis.order + 1,
                dims: basis.dims(),
            },
            crate::config::BasisKind::Total => IndexLookup::Map(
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

/// A sum of Kronecker terms `Σ_e G_e ⊗ B_e` merged into one sparse matrix of
/// 2×2 blocks (rows = basis terms): patterns that share positions (all the
/// exponent-1 patterns of one variable do) cost one block product, not one each.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockCsr {
    row_start: Vec<usize>,
    cols: Vec<u32>,
    /// Row-major 2×2 blocks.
    blocks: Vec<[f64; 4]>,
}

/// Operators with fewer rows than this are applied on one thread.
const PARALLEL_MIN_ROWS: usize = 1024;

impl BlockCsr {
    pub fn new(system: &ExtendedSystem, terms: &[(usize, Matrix2<f64>)]) -> Self {
        let rows = system.basis.len();
        let mut per_row: Vec<BTreeMap<u32, [f64; 4]>> = vec![BTreeMap::new(); rows];
        for (pattern, block) in terms {
            for &(r, c, g) in &system.patterns[*pattern].entries {
                let e = per_row[r as usize].entry(c).or_insert([0.0; 4]);
                e[0] += g * block[(0, 0)];
                e[1] += g * block[(0, 1)];
                e[2] += g * block[(1, 0)];
                e[3] += g * block[(1, 1)];
            }
        }
        let mut out = BlockCsr {
            row_start: Vec::with_capacity(rows + 1),
            cols: Vec::new(),
            blocks: Vec::new(),
        };
        out.row_start.push(0);
        for row in per_row {
            for (c, b) in row {
                out.cols.push(c);
                out.blocks.push(b);
            }
            out.row_start.push(out.cols.len());
        }
        out
    }

    /// Whether any row has a block off the diagonal (terms are coupled).
    pub fn couples_terms(&self) -> bool {
        (0..self.row_start.len() - 1)
            .any(|r| (self.row_start[r]..self.row_start[r + 1]).any(|i| self.cols[i] as usize != r))
    }

    pub fn nonzero_blocks(&self) -> usize {
        self.cols.len()
    }

    /// `out[2r..2r+2] += alpha·Σ_c B_rc x[2c..2c+2]` for rows `first..`.
    fn rows_into(&self, first: usize, alpha: f64, x: &[f64], out: &mut [f64]) {
        for (k, o) in out.chunks_exact_mut(2).enumerate() {
            let r = first + k;
            let (mut y0, mut y1) = (0.0, 0.0);
            for i in self.row_start[r]..self.row_start[r + 1] {
                let c = 2 * self.cols[i] as usize;
                let b = &self.blocks[i];
                y0 += b[0] * x[c] + b[1] * x[c + 1];
                y1 += b[2] * x[c] + b[3] * x[c + 1];
            }
            o[0] += alpha * y0;
            o[1] += alpha * y1;
        }
    }

    /// `out += alpha·A·x`; rows in parallel for large operators (each row is
    /// summed in a fixed order, so the result is the same on any thread count).
    pub fn apply(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        use rayon::prelude::*;
        let (xs, os) = (x.as_slice(), out.as_mut_slice());
        let rows = self.row_start.len() - 1;
        if rows < PARALLEL_MIN_ROWS {
            self.rows_into(0, alpha, xs, os);
        } else {
            // one task per thread: each step applies the operator ~8 times,
            // and finer tasks cost more in hand-overs than they balance
            let per_task = rows.div_ceil(rayon::current_num_threads());
            os.par_chunks_mut(2 * per_task)
                .enumerate()
                .for_each(|(t, chunk)| self.rows_into(t * per_task, alpha, xs, chunk));
        }
    }

    /// Inverses of the diagonal blocks (the block-Jacobi preconditioner).
    fn diagonal_inverses(&self) -> Option<Vec<Matrix2<f64>>> {
        (0..self.row_start.len() - 1)
            .map(|r| {
                let i = (self.row_start[r]..self.row_start[r + 1])
                    .find(|&i| self.cols[i] as usize == r)?;
                let b = self.blocks[i];
                Matrix2::new(b[0], b[1], b[2], b[3]).try_inverse()
            })
            .collect()
    }
}

/// A preconditioner for PCG on the extended system.
enum Preconditioner {
    /// Inverses of the 2×2 diagonal blocks.
    BlockJacobi(Vec<Matrix2<f64>>),
    /// `(M/scale)⁻¹` exactly: the mass couples basis terms only within small
    /// groups (a random m couples the terms along its own variable), so its
    /// inverse is one small dense inverse per group, per DOF (x, θ).
    MassGroups {
        groups: [Vec<(Vec<usize>, DMatrix<f64>)>; 2],
        scale: f64,
    },
}

/// Largest group of mass-coupled basis terms inverted densely.
const MAX_MASS_GROUP: usize = 64;

impl Preconditioner {
    fn apply(&self, r: &DVector<f64>, z: &mut DVector<f64>) {
        match self {
            Preconditioner::BlockJacobi(blocks) => {
                for (i, m) in blocks.iter().enumerate() {
                    let (a, b) = (r[2 * i], r[2 * i + 1]);
                    z[2 * i] = m[(0, 0)] * a + m[(0, 1)] * b;
                    z[2 * i + 1] = m[(1, 0)] * a + m[(1, 1)] * b;
                }
            }
            Preconditioner::MassGroups { groups, scale } => {
                for (dof, list) in groups.iter().enumerate() {
                    for (members, inverse) in list {
                        for (i, &a) in members.iter().enumerate() {
                            let mut sum = 0.0;
                            for (j, &b) in members.iter().enumerate() {
                                sum += inverse[(i, j)] * r[2 * b + dof];
                            }
                            z[2 * a + dof] = scale * sum;
                        }
                    }
                }
            }
        }
    }

    /// The mass groups of a (block-diagonal in x, θ) mass operator, if the
    /// mass couples any terms at all and every group is small.
    fn mass_groups(mass: &BlockCsr, scale: f64) -> Option<Self> {
        let rows = mass.row_start.len() - 1;
        let mut groups: [Vec<(Vec<usize>, DMatrix<f64>)>; 2] = [Vec::new(), Vec::new()];
        let mut coupled = false;
        for (dof, out) in groups.iter_mut().enumerate() {
            // connected components of the scalar mass matrix of this DOF
            let mut component: Vec<usize> = (0..rows).collect();
            fn root(c: &mut [usize], mut i: usize) -> usize {
                while c[i] != i {
                    c[i] = c[c[i]];
                    i = c[i];
                }
                i
            }
            for r in 0..rows {
                for i in mass.row_start[r]..mass.row_start[r + 1] {
                    let b = mass.blocks[i];
                    if b[1] != 0.0 || b[2] != 0.0 {
                        return None; // not block-diagonal in (x, θ)
                    }
                    if b[3 * dof] != 0.0 {
                        let (a, c) = (
                            root(&mut component, r),
                            root(&mut component, mass.cols[i] as usize),
                        );
                        component[a.max(c)] = a.min(c);
                    }
                }
            }
            let mut members: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
            for r in 0..rows {
                let c = root(&mut component, r);
                members.entry(c).or_default().push(r);
            }
            for list in members.into_values() {
                if list.len() > MAX_MASS_GROUP {
                    return None;
                }
                coupled |= list.len() > 1;
                let mut dense = DMatrix::zeros(list.len(), list.len());
                for (i, &r) in list.iter().enumerate() {
                    for k in mass.row_start[r]..mass.row_start[r + 1] {
                        if let Ok(j) = list.binary_search(&(mass.cols[k] as usize)) {
                            dense[(i, j)] = mass.blocks[k][3 * dof];
                        }
                    }
                }
                out.push((list, dense.cholesky()?.inverse()));
            }
        }
        coupled.then_some(Preconditioner::MassGroups { groups, scale })
    }
}

/// The extended system kept in its structure: `Σ G_e ⊗ B_e` applied as
/// merged sparse block matrices; the effective stiffness solved with its
/// dense inverse up to `DENSE_MAX_DOFS` (faster there) and above it by
/// preconditioned conjugate gradients (block-Jacobi preconditioner, warm
/// start from the previous step), never forming an (nP)² matrix.
pub struct Structured {
    system: ExtendedSystem,
    mass: BlockCsr,
    damping: BlockCsr,
    stiffness: BlockCsr,
    effective: Option<BlockCsr>,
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
    failure: Option<String>,
}

impl Structured {
    /// `iterative`: solve by PCG whatever the size (otherwise only above `DENSE_MAX_DOFS`).
    pub fn new(
        system: ExtendedSystem,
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
        Ok(Self {
            damping: BlockCsr::new(&system, &system.damping),
            stiffness: BlockCsr::new(&system, &system.stiffness),
            mass,
            effective: None,
            inverse: None,
            iterative: iterative || n > DENSE_MAX_DOFS,
            effective_precond: None,
            mass_precond,
            previous: [DVector::zeros(n), DVector::zeros(n)],
            guess: DVector::zeros(n),
            work: std::array::from_fn(|_| DVector::zeros(n)),
            tolerance: 1e-11,
            max_iterations: None,
            stats: SolverStats {
                fallbacks: mass_fallback,
                ..SolverStats::default()
            },
            total_iterations: 0,
            failure: None,
            system,
        })
    }

    /// Solve `A x = b` by PCG from `x` with at most `limit` iterations;
    /// returns the iterations taken, the relative residual reached and
    /// whether it met `tolerance`.
    fn pcg(
        a: &BlockCsr,
        precond: &Preconditioner,
        b: &DVector<f64>,
        x: &mut DVector<f64>,
        work: &mut [DVector<f64>; 4],
        tolerance: f64,
        limit: usize,
    ) -> PcgOutcome {
        let [r, z, p, ap] = work;
        let precondition = |r: &DVector<f64>, z: &mut DVector<f64>| precond.apply(r, z);
        r.copy_from(b);
        a.apply(-1.0, x, r);
        let b_norm = b.norm().max(f64::MIN_POSITIVE);
        let mut residual = r.norm() / b_norm;
        if residual <= tolerance {
            return PcgOutcome {
                iterations: 0,
                residual,
                converged: true,
            };
        }
        precondition(r, z);
        p.copy_from(z);
        let mut rz = r.dot(z);
        for it in 1..=limit {
            ap.fill(0.0);
            a.apply(1.0, p, ap);
            let step = rz / p.dot(ap);
            x.axpy(step, p, 1.0);
            r.axpy(-step, ap, 1.0);
            residual = r.norm() / b_norm;
            if residual <= tolerance {
                return PcgOutcome {
                    iterations: it,
                    residual,
                    converged: true,
                };
            }
            precondition(r, z);
            let rz_next = r.dot(z);
            p.axpy(1.0, z, rz_next / rz);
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
    /// The preconditioner used for the effective stiffness, by name.
    pub fn preconditioner(&self) -> &'static str {
        match &self.effective_precond {
            Some(Preconditioner::MassGroups { .. }) => "mass_inverse",
            Some(Preconditioner::BlockJacobi(_)) => "block_jacobi",
            None => "none",
        }
    }
}

impl Operators<nalgebra::Dyn> for Structured {
    fn shape(&self) -> nalgebra::Dyn {
        nalgebra::Dyn(self.system.dofs())
    }
    fn mul_m(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.mass.apply(alpha, x, out);
    }
    fn mul_c(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.damping.apply(alpha, x, out);
    }
    fn mul_k(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.stiffness.apply(alpha, x, out);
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
            let effective = BlockCsr::new(&self.system, &terms);
            // A random mass dominates the effective stiffness (c0 = 6/(θdt)² ≈
            // 3e6 s⁻²): invert it exactly; otherwise the block diagonal.
            self.effective_precond =
                Some(match Preconditioner::mass_groups(&self.mass, 1.0 / c0) {
                    Some(groups) => groups,
                    None => {
                        if self.mass.couples_terms() {
                            self.stats.fallbacks += 1;
                        }
                        Preconditioner::BlockJacobi(effective.diagonal_inverses().ok_or(singular)?)
                    }
                });
            self.effective = Some(effective);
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
            out.gemv(1.0, inverse, b, 0.0);
            b.copy_from(out);
            return;
        }
        let a = self
            .effective
            .as_ref()
            .expect("prepared by Integrator::with_system");
        let limit = self.limit(b.len());
        let [older, last] = &mut self.previous;
        // guess = 2·last − older (just `last` for the first solves)
        self.guess.copy_from(last);
        if self.stats.solves >= 2 {
            self.guess.axpy(-1.0, older, 2.0);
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
            self.failure = Some(format!(
                "the conjugate-gradient solve of the effective stiffness did not converge: \
                 {it} iterations left a relative residual of {:.3e} (tolerance {:.1e})",
                outcome.residual, self.tolerance
            ));
        }
        b.copy_from(&self.guess);
        std::mem::swap(older, last);
        last.copy_from(&self.guess);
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
    fn failure(&self) -> Option<String> {
        self.failure.clone()
    }
    fn statistics(&self) -> Option<SolverStats> {
        Some(self.stats)
    }
}

/// Above this many DOF the effective stiffness is solved by PCG; below it one
/// product with its dense inverse is faster (measured crossover ≈ 150 DOF on
/// the benchmark machine, docs/performance.md).
pub const DENSE_MAX_DOFS: usize = 160;

/// Most coefficients kept per step and quantity; larger bases keep the
/// terms of lowest total degree and the energy of the rest (so the SD can
/// still be rebuilt from a recording).
pub const MAX_RECORDED_TERMS: usize = 64;

/// Basis positions kept: all when there are few, else the lowest total degrees.
pub fn recorded_terms(basis: &Basis) -> Vec<usize> {
    let mut order: Vec<usize> = (0..basis.len()).collect();
    order.sort_by_key(|&i| (basis.indices[i].iter().sum::<usize>(), i));
    order.truncate(MAX_RECORDED_TERMS);
    order.sort_unstable();
    order
}

/// Which basis terms are kept on the recording and which are of the
/// highest degree.
#[derive(Debug, Clone, PartialEq)]
pub struct TermMasks {
    pub keep: Vec<bool>,
    pub top: Vec<bool>,
    /// The one variable a term depends on (first-order Sobol share), if one.
    pub only: Vec<Option<usize>>,
    /// The variables a term depends on (total Sobol share).
    pub involves: Vec<Vec<usize>>,
    /// Number of random variables.
    pub variables: usize,
}

impl TermMasks {
    pub fn new(basis: &Basis, recorded: &[usize]) -> Self {
        let mut keep = vec![false; basis.len()];
        for &a in recorded {
            keep[a] = true;
        }
        let top = basis
            .indices
            .iter()
            .map(|alpha| match basis.kind {
                crate::config::BasisKind::Tensor => {
                    alpha.iter().copied().max().unwrap_or(0) == basis.order
                }
                crate::config::BasisKind::Total => alpha.iter().sum::<usize>() == basis.order,
            })
            .collect();
        let involves: Vec<Vec<usize>> = basis
            .indices
            .iter()
            .map(|alpha| (0..alpha.len()).filter(|&i| alpha[i] > 0).collect())
            .collect();
        let only = involves
            .iter()
            .map(|v| if v.len() == 1 { Some(v[0]) } else { None })
            .collect();
        Self {
            keep,
            top,
            only,
            involves,
            variables: basis.dims(),
        }
    }
}

/// Statistics and kept coefficients of one response quantity, every step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CoefficientHistory {
    /// Kept coefficients, `[step][k]` flattened (k over `PceResponse::recorded`).
    pub recorded: Vec<f64>,
    /// Σ a_α² over the non-mean terms not kept (0 when all are kept).
    pub rest_energy: Vec<f64>,
    /// Σ a_α² over the terms of the highest degree (max_i α_i = p for a
    /// tensor basis, |α| = p for total degree): the truncation indicator
    /// of bases too large to solve at one more order.
    pub top_energy: Vec<f64>,
    /// a_0.
    pub mean: Vec<f64>,
    /// √(Σ_{α≠0} a_α²).
    pub sd: Vec<f64>,
    /// Σ a_α² over the terms of variable i alone, `[step][i]` flattened
    /// (the numerator of the first-order Sobol index, docs/model.md §13).
    pub first_energy: Vec<f64>,
    /// Σ a_α² over the terms that involve variable i (total index).
    pub total_energy: Vec<f64>,
}

impl CoefficientHistory {
    pub(crate) fn with_capacity(steps: usize, kept: usize) -> Self {
        Self {
            recorded: Vec::with_capacity(steps * kept),
            rest_energy: Vec::with_capacity(steps),
            top_energy: Vec::with_capacity(steps),
            mean: Vec::with_capacity(steps),
            sd: Vec::with_capacity(steps),
            first_energy: Vec::new(),
            total_energy: Vec::new(),
        }
    }

    /// Add one step: `coefficient(α)` for every α.
    pub(crate) fn push(
        &mut self,
        masks: &TermMasks,
        recorded: &[usize],
        coefficient: impl Fn(usize) -> f64,
    ) {
        let (mut energy, mut rest, mut top) = (0.0, 0.0, 0.0);
        let first_at = self.first_energy.len();
        self.first_energy.resize(first_at + masks.variables, 0.0);
        self.total_energy.resize(first_at + masks.variables, 0.0);
        for (a, (&kept, &highest)) in masks.keep.iter().zip(&masks.top).enumerate().skip(1) {
            let c = coefficient(a);
            energy += c * c;
            if !kept {
                rest += c * c;
            }
            if highest {
                top += c * c;
            }
            if let Some(i) = masks.only[a] {
                self.first_energy[first_at + i] += c * c;
            }
            for &i in &masks.involves[a] {
                self.total_energy[first_at + i] += c * c;
            }
        }
        self.mean.push(coefficient(0));
        self.sd.push(energy.sqrt());
        self.rest_energy.push(rest);
        self.top_energy.push(top);
        self.recorded
            .extend(recorded.iter().map(|&a| coefficient(a)));
    }

    /// The kept coefficients of step n.
    pub fn at(&self, n: usize, kept: usize) -> &[f64] {
        &self.recorded[n * kept..(n + 1) * kept]
    }
}

/// The expansion of the response at every time step.
#[derive(Debug, Clone, PartialEq)]
pub struct PceResponse {
    /// Number of basis terms P.
    pub terms: usize,
    /// Basis positions whose coefficients are kept.
    pub recorded: Vec<usize>,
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
}

/// A generalized load acting on one basis term's block: the α = 0 block
/// for a load that does not depend on ξ, others for its projection
/// `F_α(t) = ⟨F(t, ·) ψ_α⟩` when it does (random shoe parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockLoad {
    pub block: usize,
    pub force_x: Vec<f64>,
    pub moment: Vec<f64>,
}

/// Why an extended system could not be integrated.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("at t = {t} s: {message}")]
    Solver { t: f64, message: String },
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
    /// `mass_inverse`, `block_jacobi` or `none`.
    pub preconditioner: String,
    pub fallbacks: usize,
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
) -> Result<PceResponse, SolveError> {
    let load = BlockLoad {
        block: 0,
        force_x: force_x.to_vec(),
        moment: moment.to_vec(),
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
pub fn solve_with_reporting(
    system: &ExtendedSystem,
    loads: &[BlockLoad],
    h_obs: f64,
    dt: f64,
    scheme: Scheme,
    assembly: Assembly,
    steps_done: &(dyn Fn((usize, usize)) + Sync),
) -> Result<PceResponse, SolveError> {
    let map = |e: crate::integrate::IntegrateError| SolveError::Model(e.into());
    if assembly == Assembly::Dense {
        let it = Integrator::new(
            system.dense(&system.mass),
            system.dense(&system.damping),
            system.dense(&system.stiffness),
            dt,
            scheme,
        )
        .map_err(map)?;
        return solve_on_reporting(it, &system.basis, loads, h_obs, dt, steps_done);
    }
    let structured =
        Structured::new(system.clone(), assembly == Assembly::Structured).map_err(map)?;
    let it = Integrator::with_system(structured, dt, scheme).map_err(map)?;
    solve_on_reporting(it, &system.basis, loads, h_obs, dt, steps_done)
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
pub fn solve_on_reporting<S: Operators<nalgebra::Dyn>>(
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
    let steps = loads.first().map_or(0, |l| l.force_x.len());
    let kept = recorded.len();
    let masks = TermMasks::new(basis, &recorded);
    let mut out = PceResponse {
        terms: p,
        accel: CoefficientHistory::with_capacity(steps, kept),
        x: CoefficientHistory::with_capacity(steps, kept),
        theta: CoefficientHistory::with_capacity(steps, kept),
        mean_xdd: Vec::with_capacity(steps),
        mean_thetadd: Vec::with_capacity(steps),
        recorded,
        solver: SolverStats::default(),
        solver_report: None,
    };
    let mut record = |s: &crate::integrate::State<nalgebra::Dyn>| {
        let rec = &out.recorded;
        out.accel
            .push(&masks, rec, |a| s.a[2 * a] - h_obs * s.a[2 * a + 1]);
        out.x.push(&masks, rec, |a| s.u[2 * a]);
        out.theta.push(&masks, rec, |a| s.u[2 * a + 1]);
        out.mean_xdd.push(s.a[0]);
        out.mean_thetadd.push(s.a[1]);
    };
    let fill = |r: &mut DVector<f64>, k: usize| {
        for l in loads {
            r[2 * l.block] = l.force_x[k];
            r[2 * l.block + 1] = l.moment[k];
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
        if let Some(message) = it.system().failure() {
            return Err(SolveError::Solver {
                t: k as f64 * dt,
                message,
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
    pub fn check_finite(&self, dt: f64) -> Result<(), SolveError> {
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

/// Build the extended system a scenario asks for.
pub fn extended_system(
    means: [f64; 6],
    vars: &[RandomVariable],
    pce: &PceConfig,
    order: usize,
) -> ExtendedSystem {
    let car = CarExpansion::new(means, vars, pce.matrices);
    let basis = Basis::new(vars.iter().map(|v| v.family).collect(), order, pce.basis);
    ExtendedSystem::new(&car, vars, basis)
}
