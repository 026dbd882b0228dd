//! Sobol indices of a scalar ride figure from the distribution's own
//! samples (docs/model.md §12): a least-squares polynomial chaos expansion
//! of the figure over the standard variables, its total degree chosen by
//! the closed-form leave-one-out error, and the variance decomposition of
//! that expansion measured on the samples. No trace beyond the
//! distribution's is drawn.
//!
//! The decomposition is measured on the samples (the empirical covariance
//! of the basis terms), not by the sum of squared coefficients: a
//! high-degree term of a kinked figure (a max over half-cycles) can carry
//! variance in the tails of the input distribution that no sample reaches,
//! and Σ c² counts it (on the default run's max pk-pk, degree 8 puts l1's
//! first-order index at 0.28 by Σ c² against 0.23 on a grid).
//!
//! Why the interval is honest: least squares leaves a residual `r`
//! orthogonal to every polynomial of the fitted degree, so for every
//! variable `Var(E[f|ξ_i]) = V_i + δ_i` and the total-index numerator is
//! `V_Ti + δ_Ti`, with `0 ≤ δ_i, δ_Ti ≤ δ = Var r`. The true index lies in
//! `[S(1 − ε), S(1 − ε) + ε]`, `ε = δ / (V + δ)` (δ by the leave-one-out
//! error), which the reported interval spans, widened by 1.96 standard
//! errors of the coefficients (sandwich covariance, delta method).

use super::basis::{Basis, Family};
use crate::config::BasisKind;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The highest total degree tried.
pub(crate) const MAX_DEGREE: usize = 10;

/// At least this many samples per fitted coefficient.
const SAMPLES_PER_TERM: usize = 10;

/// Most terms of a fitted expansion: a fit costs about 4·N·P² operations
/// (six variables at degree 3 have 84 terms: 0.3·10⁹ at N = 10⁴).
const MAX_TERMS: usize = 120;

/// Degrees past the best one without improvement before the search stops.
const PATIENCE: usize = 2;

/// First-order and total Sobol indices of one figure, with 95 % intervals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureSensitivity {
    /// Per random variable, in the run's order.
    pub first_order: Vec<f64>,
    pub total: Vec<f64>,
    pub first_order_ci95: Vec<[f64; 2]>,
    pub total_ci95: Vec<[f64; 2]>,
    /// How the indices were estimated: `regression` (a least-squares
    /// expansion of the figure on the distribution's samples).
    pub estimator: String,
    /// Samples the expansion was fitted to.
    pub samples: usize,
    /// Total degree of the fitted expansion (chosen by leave-one-out error).
    pub degree: usize,
    /// Leave-one-out error of the fit as a share of the figure's variance.
    pub loo_error: f64,
}

impl FigureSensitivity {
    /// Variable i's indices in words: "Sobol index 0.75 [0.73, 0.77],
    /// total 0.77 [0.76, 0.78]".
    pub fn describe(&self, i: usize) -> String {
        format!(
            "Sobol index {:.2} [{:.2}, {:.2}], total {:.2} [{:.2}, {:.2}]",
            self.first_order[i],
            self.first_order_ci95[i][0],
            self.first_order_ci95[i][1],
            self.total[i],
            self.total_ci95[i][0],
            self.total_ci95[i][1]
        )
    }

    /// Indices of a figure that does not vary (or of no variables).
    fn flat(variables: usize, samples: usize) -> Self {
        Self {
            first_order: vec![0.0; variables],
            total: vec![0.0; variables],
            first_order_ci95: vec![[0.0, 0.0]; variables],
            total_ci95: vec![[0.0, 0.0]; variables],
            estimator: "regression".into(),
            samples,
            degree: 0,
            loo_error: 0.0,
        }
    }
}

