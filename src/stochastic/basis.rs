//! Orthonormal polynomial families, their Gauss rules, multi-index sets and
//! the random variables of a scenario (docs/model.md §5).
//!
//! Polynomials are evaluated through the three-term recurrence of their
//! orthonormal form, `x p_k = b_{k+1} p_{k+1} + a_k p_k + b_k p_{k−1}`, with
//! positive leading coefficients; Gauss rules come from the same Jacobi
//! matrix (Golub–Welsch).

use crate::config::{BasisKind, Distribution, Parameter, Scenario};
use crate::quadrature::{Rule, golub_welsch};
pub use crate::validate::sizes::basis_size;
use rand::Rng;
use rand_distr::{Distribution as _, Exp1, StandardNormal};

/// A family of orthogonal polynomials and its probability measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Probabilists' Hermite, ξ ~ N(0, 1).
    Hermite,
    /// Legendre, ξ ~ U(−1, 1).
    Legendre,
    /// Laguerre, ξ ~ Exp(1).
    Laguerre,
}

impl Family {
    /// The family's name as a person writes it.
    pub fn name(self) -> &'static str {
        match self {
            Family::Hermite => "Hermite",
            Family::Legendre => "Legendre",
            Family::Laguerre => "Laguerre",
        }
    }
}

impl Family {
    pub fn of(dist: Distribution) -> Self {
        match dist {
            Distribution::Normal => Family::Hermite,
            Distribution::Uniform => Family::Legendre,
            Distribution::Exponential => Family::Laguerre,
        }
    }

    /// Recurrence diagonal a_k.
    pub fn diagonal(self, k: usize) -> f64 {
        match self {
            Family::Hermite | Family::Legendre => 0.0,
            Family::Laguerre => 2.0 * k as f64 + 1.0,
        }
    }

    /// Recurrence off-diagonal b_k (k ≥ 1).
    pub(crate) fn off_diagonal(self, k: usize) -> f64 {
        let k = k as f64;
        match self {
            Family::Hermite => k.sqrt(),
            Family::Legendre => k / (4.0 * k * k - 1.0).sqrt(),
            Family::Laguerre => k,
        }
    }

    /// E\[ξ\].
    pub fn mean(self) -> f64 {
        match self {
            Family::Hermite | Family::Legendre => 0.0,
            Family::Laguerre => 1.0,
        }
    }

    /// Orthonormal polynomials p_0 … p_n at x.
    pub(crate) fn orthonormal(self, n: usize, x: f64) -> Vec<f64> {
        let mut p = Vec::with_capacity(n + 1);
        p.push(1.0);
        if n >= 1 {
            p.push((x - self.diagonal(0)) / self.off_diagonal(1));
        }
        for k in 1..n {
            let next = ((x - self.diagonal(k)) * p[k] - self.off_diagonal(k) * p[k - 1])
                / self.off_diagonal(k + 1);
            p.push(next);
        }
        p
    }

    /// Derivatives p'_0 … p'_n at x of the orthonormal polynomials, by the
    /// derivative of their recurrence.
    pub(crate) fn orthonormal_derivative(self, n: usize, x: f64) -> Vec<f64> {
        let p = self.orthonormal(n, x);
        let mut d = Vec::with_capacity(n + 1);
        d.push(0.0);
        if n >= 1 {
            d.push(1.0 / self.off_diagonal(1));
        }
        for k in 1..n {
            let next = ((x - self.diagonal(k)) * d[k] + p[k] - self.off_diagonal(k) * d[k - 1])
                / self.off_diagonal(k + 1);
            d.push(next);
        }
        d
    }

    /// The n-point Gauss rule of the family's measure.
    pub fn gauss(self, n: usize) -> Rule {
        golub_welsch(n, |k| self.diagonal(k), |k| self.off_diagonal(k))
    }

    /// One draw of ξ.
    pub fn sample<R: Rng + ?Sized>(self, rng: &mut R) -> f64 {
        match self {
            Family::Hermite => StandardNormal.sample(rng),
            Family::Legendre => {
                // 53 random bits mapped to (−1, 1).
                let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                2.0 * u - 1.0
            }
            Family::Laguerre => Exp1.sample(rng),
        }
    }
}

