//! Vector kernels of the time step, of conjugate gradients and of the dense
//! inverse's product, on slices, compiled per SIMD level: each computes what the sequence of nalgebra
//! calls it replaces computes, element by element in the same order (and
//! reductions with nalgebra's eight partial sums), so results are bit for
//! bit those calls' — in one pass over memory instead of several, and at
//! the machine's vector width instead of the baseline's two lanes.

/// `b·y + a·x` as nalgebra's `axpy` forms it: `a·x` alone when `b` is zero
/// (`y` is then not read).
#[inline(always)]
fn axpy(a: f64, x: f64, b: f64, y: f64) -> f64 {
    if b == 0.0 { a * x } else { a * x + b * y }
}

/// Wilson-θ's step before the mass product: `rhs = θ·r_next + (1 − θ)·r_now`
/// and the mass product's operand `work = ca·a + (cv·v + cu·u)` (Wilson-θ's
/// mass factors: `2a + (a2·v + a0·u)`).
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn wilson_load(
    rhs: &mut [f64],
    work: &mut [f64],
    [r_now, r_next, u, v, a]: [&[f64]; 5],
    theta: f64,
    [cu, cv, ca]: [f64; 3],
) {
    for i in 0..rhs.len().min(work.len()) {
        rhs[i] = axpy(theta, r_next[i], 1.0 - theta, r_now[i]);
        work[i] = axpy(ca, a[i], 1.0, axpy(cv, v[i], cu, u[i]));
    }
}

/// The operand of a mass or damping product, `work = ca·a + (cv·v + cu·u)`
/// (Wilson-θ's damping: `c3·a + (2v + c1·u)`; Newmark's mass and damping:
/// `c3·a + (c2·v + c0·u)` and `c5·a + (c4·v + c1·u)`).
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn operand(work: &mut [f64], [u, v, a]: [&[f64]; 3], [cu, cv, ca]: [f64; 3]) {
    for i in 0..work.len() {
        work[i] = axpy(ca, a[i], 1.0, axpy(cv, v[i], cu, u[i]));
    }
}

/// Wilson-θ's update from `u_θ` (in `rhs`, left as `u_θ − u`): the new
/// acceleration `a4(u_θ − u) + a5·v + a6·a` (into `work` and `a`), then
/// `u += dt·v + a8(a_new + 2a)` and `v += a7(a_new + a)`, each term added
/// in the order the scheme writes it.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn wilson_update(
    rhs: &mut [f64],
    work: &mut [f64],
    [u, v, a]: [&mut [f64]; 3],
    dt: f64,
    c: &super::scheme::WilsonUpdate,
) {
    let twice_dt2_6 = 2.0 * c.dt2_6;
    for i in 0..rhs.len() {
        rhs[i] = axpy(-1.0, u[i], 1.0, rhs[i]);
        let a_new = axpy(c.on_v, v[i], 1.0, axpy(c.lag, rhs[i], c.on_a, a[i]));
        work[i] = a_new;
        let mut ui = axpy(dt, v[i], 1.0, u[i]);
        ui = axpy(c.dt2_6, a_new, 1.0, ui);
        u[i] = axpy(twice_dt2_6, a[i], 1.0, ui);
        v[i] = axpy(c.half_dt, a[i], 1.0, axpy(c.half_dt, a_new, 1.0, v[i]));
        a[i] = a_new;
    }
}

/// Newmark's update from `u_new` (in `rhs`): `a_new = c0(u_new − u) − c2·v
/// − c3·a` (into `work` and `a`), `v += dt(1 − γ)·a + dtγ·a_new`, `u = u_new`.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn newmark_update(
    rhs: &[f64],
    work: &mut [f64],
    [u, v, a]: [&mut [f64]; 3],
    [c0, c2, c3]: [f64; 3],
    dt: f64,
    gamma: f64,
) {
    let (before, after) = (dt * (1.0 - gamma), dt * gamma);
    for i in 0..rhs.len() {
        let mut a_new = axpy(-1.0, u[i], 1.0, rhs[i]) * c0;
        a_new = axpy(-c2, v[i], 1.0, a_new);
        a_new = axpy(-c3, a[i], 1.0, a_new);
        work[i] = a_new;
        v[i] = axpy(after, a_new, 1.0, axpy(before, a[i], 1.0, v[i]));
        u[i] = rhs[i];
        a[i] = a_new;
    }
}

/// `x·y` summed as nalgebra's `dot` sums a dynamic vector: eight partial
/// sums over the chunks of eight, folded `(0 + 4) + (1 + 5) + …`, then the
/// remainder one by one.
#[inline(always)]
fn dot_inline(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (x, y) in xc.zip(yc) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    fold(acc, xr, yr)
}

/// nalgebra's fold of the eight partial sums and the remainder.
#[inline(always)]
fn fold(acc: [f64; 8], xr: &[f64], yr: &[f64]) -> f64 {
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in xr.iter().zip(yr) {
        res += x * y;
    }
    res
}