/// The least-squares fit of the chosen degree.
struct Fit {
    basis: Basis,
    coefficients: DVector<f64>,
    /// Empirical covariance of the basis terms over the samples.
    term_covariance: DMatrix<f64>,
    /// Covariance of the coefficients (sandwich estimate).
    coefficient_covariance: DMatrix<f64>,
    /// Leave-one-out mean squared error.
    loo: f64,
    /// Design matrix, samples × terms.
    design: DMatrix<f64>,
}

/// The highest degree the samples allow, if any.
fn top_degree(families: &[Family], n: usize) -> Option<usize> {
    (1..=MAX_DEGREE)
        .take_while(|&d| {
            let terms = Basis::new(families.to_vec(), d, BasisKind::Total).len();
            terms * SAMPLES_PER_TERM <= n && terms <= MAX_TERMS
        })
        .last()
}

/// The fit of the degree with the least leave-one-out error. A
/// total-degree basis in graded order holds every lower degree's basis as
/// its first terms, so one factorisation of the highest degree's design
/// gives every degree's fit. The Cholesky factor L of the Gram matrix XᵀX
/// holds the factor of every leading block, and `W = X L⁻ᵀ` has
/// orthonormal columns whose first P_d span degree d's terms (L⁻ᵀ is upper
/// triangular): degree d's residual is `y − Σ_{j<P_d} w_j (w_jᵀ y)` and its
/// hat diagonal `h_i = Σ_{j<P_d} W_ij²`; e_LOO = mean((r_i / (1 − h_i))²).
/// Products, not Householder reflections: XᵀX and X L⁻ᵀ run in the blocked
/// matrix kernel, about 10× faster than a QR here, and the orthonormal
/// polynomials keep XᵀX/N near the identity, so squaring its condition
/// number costs nothing that matters.
struct Design {
    families: Vec<Family>,
    top: Basis,
    /// Samples × terms of the highest degree.
    design: DMatrix<f64>,
    gram: DMatrix<f64>,
    l: DMatrix<f64>,
    w: DMatrix<f64>,
}

impl Design {
    /// The factorised design of the highest degree the samples allow.
    fn new(families: &[Family], points: &[Vec<f64>]) -> Option<Self> {
        let n = points.len();
        let top = Basis::new(
            families.to_vec(),
            top_degree(families, n)?,
            BasisKind::Total,
        );
        let mut design = DMatrix::zeros(n, top.len());
        for (i, xi) in points.iter().enumerate() {
            for (j, v) in top.evaluate(xi).into_iter().enumerate() {
                design[(i, j)] = v;
            }
        }
        let gram = design.transpose() * &design;
        let l = gram.clone().cholesky()?.l();
        let w = &design * l.clone().try_inverse()?.transpose();
        Some(Self {
            families: families.to_vec(),
            top,
            design,
            gram,
            l,
            w,
        })
    }
}

fn best_fit(d: &Design, values: &[f64]) -> Option<Fit> {
    let (families, top, design, gram, l, w) = (&d.families, &d.top, &d.design, &d.gram, &d.l, &d.w);
    let n = design.nrows();
    let y = DVector::from_column_slice(values);
    let z = w.transpose() * &y;
    let (mut residual, mut hat) = (y.clone(), DVector::<f64>::zeros(n));
    let mut best: Option<(usize, f64)> = None;
    let mut column = 0;
    'degrees: for degree in 1..=top.order {
        let terms = Basis::new(families.to_vec(), degree, BasisKind::Total).len();
        for j in column..terms {
            // a column the lower ones nearly span: this degree and the
            // higher ones are not identifiable from these samples
            if l[(j, j)] <= 1e-8 * l[(0, 0)] {
                break 'degrees;
            }
            residual.axpy(-z[j], &w.column(j), 1.0);
            hat += w.column(j).map(|v| v * v);
        }
        column = terms;
        if hat.iter().any(|&h| h >= 1.0 - 1e-12) {
            break;
        }
        let loo = residual
            .iter()
            .zip(hat.iter())
            .map(|(e, h)| (e / (1.0 - h)).powi(2))
            .sum::<f64>()
            / n as f64;
        match best {
            Some((d, e)) if loo >= e => {
                if degree - d >= PATIENCE {
                    break;
                }
            }
            _ => best = Some((degree, loo)),
        }
    }
    let (degree, loo) = best?;
    finish(degree, loo, families, design, gram, l, &z, &y)
}