/// One random car parameter: `p = p̄ + scale·(ξ − E[ξ])`.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomVariable {
    pub parameter: Parameter,
    pub family: Family,
    pub mean: f64,
    /// Standard deviation σ = CV·p̄.
    pub sd: f64,
    /// Multiplier of the centred standard variable (σ, √3σ or σ).
    pub scale: f64,
}

impl RandomVariable {
    pub fn name(&self) -> &'static str {
        self.parameter.name()
    }

    /// The parameter's value for a standard variable ξ.
    pub fn value(&self, xi: f64) -> f64 {
        self.mean + self.scale * (xi - self.family.mean())
    }
}

/// The random variables of a scenario, in `Parameter::ALL` order.
pub fn random_variables(scenario: &Scenario) -> Vec<RandomVariable> {
    Parameter::ALL
        .iter()
        .map(|&q| (q, scenario.random.of(q)))
        .filter(|(_, p)| p.cv > 0.0)
        .map(|(q, p)| {
            let mean = scenario.mean_of(q);
            let sd = p.cv * mean;
            let scale = match p.dist {
                Distribution::Uniform => 3f64.sqrt() * sd,
                Distribution::Normal | Distribution::Exponential => sd,
            };
            RandomVariable {
                parameter: q,
                family: Family::of(p.dist),
                mean,
                sd,
                scale,
            }
        })
        .collect()
}

/// A product basis `ψ_α(ξ) = Π_i p_{α_i}(ξ_i)`; `indices[0]` is the zero index.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    pub families: Vec<Family>,
    pub order: usize,
    pub kind: BasisKind,
    pub indices: Vec<Vec<usize>>,
}

impl Basis {
    /// Tensor: every α with α_i ≤ order, lexicographic (last variable fastest:
    /// the paper's Y_00, Y_01, …). Total: Σα_i ≤ order, graded then lexicographic.
    pub fn new(families: Vec<Family>, order: usize, kind: BasisKind) -> Self {
        let r = families.len();
        let mut indices = Vec::new();
        let mut alpha = vec![0usize; r];
        loop {
            let keep = match kind {
                BasisKind::Tensor => true,
                BasisKind::Total => alpha.iter().sum::<usize>() <= order,
            };
            if keep {
                indices.push(alpha.clone());
            }
            // odometer over [0, order]^r
            let mut i = r;
            loop {
                if i == 0 {
                    if kind == BasisKind::Total {
                        indices.sort_by_key(|a| a.iter().sum::<usize>());
                    }
                    return Self {
                        families,
                        order,
                        kind,
                        indices,
                    };
                }
                i -= 1;
                if alpha[i] < order {
                    alpha[i] += 1;
                    break;
                }
                alpha[i] = 0;
            }
        }
    }

    pub fn len(&self) -> usize {
        self.indices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    pub(crate) fn dims(&self) -> usize {
        self.families.len()
    }

    /// ψ_α(ξ) for every α.
    pub fn evaluate(&self, xi: &[f64]) -> Vec<f64> {
        let tables = self.univariate(xi);
        self.indices
            .iter()
            .map(|alpha| product(&tables, alpha))
            .collect()
    }

    /// ψ_α(ξ) for the terms `which` only, in that order: the values
    /// [`Basis::evaluate`] gives them (a sampler that keeps 64 of 4 096 terms
    /// forms 64 products, not 4 096).
    pub(crate) fn evaluate_terms(&self, xi: &[f64], which: &[usize]) -> Vec<f64> {
        let tables = self.univariate(xi);
        which
            .iter()
            .map(|&a| product(&tables, &self.indices[a]))
            .collect()
    }

    /// Each variable's orthonormal polynomials at its ξ, to the basis order.
    fn univariate(&self, xi: &[f64]) -> Vec<Vec<f64>> {
        self.families
            .iter()
            .zip(xi)
            .map(|(f, &x)| f.orthonormal(self.order, x))
            .collect()
    }
}

/// ψ_α from the univariate values, multiplied in variable order.
fn product(tables: &[Vec<f64>], alpha: &[usize]) -> f64 {
    alpha
        .iter()
        .enumerate()
        .map(|(i, &a)| tables[i][a])
        .product()
}

#[cfg(test)]
mod tests {
    use super::*;