/// [`dot_inline`] at the machine's vector width.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    dot_inline(x, y)
}

/// `y = A·x` for a column-major `A` of `y.len()` rows whose columns lie
/// `lda` apart in `a` (a block of rows of a taller matrix: `a` starts at
/// the block's first row). Rows go in blocks of 32 held in registers
/// across the columns.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn gemv_strided(y: &mut [f64], a: &[f64], lda: usize, x: &[f64]) {
    const BLOCK: usize = 32;
    let rows = y.len();
    let full = rows / BLOCK * BLOCK;
    for start in (0..full).step_by(BLOCK) {
        let mut acc = [0.0; BLOCK];
        for (j, &xj) in x.iter().enumerate() {
            let c = &a[j * lda + start..j * lda + start + BLOCK];
            for k in 0..BLOCK {
                acc[k] += c[k] * xj;
            }
        }
        y[start..start + BLOCK].copy_from_slice(&acc);
    }
    for (i, yi) in y.iter_mut().enumerate().skip(full) {
        *yi = x
            .iter()
            .enumerate()
            .map(|(j, &xj)| a[j * lda + i] * xj)
            .sum();
    }
}

/// `Σ_j (y_j − trace(u_j))²` with `u_j = t_j·scale − shift` read off
/// `trace` by linear interpolation between its neighbouring values
/// (clamped to its ends): the residuals of a trace sampled at its steps
/// against data at other times.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn interpolated_squares(
    trace: &[f64],
    t: &[f64],
    y: &[f64],
    scale: f64,
    shift: f64,
) -> f64 {
    let Some(n_max) = trace.len().checked_sub(2) else {
        return f64::NAN;
    };
    let mut acc = [0.0; 4];
    let (tc, yc) = (t.chunks_exact(4), y.chunks_exact(4));
    let (tr, yr) = (tc.remainder(), yc.remainder());
    let residual = |t: f64, y: f64| -> f64 {
        let u = t * scale - shift;
        // `as` truncates: the floor for u ≥ 0, and 0 for NaN or u < 0
        let n = (if u > 0.0 { u as usize } else { 0 }).min(n_max);
        let f = (u - n as f64).clamp(0.0, 1.0);
        let r = y - (trace[n] + f * (trace[n + 1] - trace[n]));
        r * r
    };
    for (t, y) in tc.zip(yc) {
        for k in 0..4 {
            acc[k] += residual(t[k], y[k]);
        }
    }
    let tail: f64 = tr.iter().zip(yr).map(|(&t, &y)| residual(t, y)).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The Euclidean norm as nalgebra's `norm` forms it (`√(0 + x·x)`).
pub(crate) fn norm(x: &[f64]) -> f64 {
    (0.0 + dot(x, x)).sqrt()
}

/// `y = a·x + b·y`, nalgebra's `axpy`.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn axpy_into(y: &mut [f64], a: f64, x: &[f64], b: f64) {
    for (y, x) in y.iter_mut().zip(x) {
        *y = axpy(a, *x, b, *y);
    }
}

/// One conjugate-gradient update: `x += step·p`, `r −= step·ap`, and
/// `|r|` of the updated `r` summed in the same pass.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn step_and_norm(x: &mut [f64], r: &mut [f64], step: f64, p: &[f64], ap: &[f64]) -> f64 {
    let n = x.len().min(r.len()).min(p.len()).min(ap.len());
    let full = n / 8 * 8;
    let mut acc = [0.0; 8];
    let chunks = x[..full]
        .chunks_exact_mut(8)
        .zip(r[..full].chunks_exact_mut(8))
        .zip(p.chunks_exact(8).zip(ap.chunks_exact(8)));
    for ((x, r), (p, ap)) in chunks {
        for k in 0..8 {
            x[k] = axpy(step, p[k], 1.0, x[k]);
            r[k] = axpy(-step, ap[k], 1.0, r[k]);
            acc[k] += r[k] * r[k];
        }
    }
    for i in full..n {
        x[i] = axpy(step, p[i], 1.0, x[i]);
        r[i] = axpy(-step, ap[i], 1.0, r[i]);
    }
    (0.0 + fold(acc, &r[full..n], &r[full..n])).sqrt()
}

