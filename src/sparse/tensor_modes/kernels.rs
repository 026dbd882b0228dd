//! The kernels of the factor-by-factor products: one pass of a (radix ×
//! radix) matrix of 2×2 blocks along one mode of the vector, on slices,
//! compiled per SIMD level. `modes.rs` decides which pass runs where.

/// `out += alpha·(I ⊗ W)·u` along the last mode: each segment of `m`
/// doubles plus a dense (m × m) matrix, column by column (the segment
/// length fixed at compile time for the common radices, so each column
/// is a few full vector operations).
pub(super) fn mix_last(columns: &[f64], alpha: f64, m: usize, u: &[f64], out: &mut [f64]) {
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

/// Radices whose last two modes are mixed in one pass: those whose last-mode
/// segment (2·radix doubles) `mix_last` handles at a fixed length, so the
/// fused pass repeats its operations exactly.
pub(super) const TAIL_RADICES: [usize; 5] = [2, 3, 4, 5, 6];

/// The two mixings along the last two modes in one pass: each segment of
/// radix² 2-vectors is read once, both mixings' sums are formed in
/// registers in the order the two separate passes would add them
/// (`mix_last_fixed`, then `mix_along`'s chunks, or the reverse), and it is
/// written once. Bit for bit the two passes, with half the memory traffic
/// and loop overhead. `columns`: the last mode's mixing (`dense_columns`);
/// `rows`: the second-to-last mode's; `last_first`: their order in the node.
pub(super) fn mix_tail(
    columns: &[f64],
    rows: &[Vec<(usize, [f64; 4])>],
    last_first: bool,
    alpha: f64,
    radix: usize,
    u: &[f64],
    out: &mut [f64],
) {
    match (radix, last_first) {
        (2, true) => mix_tail_fixed::<2, 4, true>(columns, rows, alpha, u, out),
        (2, false) => mix_tail_fixed::<2, 4, false>(columns, rows, alpha, u, out),
        (3, true) => mix_tail_fixed::<3, 6, true>(columns, rows, alpha, u, out),
        (3, false) => mix_tail_fixed::<3, 6, false>(columns, rows, alpha, u, out),
        (4, true) => mix_tail_fixed::<4, 8, true>(columns, rows, alpha, u, out),
        (4, false) => mix_tail_fixed::<4, 8, false>(columns, rows, alpha, u, out),
        (5, true) => mix_tail_fixed::<5, 10, true>(columns, rows, alpha, u, out),
        (5, false) => mix_tail_fixed::<5, 10, false>(columns, rows, alpha, u, out),
        (6, true) => mix_tail_fixed::<6, 12, true>(columns, rows, alpha, u, out),
        (6, false) => mix_tail_fixed::<6, 12, false>(columns, rows, alpha, u, out),
        _ => unreachable!("fused only for TAIL_RADICES"),
    }
}

/// [`mix_tail`] for radix `N` (segments of `M = 2N` doubles along the last
/// mode). A row's blocks along the second-to-last mode act lane-wise, as in
/// `mix_along`: `acc[j] += d[j]·x[j] + o[j]·x[j ^ 1]`, which its pair-by-pair
/// tail also computes (the two products' sum commutes exactly).
#[multiversion::multiversion(targets = "simd")]
fn mix_tail_fixed<const N: usize, const M: usize, const LAST_FIRST: bool>(
    columns: &[f64],
    rows: &[Vec<(usize, [f64; 4])>],
    alpha: f64,
    u: &[f64],
    out: &mut [f64],
) {
    // the scaled columns as a local array (built by a helper returning the
    // array, the kernel measured 7 % slower at R = 6)
    let mut scaled = [[0.0; M]; M];
    for (to, column) in scaled.iter_mut().zip(columns.chunks_exact(M)) {
        for r in 0..M {
            to[r] = alpha * column[r];
        }
    }
    let mut wide: [[TailBlock<M>; N]; N] = [[(0, [0.0; M], [0.0; M]); N]; N];
    let mut count = [0usize; N];
    for ((to, n), row) in wide.iter_mut().zip(&mut count).zip(rows) {
        *n = row.len();
        for (t, &(b, w)) in to.iter_mut().zip(row) {
            let (diagonal, off) = lanes(w.map(|v| alpha * v));
            *t = (b, diagonal, off);
        }
    }
    for (src, dst) in u.chunks_exact(N * M).zip(out.chunks_exact_mut(N * M)) {
        for ((d, x), (row, &n)) in dst
            .chunks_exact_mut(M)
            .zip(src.chunks_exact(M))
            .zip(wide.iter().zip(&count))
        {
            let mut acc: [f64; M] = (&*d).try_into().expect("M doubles");
            let x: &[f64; M] = x.try_into().expect("M doubles");
            if LAST_FIRST {
                tail_last(&mut acc, x, &scaled);
                tail_along(&mut acc, src, &row[..n]);
            } else {
                tail_along(&mut acc, src, &row[..n]);
                tail_last(&mut acc, x, &scaled);
            }
            d.copy_from_slice(&acc);
        }
    }
}

/// `mix_last_fixed`'s sums on one row of a segment (inlined into the
/// multiversioned caller, which gives it its SIMD level).
#[inline(always)]
fn tail_last<const M: usize>(acc: &mut [f64; M], x: &[f64; M], columns: &[[f64; M]; M]) {
    for (column, &s) in columns.iter().zip(x) {
        for r in 0..M {
            acc[r] += column[r] * s;
        }
    }
}

/// `mix_along`'s sums along the second-to-last mode on one row of a
/// segment, reading the segment's rows `b`.
#[inline(always)]
fn tail_along<const M: usize>(acc: &mut [f64; M], segment: &[f64], blocks: &[TailBlock<M>]) {
    for (b, d, o) in blocks {
        let x: &[f64; M] = segment[b * M..(b + 1) * M].try_into().expect("M doubles");
        for j in 0..M {
            acc[j] += d[j] * x[j] + o[j] * x[j ^ 1];
        }
    }
}

/// A block of a row along the second-to-last mode: column, diagonal and
/// off-diagonal over a segment's `M` lanes.
type TailBlock<const M: usize> = (usize, [f64; M], [f64; M]);

/// `out[k] += W·u[k]` for every 2-vector k (vectorised eight doubles at a
/// time: the diagonal of W times u, its off-diagonal times u pair-swapped).
#[inline(always)]
pub(super) fn mix_pairs(out: &mut [f64], u: &[f64], w: [f64; 4]) {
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

/// A 2×2 block (row-major) as its diagonal and its off-diagonal over `L`
/// lanes of 2-vectors: `out[j] += diagonal[j]·x[j] + off[j]·x[j ^ 1]`.
pub(super) fn lanes<const L: usize>(w: [f64; 4]) -> ([f64; L], [f64; L]) {
    (
        std::array::from_fn(|j| if j % 2 == 0 { w[0] } else { w[3] }),
        std::array::from_fn(|j| if j % 2 == 0 { w[1] } else { w[2] }),
    )
}

/// A block of a mixing row: column, diagonal and off-diagonal in 8 lanes.
pub(super) type WideBlock = (usize, [f64; 8], [f64; 8]);

/// `alpha·W` with each block as its diagonal and off-diagonal spread over
/// 8 lanes.
pub(super) fn widen(rows: &[Vec<(usize, [f64; 4])>], alpha: f64) -> Vec<Vec<WideBlock>> {
    rows.iter()
        .map(|row| {
            row.iter()
                .map(|&(b, w)| {
                    let (diagonal, off) = lanes(w.map(|v| alpha * v));
                    (b, diagonal, off)
                })
                .collect()
        })
        .collect()
}

/// `out += (I ⊗ W ⊗ I)·u`, W of 2×2 blocks ([`widen`], `alpha` applied)
/// along the mode whose indices are `inner` doubles apart: each
/// eight-double chunk of an output row is summed over the row's blocks in
/// registers and added once; a tail
/// shorter than eight (radices whose powers are not multiples of four) pair
/// by pair.
#[multiversion::multiversion(targets = "simd")]
pub(super) fn mix_along(wide: &[Vec<WideBlock>], inner: usize, u: &[f64], out: &mut [f64]) {
    let n = wide.len();
    let full = inner / 8 * 8;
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
pub(super) fn along_mode(t: &[Vec<(usize, f64)>], inner: usize, input: &[f64], output: &mut [f64]) {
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