    const FAMILIES: [Family; 3] = [Family::Hermite, Family::Legendre, Family::Laguerre];

    #[test]
    fn orthonormal_by_gauss_quadrature_to_degree_ten() {
        for f in FAMILIES {
            let rule = f.gauss(12);
            let mut gram = [[0.0; 11]; 11];
            for (&x, &w) in rule.nodes.iter().zip(&rule.weights) {
                let p = f.orthonormal(10, x);
                for a in 0..=10 {
                    for b in 0..=10 {
                        gram[a][b] += w * p[a] * p[b];
                    }
                }
            }
            for (a, row) in gram.iter().enumerate() {
                for (b, &g) in row.iter().enumerate() {
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((g - want).abs() < 1e-12, "{f:?} ⟨p{a},p{b}⟩ = {g}");
                }
            }
        }
    }

    /// Closed-form moments E[ξ^k] of each measure.
    fn moment(f: Family, k: u32) -> f64 {
        let fact = |n: u32| (1..=n).map(f64::from).product::<f64>();
        match f {
            Family::Hermite => {
                if k % 2 == 1 {
                    0.0
                } else {
                    (1..k).step_by(2).map(f64::from).product() // (k−1)!!
                }
            }
            Family::Legendre => {
                if k % 2 == 1 {
                    0.0
                } else {
                    1.0 / f64::from(k + 1)
                }
            }
            Family::Laguerre => fact(k),
        }
    }

    #[test]
    fn gauss_rules_are_exact_to_degree_2n_minus_1_and_not_beyond() {
        for f in FAMILIES {
            for n in 1..=8 {
                let rule = f.gauss(n);
                for k in 0..=(2 * n - 1) as u32 {
                    let q = rule.integrate(|x| x.powi(k as i32));
                    let m = moment(f, k);
                    // odd moments vanish: measure against the neighbouring even one
                    let scale = moment(f, k + k % 2).max(1.0);
                    assert!(
                        (q - m).abs() <= 1e-12 * scale,
                        "{f:?} n={n} k={k}: {q} vs {m}"
                    );
                }
                let k = 2 * n as u32;
                let q = rule.integrate(|x| x.powi(k as i32));
                assert!(
                    (q - moment(f, k)).abs() > 1e-8 * moment(f, k),
                    "{f:?} n={n} exact at {k}?"
                );
            }
        }
    }

    #[test]
    fn recurrences_match_the_classical_polynomials() {
        let x: f64 = 0.37;
        // He_3 = x³ − 3x, ‖He_3‖² = 3! ; P_2 = (3x² − 1)/2, ‖P_2‖² = 1/5 on U(−1,1);
        // L_2 = (x² − 4x + 2)/2, orthonormal already (leading coefficient > 0).
        let h = Family::Hermite.orthonormal(3, x);
        assert!((h[3] - (x.powi(3) - 3.0 * x) / 6f64.sqrt()).abs() < 1e-14);
        let p = Family::Legendre.orthonormal(2, x);
        assert!((p[2] - 5f64.sqrt() * (3.0 * x * x - 1.0) / 2.0).abs() < 1e-14);
        let l = Family::Laguerre.orthonormal(2, x);
        assert!((l[2] - (x * x - 4.0 * x + 2.0) / 2.0).abs() < 1e-14);
        assert!((l[1] - (x - 1.0)).abs() < 1e-14);
    }