/// `y = alpha·A·x` for a column-major `A` of `y.len()` rows, as nalgebra's
/// `gemv` with beta = 0 forms it: `y = (alpha·A[:, 0])·x0`, then
/// `y = (alpha·A[:, j])·x_j + y` column by column. Rows go in blocks of 32
/// held in registers across the columns (four independent chains of
/// additions at eight lanes), the rest one by one in the same order.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn gemv(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64]) {
    const BLOCK: usize = 32;
    let rows = y.len();
    if rows == 0 {
        return;
    }
    let Some((&x0, rest)) = x.split_first() else {
        y.fill(0.0);
        return;
    };
    let full = rows / BLOCK * BLOCK;
    for start in (0..full).step_by(BLOCK) {
        let mut acc = [0.0; BLOCK];
        let first = &a[start..start + BLOCK];
        for k in 0..BLOCK {
            acc[k] = alpha * first[k] * x0;
        }
        for (column, &xj) in a[rows..].chunks_exact(rows).zip(rest) {
            let c = &column[start..start + BLOCK];
            for k in 0..BLOCK {
                acc[k] += alpha * c[k] * xj;
            }
        }
        y[start..start + BLOCK].copy_from_slice(&acc);
    }
    for (i, yi) in y.iter_mut().enumerate().skip(full) {
        let mut sum = alpha * a[i] * x0;
        for (column, &xj) in a[rows..].chunks_exact(rows).zip(rest) {
            sum += alpha * column[i] * xj;
        }
        *yi = sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    /// Values of mixed signs and magnitudes, with a zero, so that the order
    /// of additions shows in the last bits.
    fn values(n: usize, seed: u64) -> Vec<f64> {
        (0..n as u64)
            .map(|i| {
                let h = (i + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ seed;
                if i == 3 {
                    0.0
                } else {
                    ((h >> 11) as f64 / (1u64 << 53) as f64 - 0.45) * 10f64.powi((h % 7) as i32 - 3)
                }
            })
            .collect()
    }

    /// Each kernel equals, bit for bit, the nalgebra calls it replaces, on
    /// lengths with and without a remainder of eight (and, for gemv, of its
    /// 32-row blocks) and with the `b = 0` branch of axpy.
    #[test]
    fn kernels_equal_the_nalgebra_calls_bit_for_bit() {
        for n in [2, 7, 8, 37, 8192] {
            let [x, y, z] = [1, 2, 3].map(|s| DVector::from_vec(values(n, s)));
            assert_eq!(
                dot(x.as_slice(), y.as_slice()).to_bits(),
                x.dot(&y).to_bits()
            );
            assert_eq!(norm(x.as_slice()).to_bits(), x.norm().to_bits());
            for b in [1.0, 0.0, -0.4] {
                let mut mine = y.clone();
                axpy_into(mine.as_mut_slice(), 1.7, x.as_slice(), b);
                let mut theirs = y.clone();
                theirs.axpy(1.7, &x, b);
                assert_eq!(mine, theirs, "n {n}, b {b}");
            }
            for rows in [1, 5, 32, 50, 70] {
                let a = nalgebra::DMatrix::from_vec(rows, n, values(rows * n, 4));
                let mut theirs = DVector::from_element(rows, f64::NAN);
                theirs.gemv(1.3, &a, &x, 0.0);
                let mut mine = vec![f64::NAN; rows];
                gemv(&mut mine, 1.3, a.as_slice(), x.as_slice());
                assert_eq!(mine.as_slice(), theirs.as_slice(), "{rows} × {n}");
            }
            let (mut x1, mut r1) = (x.clone(), y.clone());
            let got = step_and_norm(
                x1.as_mut_slice(),
                r1.as_mut_slice(),
                0.3,
                z.as_slice(),
                x.as_slice(),
            );
            let (mut x2, mut r2) = (x.clone(), y.clone());
            x2.axpy(0.3, &z, 1.0);
            r2.axpy(-0.3, &x, 1.0);
            assert_eq!((x1, r1), (x2, r2.clone()));
            assert_eq!(got.to_bits(), r2.norm().to_bits());
        }
    }

    /// The calibration's kernels against their definitions written out: a
    /// block of rows of a taller column-major matrix times a vector (every
    /// block length about the 32-row blocks), and the interpolated
    /// residuals with data before, inside and after the trace.
    #[test]
    fn calibration_kernels_equal_their_definitions() {
        let (steps, terms) = (100, 7);
        let a = values(steps * terms, 5);
        let x = values(terms, 6);
        for (first, rows) in [(0, 100), (3, 32), (10, 65), (99, 1), (40, 0)] {
            let mut mine = vec![f64::NAN; rows];
            gemv_strided(&mut mine, &a[first..], steps, &x);
            for (i, m) in mine.iter().enumerate() {
                let want: f64 = (0..terms).map(|j| a[j * steps + first + i] * x[j]).sum();
                assert!(
                    (m - want).abs() <= 1e-14 * (1.0 + want.abs()),
                    "{first}+{i}"
                );
            }
        }
        let trace = values(50, 7);
        let t: Vec<f64> = (0..23).map(|j| -0.3 + 0.0046 * j as f64).collect();
        let y = values(23, 8);
        let (scale, shift) = (1000.0, -280.0);
        let want: f64 = t
            .iter()
            .zip(&y)
            .map(|(&t, &y)| {
                let u = (t * scale - shift).clamp(0.0, 49.0);
                let n = (u.floor() as usize).min(48);
                let m = trace[n] + (u - n as f64) * (trace[n + 1] - trace[n]);
                (y - m) * (y - m)
            })
            .sum();
        let got = interpolated_squares(&trace, &t, &y, scale, shift);
        assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
        assert!(interpolated_squares(&trace[..1], &t, &y, scale, shift).is_nan());
    }
}
