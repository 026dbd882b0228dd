//! `Σ_e G_e ⊗ B_e` applied factor by factor when every pattern is itself a
//! Kronecker product over the modes of a tensor index space,
//! `G_e = ⊗_v T_{e,v}` (a tensor polynomial-chaos basis): each product
//! walks a trie of the patterns' factors, applying one small univariate
//! matrix along one mode at a time, so it reads the vectors and a few
//! (radix × radix) tables instead of the expanded pattern.

mod kernels;

use super::block::TensorFactors;
use kernels::{
    TAIL_RADICES, WideBlock, along_mode, mix_along, mix_last, mix_pairs, mix_tail, widen,
};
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
    /// `rows` in lane layout for `mix_along` (alpha = 1, the products'
    /// usual scale, so that most products build nothing).
    wide: Vec<Vec<WideBlock>>,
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
    /// `i` when mixings `i` and `i + 1` run along the last two modes and
    /// are applied in one pass ([`mix_tail`]).
    tail: Option<usize>,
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
        let mut mixings = node.mixings.iter().enumerate();
        while let Some((i, m)) = mixings.next() {
            let inner = self.inner(m.mode);
            if node.tail == Some(i) {
                let (_, other) = mixings.next().expect("a tail is a pair");
                self.mix_tail([m, other], alpha, input, out);
                continue;
            }
            match &m.last {
                Some(columns) => mix_last(columns, alpha, 2 * self.radix, input, out),
                None if alpha == 1.0 => {
                    debug_assert_eq!(m.wide.len(), m.rows.len(), "lane layout built");
                    mix_along(&m.wide, inner, input, out)
                }
                None => mix_along(&widen(&m.rows, alpha), inner, input, out),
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

    /// A node's mixings along the last two modes, in their order, in one
    /// pass.
    fn mix_tail(&self, pair: [&Mixing; 2], alpha: f64, input: &[f64], out: &mut [f64]) {
        let last_first = pair[0].last.is_some();
        let [last, along] = if last_first { pair } else { [pair[1], pair[0]] };
        let columns = last
            .last
            .as_deref()
            .expect("one of a tail is the last mode");
        mix_tail(
            columns,
            &along.rows,
            last_first,
            alpha,
            self.radix,
            input,
            out,
        );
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
                    wide: Vec::new(),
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
    let tail = (TAIL_RADICES.contains(&n) && modes >= 2)
        .then(|| {
            mixings
                .windows(2)
                .position(|w| w[0].mode.min(w[1].mode) + 2 == modes)
        })
        .flatten();
    for (i, m) in mixings.iter_mut().enumerate() {
        if m.mode + 1 == modes {
            m.last = Some(dense_columns(&m.rows));
        } else if tail.is_none_or(|t| i != t && i != t + 1) {
            // a tail pair's mixing reads its rows, not a lane layout
            m.wide = widen(&m.rows, 1.0);
        }
    }
    Node {
        block,
        mixings,
        tail,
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

#[cfg(test)]
mod tests {
    use super::super::block::KroneckerSystem;
    use super::*;

    /// Terms for patterns 0 to 6 with unsymmetric blocks, so that a
    /// transposed block shows.
    fn unsymmetric_terms() -> Vec<(usize, Matrix2<f64>)> {
        vec![
            (0, Matrix2::new(2.0, 0.1, -0.3, 3.0)),
            (1, Matrix2::new(0.5, -0.2, 0.6, 0.4)),
            (2, Matrix2::new(-1.0, 0.3, 0.8, 0.7)),
            (3, Matrix2::new(0.2, 0.0, 0.5, -0.6)),
            (4, Matrix2::new(0.9, 0.4, -0.7, 0.1)),
            (5, Matrix2::new(0.3, -0.5, 0.2, 1.2)),
            (6, Matrix2::new(-0.4, 0.1, 0.9, 0.6)),
        ]
    }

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
        let terms: Vec<_> = unsymmetric_terms()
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

    impl Node {
        /// The node with its pairs applied as separate passes (each
        /// mixing then needs the lane layout a pair does without).
        fn without_tails(mut self) -> Self {
            self.tail = None;
            for m in self.mixings.iter_mut().filter(|m| m.last.is_none()) {
                m.wide = widen(&m.rows, 1.0);
            }
            self.deeper = self
                .deeper
                .into_iter()
                .map(|(m, t, c)| (m, t, c.without_tails()))
                .collect();
            self
        }
    }

    /// The fused pass over the last two modes adds exactly what the two
    /// separate passes add, bit for bit: radices 2 to 6 (every fixed
    /// segment length), both orders of the pair, at the root and below a
    /// factor along mode 0, with a node block folded into the pair's first
    /// mixing, and for alpha = 1 (the cached lane layout) and 0.7.
    #[test]
    fn fused_last_two_modes_equal_the_separate_passes_bit_for_bit() {
        for radix in 2..=6 {
            let nn = radix * radix;
            let t =
                |s: f64| -> Vec<f64> { (0..nn).map(|i| s * (1.0 + (i * 7 % 5) as f64)).collect() };
            let factors = TensorFactors {
                radix,
                modes: 3,
                tables: vec![t(0.3), t(-0.7)],
                patterns: vec![
                    vec![],
                    vec![(2, 0)],
                    vec![(1, 1)],
                    vec![(0, 0), (1, 0)],
                    vec![(0, 0), (2, 1)],
                ],
            };
            let terms: Vec<_> = unsymmetric_terms().into_iter().take(5).collect();
            // the pair in both orders: last mode first, then second to last
            for order in [terms.clone(), terms.iter().rev().cloned().collect()] {
                let fused = ModeOperator::new(&factors, &order);
                assert!(
                    fused.root.tail.is_some(),
                    "radix {radix}: fused at the root"
                );
                let n = 2 * radix.pow(3);
                let x = DVector::from_fn(n, |i, _| ((i * 37) % 23) as f64 / 23.0 - 0.4);
                let mut separate = ModeOperator::new(&factors, &order);
                separate.root = std::mem::take(&mut separate.root).without_tails();
                for alpha in [1.0, 0.7] {
                    let mut a = DVector::from_element(n, 0.5);
                    let mut b = a.clone();
                    fused.apply(alpha, &x, &mut a);
                    separate.apply(alpha, &x, &mut b);
                    assert_eq!(a, b, "radix {radix}, alpha {alpha}");
                }
            }
        }
    }

    #[test]
    fn factor_by_factor_equals_the_expanded_product() {
        compare(3, 3);
        compare(4, 3);
        compare(7, 2);
        compare(2, 2);
    }
}