    #[test]
    fn hermite_galerkin_matrix_of_xi_is_tridiagonal_with_roots_of_he_p_plus_1() {
        let p = 4;
        let rule = Family::Hermite.gauss(p + 2);
        let mut g = nalgebra::DMatrix::<f64>::zeros(p + 1, p + 1);
        for (&x, &w) in rule.nodes.iter().zip(&rule.weights) {
            let v = Family::Hermite.orthonormal(p, x);
            for a in 0..=p {
                for b in 0..=p {
                    g[(a, b)] += w * x * v[a] * v[b];
                }
            }
        }
        for a in 0..=p {
            for b in 0..=p {
                let want = if b == a + 1 {
                    ((a + 1) as f64).sqrt()
                } else if a == b + 1 {
                    ((b + 1) as f64).sqrt()
                } else {
                    0.0
                };
                assert!((g[(a, b)] - want).abs() < 1e-12);
            }
        }
        // He_5 = x⁵ − 10x³ + 15x: roots 0, ±√(5 ± √10)
        let mut eig: Vec<f64> = g.symmetric_eigen().eigenvalues.iter().copied().collect();
        eig.sort_by(f64::total_cmp);
        let r1 = (5.0 - 10f64.sqrt()).sqrt();
        let r2 = (5.0 + 10f64.sqrt()).sqrt();
        for (e, w) in eig.iter().zip([-r2, -r1, 0.0, r1, r2]) {
            assert!((e - w).abs() < 1e-12, "{eig:?}");
        }
    }

    #[test]
    fn index_sets_have_the_right_sizes_and_order() {
        let b = Basis::new(vec![Family::Hermite; 2], 3, BasisKind::Tensor);
        assert_eq!(b.len(), 16);
        assert_eq!(b.indices[0], vec![0, 0]);
        assert_eq!(b.indices[1], vec![0, 1]);
        assert_eq!(b.indices[4], vec![1, 0]);
        let t = Basis::new(vec![Family::Hermite; 6], 3, BasisKind::Total);
        assert_eq!(t.len(), 84);
        assert_eq!(basis_size(6, 3, BasisKind::Total), 84);
        assert_eq!(basis_size(6, 3, BasisKind::Tensor), 4096);
        assert!(
            t.indices
                .windows(2)
                .all(|w| w[0].iter().sum::<usize>() <= w[1].iter().sum::<usize>())
        );
        assert_eq!(Basis::new(vec![], 3, BasisKind::Tensor).len(), 1);
    }

    /// A subset of the terms, in any order and with repeats, has exactly the
    /// values of the whole basis's evaluation; the whole basis's values are
    /// products of the univariate polynomials (ψ_(1,2) = He1·He2/√2).
    #[test]
    fn some_terms_evaluate_as_the_whole_basis_does() {
        let b = Basis::new(
            vec![Family::Hermite, Family::Legendre, Family::Laguerre],
            3,
            BasisKind::Tensor,
        );
        let xi = [0.7, -0.3, 1.9];
        let all = b.evaluate(&xi);
        let which = [63, 0, 5, 17, 5, 40];
        let some = b.evaluate_terms(&xi, &which);
        for (&a, v) in which.iter().zip(&some) {
            assert_eq!(v.to_bits(), all[a].to_bits(), "term {a}");
        }
        let h = Basis::new(vec![Family::Hermite; 2], 2, BasisKind::Tensor);
        let at = h.indices.iter().position(|a| a == &[1, 2]).unwrap();
        let (x, y) = (0.7, -0.3);
        let expected = x * (y * y - 1.0) / 2f64.sqrt();
        assert!((h.evaluate(&[x, y])[at] - expected).abs() < 1e-15);
    }

    #[test]
    fn variables_map_the_standard_variable_to_the_parameter() {
        let s = Scenario::default()
            .with_overrides(&[
                "random.k.dist=uniform",
                "random.k.cv=0.1",
                "random.m.dist=exponential",
                "random.m.cv=0.2",
            ])
            .unwrap();
        let v = random_variables(&s);
        let names: Vec<&str> = v.iter().map(|v| v.name()).collect();
        assert_eq!(names, ["m", "k", "l1", "l2"]);
        assert!((v[1].value(1.0) - 7500.0 * (1.0 + 3f64.sqrt() * 0.1)).abs() < 1e-9);
        assert!(
            (v[0].value(1.0) - 1000.0).abs() < 1e-12,
            "exponential at its mean"
        );
        assert!((v[2].sd - 0.08).abs() < 1e-15 && (v[3].sd - 0.07).abs() < 1e-15);
    }
}
