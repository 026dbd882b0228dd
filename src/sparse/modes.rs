//! `Σ_e G_e ⊗ B_e` applied factor by factor when every pattern is itself a
//! Kronecker product over the modes of a tensor index space,
//! `G_e = ⊗_v T_{e,v}` (a tensor polynomial-chaos basis): each product
//! walks a trie of the patterns' factors, applying one small univariate
//! matrix along one mode at a time, so it reads the vectors and a few
//! (radix × radix) tables instead of the expanded pattern.

use super::block::TensorFactors;
use nalgebra::{DVector, Matrix2};
use std::sync::Mutex;

/// The trie as the patterns give it: a node's block is the sum of the
/// terms whose factors are exactly the path to it.
#[derive(Debug, Default)]
struct PathNode {
    block: Option<[f64; 4]>,
    children: Vec<(usize, usize, PathNode)>,
}

/// One pass along `mode`: `out[o, a, k] += Σ_b W[a][b]·u[o, b, k]`, each
/// `W[a][b]` a 2×2 block acting on the 2-vector k (row-major blocks).
#[derive(Debug)]
struct Mixing {
    mode: usize,
    rows: Vec<Vec<(usize, [f64; 4])>>,
    /// Along the last mode, W as a dense (2n × 2n) matrix by columns: its
    /// segments of 2n doubles are contiguous and too short for `rows`.
    last: Option<Vec<f64>>,
}

/// A trie node compiled for products. Its input is the operand with the
/// path's factors applied. The children that end there are fused by mode
/// into one [`Mixing`] each (`Σ_t T_t ⊗ B_t` along that mode, the node's
/// own block on its diagonal); children with children of their own get
/// the factor applied into a buffer and are visited in turn.
#[derive(Debug, Default)]
struct Node {
    /// The node's own block when there is no mixing to fold it into.
    block: Option<[f64; 4]>,
    mixings: Vec<Mixing>,
    deeper: Vec<(usize, usize, Node)>,
}

/// A sum `Σ_e (⊗_v T_{e,v}) ⊗ B_e` ready for products factor by factor.
#[derive(Debug)]
pub struct ModeOperator {
    radix: usize,
    modes: usize,
    /// Each table's nonzeros by row: `rows[t][a]` = [(b, T[a, b])].
    rows: Vec<Vec<Vec<(usize, f64)>>>,
    root: Node,
    /// One vector per level of `deeper` nodes, reused across products.
    buffers: Mutex<Vec<Vec<f64>>>,
}

fn add_block(to: &mut [f64; 4], scale: f64, block: &[f64; 4]) {
    for (t, b) in to.iter_mut().zip(block) {
        *t += scale * b;
    }
}

