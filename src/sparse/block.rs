//! Matrices `Σ_e G_e ⊗ B_e` of 2-vector blocks: the patterns and blocks as
//! given (with the patterns' Kronecker factors on a tensor index space),
//! and merged into one block-CSR matrix for products.

use nalgebra::{DMatrix, DVector, Matrix2};
use std::collections::BTreeMap;

/// The mass, damping and stiffness of a second-order system of `rows`
/// 2-vector blocks, each a list of (pattern index, 2×2 block) over shared
/// sparse scalar patterns `G_e`: the matrix is `Σ G_e ⊗ B_e`.
#[derive(Debug, Clone, PartialEq)]
pub struct KroneckerSystem {
    pub rows: usize,
    /// Each pattern's (row, column, value), rows ascending.
    pub patterns: Vec<Vec<(u32, u32, f64)>>,
    pub mass: Vec<(usize, Matrix2<f64>)>,
    pub damping: Vec<(usize, Matrix2<f64>)>,
    pub stiffness: Vec<(usize, Matrix2<f64>)>,
    /// The patterns as Kronecker products over a tensor index space, when
    /// they are (products then go factor by factor, `super::modes`).
    pub factors: Option<TensorFactors>,
}

impl KroneckerSystem {
    /// Degrees of freedom (2 per block row).
    pub fn dofs(&self) -> usize {
        2 * self.rows
    }

    /// Stored nonzeros of all patterns.
    pub fn nonzeros(&self) -> usize {
        self.patterns.iter().map(Vec::len).sum()
    }

    /// `Σ G ⊗ B` as a dense matrix (DOF index = 2·row + component).
    pub fn dense(&self, terms: &[(usize, Matrix2<f64>)]) -> DMatrix<f64> {
        let n = self.dofs();
        let mut out = DMatrix::zeros(n, n);
        for (pattern, block) in terms {
            for &(a, b, g) in &self.patterns[*pattern] {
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

/// The Kronecker factors of a [`KroneckerSystem`]'s patterns over a tensor
/// index space: row α is the mixed-radix number of its `modes` digits
/// (radix `radix`, last mode fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct TensorFactors {
    pub radix: usize,
    pub modes: usize,
    /// Univariate matrices, `radix × radix`, row-major.
    pub tables: Vec<Vec<f64>>,
    /// Pattern i is `⊗` of `tables[t]` along mode `v` for each `(v, t)` in
    /// `patterns[i]` (modes ascending), the identity along the others.
    pub patterns: Vec<Vec<(usize, usize)>>,
}

impl TensorFactors {
    /// Pattern i's nonzeros (row, column, value), rows ascending: the
    /// expanded form the factors stand for (for tests and checks).
    pub fn expand(&self, pattern: usize) -> Vec<(u32, u32, f64)> {
        let n = self.radix;
        let rows = n.pow(self.modes as u32);
        let mut out = Vec::new();
        for a in 0..rows {
            let digits = |mut i: usize| {
                let mut d = vec![0; self.modes];
                for v in (0..self.modes).rev() {
                    d[v] = i % n;
                    i /= n;
                }
                d
            };
            let da = digits(a);
            for b in 0..rows {
                let db = digits(b);
                let mut g = 1.0;
                for v in 0..self.modes {
                    g *= match self.patterns[pattern].iter().find(|(m, _)| *m == v) {
                        Some(&(_, t)) => self.tables[t][da[v] * n + db[v]],
                        None => f64::from(u8::from(da[v] == db[v])),
                    };
                }
                if g != 0.0 {
                    out.push((a as u32, b as u32, g));
                }
            }
        }
        out
    }
}

/// A sum of Kronecker terms `Σ_e G_e ⊗ B_e` merged into one sparse matrix of
/// 2×2 blocks (rows = basis terms): patterns that share positions (all the
/// exponent-1 patterns of one variable do) cost one block product, not one each.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockCsr {
    pub(super) row_start: Vec<usize>,
    pub(super) cols: Vec<u32>,
    /// Row-major 2×2 blocks.
    pub(super) blocks: Vec<[f64; 4]>,
}

/// Operators with fewer rows than this are applied on one thread. Measured
/// on the benchmark machine (two vCPUs that behave as one core's two
/// hyperthreads, docs/performance.md, "Choices these figures rest on"), one thread is faster up to at least
/// 4 096 rows: R = 6 tensor order 3 took 9.2 s on two and 6.1 s on one,
/// R = 5 order 4 7.5 s and 6.8 s; splitting pays only once a product streams
/// far more than the caches hold.
const PARALLEL_MIN_ROWS: usize = 16_384;

impl BlockCsr {
    pub fn new(system: &KroneckerSystem, terms: &[(usize, Matrix2<f64>)]) -> Self {
        let rows = system.rows;
        let mut per_row: Vec<BTreeMap<u32, [f64; 4]>> = vec![BTreeMap::new(); rows];
        for (pattern, block) in terms {
            for &(r, c, g) in &system.patterns[*pattern] {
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
    pub(crate) fn couples_terms(&self) -> bool {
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
    pub(super) fn diagonal_inverses(&self) -> Option<Vec<Matrix2<f64>>> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_in_parallel_equal_rows_in_order() {
        // a tridiagonal pattern over more rows than the parallel threshold
        let rows = PARALLEL_MIN_ROWS + 1000;
        let mut entries = Vec::new();
        for r in 0..rows as u32 {
            for c in r.saturating_sub(1)..(r + 2).min(rows as u32) {
                entries.push((
                    r,
                    c,
                    1.0 + 0.001 * f64::from(r % 97) - 0.5 * f64::from(c % 3),
                ));
            }
        }
        let system = KroneckerSystem {
            rows,
            patterns: vec![entries],
            mass: vec![(0, Matrix2::new(1.0, 0.2, 0.3, 2.0))],
            damping: Vec::new(),
            stiffness: Vec::new(),
            factors: None,
        };
        let a = BlockCsr::new(&system, &system.mass);
        let x = DVector::from_fn(2 * rows, |i, _| ((i * 7919) % 1013) as f64 / 1013.0 - 0.5);
        let mut parallel = DVector::from_element(2 * rows, 0.25);
        a.apply(1.5, &x, &mut parallel);
        let mut serial = DVector::from_element(2 * rows, 0.25);
        a.rows_into(0, 1.5, x.as_slice(), serial.as_mut_slice());
        assert_eq!(parallel, serial);
    }
}
