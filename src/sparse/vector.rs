//! The vector kernels of the conjugate-gradient solves: dot products, norms,
//! axpy, the fused step-and-residual-norm and the dense gemv, each at the
//! machine's vector width and equal bit for bit to the nalgebra calls they
//! replace.

use crate::integrate::vector::axpy;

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
/// Values of mixed signs and magnitudes, with a zero, so that the order
/// of additions shows in the last bits.
pub(crate) fn test_values(n: usize, seed: u64) -> Vec<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    /// Each kernel equals, bit for bit, the nalgebra calls it replaces, on
    /// lengths with and without a remainder of eight (and, for gemv, of its
    /// 32-row blocks) and with the `b = 0` branch of axpy.
    #[test]
    fn kernels_equal_the_nalgebra_calls_bit_for_bit() {
        for n in [2, 7, 8, 37, 8192] {
            let [x, y, z] = [1, 2, 3].map(|s| DVector::from_vec(test_values(n, s)));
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
                let a = nalgebra::DMatrix::from_vec(rows, n, test_values(rows * n, 4));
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
}