impl ModeOperator {
    /// The operator of `terms` (pattern index, block) over `factors`.
    pub fn new(factors: &TensorFactors, terms: &[(usize, Matrix2<f64>)]) -> Self {
        let mut trie = PathNode::default();
        for (pattern, block) in terms {
            let mut node = &mut trie;
            for &(mode, table) in &factors.patterns[*pattern] {
                let at = match node
                    .children
                    .iter()
                    .position(|(m, t, _)| (*m, *t) == (mode, table))
                {
                    Some(i) => i,
                    None => {
                        node.children.push((mode, table, PathNode::default()));
                        node.children.len() - 1
                    }
                };
                node = &mut node.children[at].2;
            }
            let b = [block[(0, 0)], block[(0, 1)], block[(1, 0)], block[(1, 1)]];
            add_block(node.block.get_or_insert([0.0; 4]), 1.0, &b);
        }
        let n = factors.radix;
        let rows: Vec<Vec<Vec<(usize, f64)>>> = factors
            .tables
            .iter()
            .map(|t| {
                (0..n)
                    .map(|a| {
                        (0..n)
                            .filter(|&b| t[a * n + b] != 0.0)
                            .map(|b| (b, t[a * n + b]))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let root = compile(trie, &rows, n, factors.modes);
        let len = 2 * n.pow(factors.modes as u32);
        Self {
            radix: n,
            modes: factors.modes,
            rows,
            buffers: Mutex::new(vec![vec![0.0; len]; depth(&root)]),
            root,
        }
    }

    /// `out += alpha·A·x`.
    pub fn apply(&self, alpha: f64, x: &DVector<f64>, out: &mut DVector<f64>) {
        let mut buffers = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
        self.visit(
            &self.root,
            alpha,
            x.as_slice(),
            &mut buffers,
            out.as_mut_slice(),
        );
    }

    fn visit(
        &self,
        node: &Node,
        alpha: f64,
        input: &[f64],
        buffers: &mut [Vec<f64>],
        out: &mut [f64],
    ) {
        if let Some(b) = node.block {
            mix_pairs(out, input, b.map(|v| alpha * v));
        }
        for m in &node.mixings {
            match &m.last {
                Some(columns) => mix_last(columns, alpha, 2 * self.radix, input, out),
                None => mix_along(&m.rows, alpha, self.inner(m.mode), input, out),
            }
        }
        if node.deeper.is_empty() {
            return;
        }
        let (here, below) = buffers
            .split_first_mut()
            .expect("one buffer per trie level");
        for (mode, table, child) in &node.deeper {
            along_mode(&self.rows[*table], self.inner(*mode), input, here);
            self.visit(child, alpha, here, below, out);
        }
    }

    /// Doubles from one index of `mode` to the next.
    fn inner(&self, mode: usize) -> usize {
        2 * self.radix.pow((self.modes - 1 - mode) as u32)
    }
}

/// Fuse a path node's ending children into mixings, by mode.
fn compile(node: PathNode, rows: &[Vec<Vec<(usize, f64)>>], n: usize, modes: usize) -> Node {
    let mut mixings: Vec<Mixing> = Vec::new();
    let mut deeper = Vec::new();
    for (mode, table, child) in node.children {
        if !child.children.is_empty() {
            deeper.push((mode, table, compile(child, rows, n, modes)));
            continue;
        }
        let block = child.block.expect("a trie leaf holds a term");
        let at = match mixings.iter().position(|m| m.mode == mode) {
            Some(i) => i,
            None => {
                mixings.push(Mixing {
                    mode,
                    rows: vec![Vec::new(); n],
                    last: None,
                });
                mixings.len() - 1
            }
        };
        for (a, row) in rows[table].iter().enumerate() {
            for &(b, t) in row {
                add_to(&mut mixings[at].rows[a], b, t, &block);
            }
        }
    }
    let mut block = node.block;
    if let (Some(b), Some(first)) = (block, mixings.first_mut()) {
        for a in 0..n {
            add_to(&mut first.rows[a], a, 1.0, &b);
        }
        block = None;
    }
    for m in &mut mixings {
        if m.mode + 1 == modes {
            m.last = Some(dense_columns(&m.rows));
        }
    }
    Node {
        block,
        mixings,
        deeper,
    }
}

/// W of 2×2 blocks as a dense matrix by columns (entry (r, c) at c·2n + r).
fn dense_columns(rows: &[Vec<(usize, [f64; 4])>]) -> Vec<f64> {
    let m = 2 * rows.len();
    let mut out = vec![0.0; m * m];
    for (a, row) in rows.iter().enumerate() {
        for &(b, w) in row {
            out[2 * b * m + 2 * a] = w[0];
            out[(2 * b + 1) * m + 2 * a] = w[1];
            out[2 * b * m + 2 * a + 1] = w[2];
            out[(2 * b + 1) * m + 2 * a + 1] = w[3];
        }
    }
    out
}

/// `out += alpha·(I ⊗ W)·u` along the last mode: each segment of `m`
/// doubles plus a dense (m × m) matrix, column by column (the segment
/// length fixed at compile time for the common radices, so each column
/// is a few full vector operations).
fn mix_last(columns: &[f64], alpha: f64, m: usize, u: &[f64], out: &mut [f64]) {
    match m {
        4 => mix_last_fixed::<4>(columns, alpha, u, out),
        6 => mix_last_fixed::<6>(columns, alpha, u, out),
        8 => mix_last_fixed::<8>(columns, alpha, u, out),
        10 => mix_last_fixed::<10>(columns, alpha, u, out),
        12 => mix_last_fixed::<12>(columns, alpha, u, out),
        _ => mix_last_any(columns, alpha, m, u, out),
    }
}

#[multiversion::multiversion(targets = "simd")]
fn mix_last_fixed<const M: usize>(columns: &[f64], alpha: f64, u: &[f64], out: &mut [f64]) {
    let columns: Vec<[f64; M]> = columns
        .chunks_exact(M)
        .map(|c| std::array::from_fn(|r| alpha * c[r]))
        .collect();
    for (src, dst) in u.chunks_exact(M).zip(out.chunks_exact_mut(M)) {
        let mut acc: [f64; M] = dst.try_into().expect("chunks of M");
        for (column, &s) in columns.iter().zip(src) {
            for r in 0..M {
                acc[r] += column[r] * s;
            }
        }
        dst.copy_from_slice(&acc);
    }
}

#[multiversion::multiversion(targets = "simd")]
fn mix_last_any(columns: &[f64], alpha: f64, m: usize, u: &[f64], out: &mut [f64]) {
    for (src, dst) in u.chunks_exact(m).zip(out.chunks_exact_mut(m)) {
        for (column, &s) in columns.chunks_exact(m).zip(src) {
            let s = alpha * s;
            for (d, c) in dst.iter_mut().zip(column) {
                *d += c * s;
            }
        }
    }
}

fn add_to(row: &mut Vec<(usize, [f64; 4])>, b: usize, scale: f64, block: &[f64; 4]) {
    match row.iter_mut().find(|(c, _)| *c == b) {
        Some((_, w)) => add_block(w, scale, block),
        None => {
            let mut w = [0.0; 4];
            add_block(&mut w, scale, block);
            row.push((b, w));
            row.sort_by_key(|(c, _)| *c);
        }
    }
}

fn depth(node: &Node) -> usize {
    node.deeper
        .iter()
        .map(|(_, _, c)| 1 + depth(c))
        .max()
        .unwrap_or(0)
}

/// `out[k] += W·u[k]` for every 2-vector k (vectorised eight doubles at a
/// time: the diagonal of W times u, its off-diagonal times u pair-swapped).
#[inline(always)]
fn mix_pairs(out: &mut [f64], u: &[f64], w: [f64; 4]) {
    let diagonal = [w[0], w[3]];
    let off = [w[1], w[2]];
    let mut o8 = out.chunks_exact_mut(8);
    let mut u8 = u.chunks_exact(8);
    for (o, u) in (&mut o8).zip(&mut u8) {
        for j in 0..8 {
            o[j] += diagonal[j & 1] * u[j] + off[j & 1] * u[j ^ 1];
        }
    }
    for (o, u) in o8
        .into_remainder()
        .chunks_exact_mut(2)
        .zip(u8.remainder().chunks_exact(2))
    {
        o[0] += w[0] * u[0] + w[1] * u[1];
        o[1] += w[2] * u[0] + w[3] * u[1];
    }
}

/// A block of a mixing row: column, diagonal and off-diagonal in 8 lanes.
type WideBlock = (usize, [f64; 8], [f64; 8]);

/// `out += alpha·(I ⊗ W ⊗ I)·u`, W of 2×2 blocks along the mode whose
/// indices are `inner` doubles apart: each eight-double chunk of an output
/// row is summed over the row's blocks in registers and added once; a tail
/// shorter than eight (radices whose powers are not multiples of four) pair
/// by pair.
#[multiversion::multiversion(targets = "simd")]
fn mix_along(
    rows: &[Vec<(usize, [f64; 4])>],
    alpha: f64,
    inner: usize,
    u: &[f64],
    out: &mut [f64],
) {
    let n = rows.len();
    let full = inner / 8 * 8;
    // each block as its diagonal and off-diagonal spread over 8 lanes
    let wide: Vec<Vec<WideBlock>> = rows
        .iter()
        .map(|row| {
            row.iter()
                .map(|&(b, w)| {
                    let w = w.map(|v| alpha * v);
                    let diagonal = std::array::from_fn(|j| if j % 2 == 0 { w[0] } else { w[3] });
                    let off = std::array::from_fn(|j| if j % 2 == 0 { w[1] } else { w[2] });
                    (b, diagonal, off)
                })
                .collect()
        })
        .collect();
    for (src, dst) in u
        .chunks_exact(n * inner)
        .zip(out.chunks_exact_mut(n * inner))
    {
        for (a, row) in wide.iter().enumerate() {
            let d = &mut dst[a * inner..(a + 1) * inner];
            for (c, o) in d[..full].chunks_exact_mut(8).enumerate() {
                let mut acc: [f64; 8] = o.try_into().expect("chunks of 8");
                for (b, diagonal, off) in row {
                    let at = b * inner + 8 * c;
                    let x: &[f64; 8] = src[at..at + 8].try_into().expect("8 doubles");
                    for j in 0..8 {
                        acc[j] += diagonal[j] * x[j] + off[j] * x[j ^ 1];
                    }
                }
                o.copy_from_slice(&acc);
            }
            for (b, diagonal, off) in row.iter().filter(|_| full < inner) {
                let w = [diagonal[0], off[0], off[1], diagonal[1]];
                let x = &src[b * inner + full..(b + 1) * inner];
                for (o, x) in d[full..].chunks_exact_mut(2).zip(x.chunks_exact(2)) {
                    o[0] += w[0] * x[0] + w[1] * x[1];
                    o[1] += w[2] * x[0] + w[3] * x[1];
                }
            }
        }
    }
}

/// `output = (I ⊗ T ⊗ I)·input` with T along the mode whose indices are
/// `inner` doubles apart.
#[multiversion::multiversion(targets = "simd")]
fn along_mode(t: &[Vec<(usize, f64)>], inner: usize, input: &[f64], output: &mut [f64]) {
    let n = t.len();
    for (src, dst) in input
        .chunks_exact(n * inner)
        .zip(output.chunks_exact_mut(n * inner))
    {
        for (a, row) in t.iter().enumerate() {
            let d = &mut dst[a * inner..(a + 1) * inner];
            match row.split_first() {
                None => d.fill(0.0),
                Some((&(b, g), rest)) => {
                    for (d, s) in d.iter_mut().zip(&src[b * inner..(b + 1) * inner]) {
                        *d = g * s;
                    }
                    for &(b, g) in rest {
                        for (d, s) in d.iter_mut().zip(&src[b * inner..(b + 1) * inner]) {
                            *d += g * s;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::block::KroneckerSystem;
    use super::*;

    /// A system of `modes` (≥ 2) modes of `radix`, unsymmetric blocks,
    /// patterns with no, one and two factors (one of them along the last
    /// mode) and, from three modes, a node whose own block has no mixing to
    /// fold into: the factor-by-factor product equals the product by the
    /// expanded patterns. Radix 3 takes the fixed-length last-mode kernel
    /// and the pair-by-pair tail, 4 the eight-double chunks only, 7 both
    /// and the general last-mode kernel.
    fn compare(radix: usize, modes: usize) {
        let nn = radix * radix;
        let t = |s: f64| -> Vec<f64> {
            (0..nn)
                .map(|i| {
                    if i % 4 == 2 {
                        0.0
                    } else {
                        s * (1.0 + i as f64)
                    }
                })
                .collect()
        };
        let last = modes - 1;
        let factors = TensorFactors {
            radix,
            modes,
            tables: vec![t(0.3), t(-0.7), t(1.1)],
            patterns: vec![
                vec![],
                vec![(0, 0)],
                vec![(modes - 2, 1), (last, 2)],
                vec![(0, 2), (last, 0)],
                vec![(last, 1)],
            ],
        };
        let mut factors = factors;
        if modes >= 3 {
            // a node with a block of its own and only deeper children: the
            // block-diagonal pass
            factors.patterns.push(vec![(0, 1)]);
            factors.patterns.push(vec![(0, 1), (1, 0), (last, 0)]);
        }
        let rows = radix.pow(modes as u32);
        let patterns: Vec<_> = (0..factors.patterns.len())
            .map(|p| factors.expand(p))
            .collect();
        let terms = vec![
            // unsymmetric blocks, so that a transposed block shows
            (0, Matrix2::new(2.0, 0.1, -0.3, 3.0)),
            (1, Matrix2::new(0.5, -0.2, 0.6, 0.4)),
            (2, Matrix2::new(-1.0, 0.3, 0.8, 0.7)),
            (3, Matrix2::new(0.2, 0.0, 0.5, -0.6)),
            (4, Matrix2::new(0.9, 0.4, -0.7, 0.1)),
            (5, Matrix2::new(0.3, -0.5, 0.2, 1.2)),
            (6, Matrix2::new(-0.4, 0.1, 0.9, 0.6)),
        ];
        let terms: Vec<_> = terms
            .into_iter()
            .filter(|(p, _)| *p < factors.patterns.len())
            .collect();
        let system = KroneckerSystem {
            rows,
            patterns,
            mass: terms.clone(),
            damping: Vec::new(),
            stiffness: Vec::new(),
            factors: Some(factors.clone()),
        };
        let n = 2 * rows;
        let x = DVector::from_fn(n, |i, _| ((i * 37) % 23) as f64 / 23.0 - 0.4);
        let mut expected = DVector::from_element(n, 0.5);
        expected += 1.5 * system.dense(&terms) * &x;
        let mut got = DVector::from_element(n, 0.5);
        ModeOperator::new(&factors, &terms).apply(1.5, &x, &mut got);
        // sums of ≤ 50 terms of size ≤ 100: rounding is ~1e-13 of them
        let scale = expected.amax();
        assert!(
            (&got - &expected).amax() < 1e-13 * scale,
            "radix {radix}, {modes} modes: {}",
            (got - expected).amax()
        );
    }

    #[test]
    fn factor_by_factor_equals_the_expanded_product() {
        compare(3, 3);
        compare(4, 3);
        compare(7, 2);
        compare(2, 2);
    }
}
