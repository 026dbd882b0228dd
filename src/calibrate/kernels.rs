//! The calibration likelihood's kernels at the machine's vector width: a
//! strided block of the surrogate's coefficients times ψ, and the squared
//! residuals of a trace interpolated at the measured instants.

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::vector::test_values as values;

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