/// The fit of the chosen degree from the factorisation of the highest.
#[allow(clippy::too_many_arguments)]
fn finish(
    degree: usize,
    loo: f64,
    families: &[Family],
    design: &DMatrix<f64>,
    gram: &DMatrix<f64>,
    l: &DMatrix<f64>,
    z: &DVector<f64>,
    y: &DVector<f64>,
) -> Option<Fit> {
    let basis = Basis::new(families.to_vec(), degree, BasisKind::Total);
    let (n, p) = (design.nrows(), basis.len());
    let l_inverse = l.view((0, 0), (p, p)).into_owned().try_inverse()?;
    // c = L⁻ᵀ z, (XᵀX)⁻¹ = L⁻ᵀ L⁻¹ on the leading block
    let coefficients = l_inverse.transpose() * z.rows(0, p);
    let gram_inverse = l_inverse.transpose() * &l_inverse;
    let design = design.columns(0, p).into_owned();
    let residuals = y - &design * &coefficients;
    let column_means = design.row_mean().transpose();
    let term_covariance =
        gram.view((0, 0), (p, p)) / n as f64 - &column_means * column_means.transpose();
    // (XᵀX)⁻¹ Xᵀ diag(r²) X (XᵀX)⁻¹: the residual is the fit's model
    // error, not noise of one variance
    let mut weighted = design.clone();
    for (i, mut row) in weighted.row_iter_mut().enumerate() {
        row *= residuals[i];
    }
    let meat = weighted.transpose() * &weighted;
    Some(Fit {
        basis,
        coefficients,
        term_covariance,
        coefficient_covariance: &gram_inverse * meat * &gram_inverse,
        loo,
        design,
    })
}

#[cfg(test)]
/// Indices of `values[s] = f(points[s])`, `points` the standard variables
/// of the `families`.
pub(crate) fn regression_sensitivity(
    families: &[Family],
    points: &[Vec<f64>],
    values: &[f64],
) -> FigureSensitivity {
    regression_sensitivities(families, points, &[values]).remove(0)
}

/// Indices of several figures at the same points (one design for all).
pub(crate) fn regression_sensitivities(
    families: &[Family],
    points: &[Vec<f64>],
    figures: &[&[f64]],
) -> Vec<FigureSensitivity> {
    let r = families.len();
    let n = points.len();
    let mut design = None;
    figures
        .iter()
        .map(|values| {
            let mean = values.iter().sum::<f64>() / n.max(1) as f64;
            let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n.max(1) as f64;
            if r == 0 || variance <= 0.0 || !variance.is_finite() {
                return FigureSensitivity::flat(r, n);
            }
            let design = design.get_or_insert_with(|| Design::new(families, points));
            match design.as_ref().and_then(|d| best_fit(d, values)) {
                Some(fit) => indices_of(&fit, r, n, variance),
                None => FigureSensitivity::flat(r, n),
            }
        })
        .collect()
}

/// The variance on the samples of the terms in `mask`: its value
/// c_Mᵀ Σ c_M, its gradient in the coefficients 2 M Σ M c, and each
/// sample's squared deviation (whose mean it is).
struct Part {
    value: f64,
    gradient: DVector<f64>,
    deviations: DVector<f64>,
}

