//! Gauss quadrature from a Jacobi matrix (Golub–Welsch, 1969).
//!
//! Owns nothing elevator-specific: given the recurrence coefficients of the
//! orthonormal polynomials of a probability measure, it returns the n-point
//! Gauss rule, exact for polynomials of degree 2n − 1.

use nalgebra::{DMatrix, SymmetricEigen};

/// A quadrature rule for a probability measure: `E[g] ≈ Σ w_i g(x_i)`, `Σ w_i = 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub nodes: Vec<f64>,
    pub weights: Vec<f64>,
}

impl Rule {
    /// `Σ w_i g(x_i)`.
    pub fn integrate(&self, mut g: impl FnMut(f64) -> f64) -> f64 {
        self.nodes
            .iter()
            .zip(&self.weights)
            .map(|(&x, &w)| w * g(x))
            .sum()
    }
}

/// The n-point Gauss rule of the measure whose orthonormal polynomials obey
/// `x p_k = b_{k+1} p_{k+1} + a_k p_k + b_k p_{k−1}`; `diagonal(k) = a_k`,
/// `off_diagonal(k) = b_k` for k ≥ 1.
pub(crate) fn golub_welsch(
    n: usize,
    diagonal: impl Fn(usize) -> f64,
    off_diagonal: impl Fn(usize) -> f64,
) -> Rule {
    assert!(n >= 1, "a quadrature rule needs at least one node");
    let mut jacobi = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        jacobi[(k, k)] = diagonal(k);
        if k + 1 < n {
            let b = off_diagonal(k + 1);
            jacobi[(k, k + 1)] = b;
            jacobi[(k + 1, k)] = b;
        }
    }
    let eigen = SymmetricEigen::new(jacobi);
    let mut pairs: Vec<(f64, f64)> = (0..n)
        .map(|i| (eigen.eigenvalues[i], eigen.eigenvectors[(0, i)].powi(2)))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = pairs.iter().map(|p| p.1).sum();
    Rule {
        nodes: pairs.iter().map(|p| p.0).collect(),
        weights: pairs.iter().map(|p| p.1 / total).collect(),
    }
}

/// Gauss–Legendre rule for `∫_lo^hi g(x) dx` (not normalised).
pub(crate) fn integrate_interval(n: usize, lo: f64, hi: f64, mut g: impl FnMut(f64) -> f64) -> f64 {
    let rule = golub_welsch(
        n,
        |_| 0.0,
        |k| {
            let k = k as f64;
            k / (4.0 * k * k - 1.0).sqrt()
        },
    );
    let half = 0.5 * (hi - lo);
    (hi - lo) * rule.integrate(|x| g(lo + half * (x + 1.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legendre_interval_rule_is_exact_to_degree_2n_minus_1() {
        // ∫_0^2 x^7 dx = 2^8/8 = 32, a 4-point rule is exact for degree 7.
        let v = integrate_interval(4, 0.0, 2.0, |x| x.powi(7));
        assert!((v - 32.0).abs() < 1e-12, "{v}");
        // and not for degree 8: ∫_0^2 x^8 = 512/9.
        let v8 = integrate_interval(4, 0.0, 2.0, |x| x.powi(8));
        assert!((v8 - 512.0 / 9.0).abs() > 1e-6);
    }
}