fn part(fit: &Fit, mask: &[bool]) -> Part {
    let masked = DVector::from_iterator(
        mask.len(),
        mask.iter()
            .zip(fit.coefficients.iter())
            .map(|(&m, &c)| if m { c } else { 0.0 }),
    );
    let product = &fit.term_covariance * &masked;
    let gradient = DVector::from_iterator(
        mask.len(),
        mask.iter()
            .zip(product.iter())
            .map(|(&m, &p)| if m { 2.0 * p } else { 0.0 }),
    );
    let values = &fit.design * &masked;
    let centre = values.mean();
    Part {
        value: masked.dot(&product),
        gradient,
        deviations: values.map(|g| (g - centre).powi(2)),
    }
}

/// Indices, their standard errors and intervals from one fit.
fn indices_of(fit: &Fit, r: usize, n: usize, variance: f64) -> FigureSensitivity {
    let indices = &fit.basis.indices;
    let all: Vec<bool> = (0..indices.len()).map(|a| a > 0).collect();
    let whole = part(fit, &all);
    let v = whole.value;
    if v <= 0.0 {
        return FigureSensitivity::flat(r, n);
    }
    let epsilon = (fit.loo / (v + fit.loo)).clamp(0.0, 1.0);
    // A ratio A/V of two sample variances has two sources of error: the
    // coefficients (∇(A/V) = (∇A − (A/V) ∇V) / V against their sandwich
    // covariance) and the samples the variances are means over (the
    // variance of (a_s − (A/V) w_s) / V over N).
    let ratio = |a: &Part| -> (f64, f64) {
        let s = a.value / v;
        let gradient = (&a.gradient - &whole.gradient * s) / v;
        let from_coefficients = gradient.dot(&(&fit.coefficient_covariance * &gradient));
        let z = (&a.deviations - &whole.deviations * s) / v;
        let from_samples = z.variance() / n as f64;
        (s, (from_coefficients + from_samples).max(0.0).sqrt())
    };
    let interval = |s: f64, se: f64| -> [f64; 2] {
        [
            (s * (1.0 - epsilon) - 1.96 * se).clamp(0.0, 1.0),
            (s * (1.0 - epsilon) + epsilon + 1.96 * se).clamp(0.0, 1.0),
        ]
    };
    let mut out = FigureSensitivity::flat(r, n);
    out.degree = fit.basis.order;
    out.loo_error = (fit.loo / variance).clamp(0.0, 1.0);
    for i in 0..r {
        let only: Vec<bool> = indices
            .iter()
            .map(|alpha| alpha[i] > 0 && alpha.iter().enumerate().all(|(j, &a)| j == i || a == 0))
            .collect();
        let without: Vec<bool> = indices
            .iter()
            .enumerate()
            .map(|(a, alpha)| a > 0 && alpha[i] == 0)
            .collect();
        // S_i = V_i / V; S_Ti = 1 − V_~i / V
        let (first, first_se) = ratio(&part(fit, &only));
        let (rest, total_se) = ratio(&part(fit, &without));
        // on the samples the terms are orthogonal only up to sampling
        // error: the total never reads below the first order
        let total = (1.0 - rest).max(first);
        out.first_order[i] = first;
        out.total[i] = total;
        out.first_order_ci95[i] = interval(first, first_se);
        out.total_ci95[i] = interval(total, total_se);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn draws(families: &[Family], n: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| families.iter().map(|f| f.sample(&mut rng)).collect())
            .collect()
    }

    /// The polynomial f = ξ1 + 2 ξ2² + ξ1 ξ2 (Hermite): V = 1 + 8 + 1 = 10
    /// (Var ξ1 = 1, Var 2ξ2² = 8, Var ξ1ξ2 = 1), so S1 = 0.1, S2 = 0.8,
    /// ST1 = 0.2, ST2 = 0.9 in closed form. The fit is exact, so what is
    /// left is the samples' own scatter (heavy here: ξ2² has kurtosis 15):
    /// over 40 seeds of 2 000 samples each 95 % interval holds its value
    /// at least 34 times (a binomial(40, 0.95) falls below 34 with
    /// probability 0.014) and the estimates average to within 0.01.
    #[test]
    fn a_polynomial_figure_gives_its_closed_form_indices() {
        let families = [Family::Hermite, Family::Hermite];
        let truth = [0.1, 0.8, 0.2, 0.9];
        let (mut covered, mut sum) = ([0; 4], [0.0; 4]);
        for seed in 0..40 {
            let points = draws(&families, 2000, seed);
            let values: Vec<f64> = points
                .iter()
                .map(|x| x[0] + 2.0 * x[1] * x[1] + x[0] * x[1])
                .collect();
            let s = regression_sensitivity(&families, &points, &values);
            assert!(s.loo_error < 1e-20, "{}", s.loo_error);
            let got = [
                (s.first_order[0], s.first_order_ci95[0]),
                (s.first_order[1], s.first_order_ci95[1]),
                (s.total[0], s.total_ci95[0]),
                (s.total[1], s.total_ci95[1]),
            ];
            for (k, (value, ci)) in got.into_iter().enumerate() {
                sum[k] += value / 40.0;
                covered[k] += usize::from(ci[0] <= truth[k] && truth[k] <= ci[1]);
            }
        }
        for k in 0..4 {
            assert!(covered[k] >= 34, "{k}: {covered:?}");
            assert!((sum[k] - truth[k]).abs() < 0.01, "{k}: {sum:?}");
        }
    }

    /// A figure with a kink (|ξ1| + 0.3 ξ2, Legendre) is not a polynomial:
    /// the fit leaves some variance unexplained, reports it, and the
    /// intervals still hold the closed form: Var|ξ1| = 1/3 − 1/4 = 1/12,
    /// Var 0.3 ξ2 = 0.09/3 = 0.03, no interaction, so S1 = ST1 = 0.7353.
    #[test]
    fn a_kinked_figure_reports_its_leave_one_out_error_and_covers_the_truth() {
        let families = [Family::Legendre, Family::Legendre];
        let points = draws(&families, 4000, 5);
        let values: Vec<f64> = points.iter().map(|x| x[0].abs() + 0.3 * x[1]).collect();
        let s = regression_sensitivity(&families, &points, &values);
        let s1 = (1.0 / 12.0) / (1.0 / 12.0 + 0.03);
        assert!(s.loo_error > 1e-6 && s.loo_error < 0.05, "{}", s.loo_error);
        for (got, want, ci) in [
            (s.first_order[0], s1, s.first_order_ci95[0]),
            (s.total[0], s1, s.total_ci95[0]),
            (s.first_order[1], 1.0 - s1, s.first_order_ci95[1]),
            (s.total[1], 1.0 - s1, s.total_ci95[1]),
        ] {
            assert!((got - want).abs() < 0.03, "{got} vs {want}");
            assert!(ci[0] <= want && want <= ci[1], "{want} outside {ci:?}");
        }
        for i in 0..2 {
            assert!(s.first_order[i] <= s.total[i] + 1e-15);
        }
    }

    /// The nested fits rest on this: a lower degree's basis is the first
    /// terms of a higher one's, in the same order.
    #[test]
    fn total_degree_bases_are_prefixes_of_higher_ones() {
        for families in [vec![Family::Hermite; 2], vec![Family::Legendre; 6]] {
            let top = Basis::new(families.clone(), 6, BasisKind::Total);
            for d in 1..6 {
                let lower = Basis::new(families.clone(), d, BasisKind::Total);
                assert_eq!(lower.indices[..], top.indices[..lower.len()]);
            }
        }
    }

    #[test]
    fn a_constant_figure_has_zero_indices() {
        let families = [Family::Hermite];
        let points = draws(&families, 200, 1);
        let s = regression_sensitivity(&families, &points, &vec![0.5; 200]);
        assert_eq!(s.first_order, vec![0.0]);
        assert_eq!(s.total_ci95, vec![[0.0, 0.0]]);
    }
}
