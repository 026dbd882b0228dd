//! The ride figures' Sobol indices against an independent evaluation: the
//! same surrogate's rated max pk-pk on an equal-probability grid, whose
//! row and column means give first-order and total indices by their
//! definitions (Var E[f|ξ_i] / Var f and E Var[f|ξ_~i] / Var f).

use elevib::config::Scenario;
use elevib::model::Model;
use elevib::report::Report;
use elevib::stochastic::{self, ride::RideContext, surrogate::Surrogate};

/// Standard normal quantile: the library's (Acklam's approximation,
/// relative error < 1.2e-9, far below what a 150-point grid resolves).
fn probit(p: f64) -> f64 {
    elevib::calibrate::diagnostics::normal_quantile(p)
}

#[test]
fn probit_inverts_known_quantiles() {
    for (p, z) in [
        (0.5, 0.0),
        (0.975, 1.959963984540054),
        (0.01, -2.326347874040841),
    ] {
        assert!((probit(p) - z).abs() < 1e-8, "{p}");
    }
}

/// First-order and total indices of the rated max pk-pk on an m × m
/// equal-probability grid of two normal variables.
fn grid_indices(surrogate: &Surrogate, ctx: &RideContext, m: usize) -> ([f64; 2], [f64; 2]) {
    let z: Vec<f64> = (0..m)
        .map(|i| probit((i as f64 + 0.5) / m as f64))
        .collect();
    let points: Vec<Vec<f64>> = z
        .iter()
        .flat_map(|&a| z.iter().map(move |&b| vec![a, b]))
        .collect();
    let f: Vec<f64> = surrogate
        .figures(&points)
        .iter()
        .map(|f| {
            f.map_or(0.0, |f| {
                elevib::stochastic::ride::RideQuality::rated(ctx.weighting, &f)
            })
        })
        .collect();
    let at = |i: usize, j: usize| f[i * m + j];
    let mean = f.iter().sum::<f64>() / f.len() as f64;
    let var = f.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / f.len() as f64;
    let mean_over = |fixed_first: bool, k: usize| -> f64 {
        (0..m)
            .map(|l| if fixed_first { at(k, l) } else { at(l, k) })
            .sum::<f64>()
            / m as f64
    };
    let var_of_means = |fixed_first: bool| -> f64 {
        (0..m)
            .map(|k| (mean_over(fixed_first, k) - mean).powi(2))
            .sum::<f64>()
            / m as f64
    };
    // total of variable 1: E over ξ2 of Var over ξ1 (the column's variance)
    let mean_var = |vary_first: bool| -> f64 {
        (0..m)
            .map(|k| {
                let mu = mean_over(!vary_first, k);
                (0..m)
                    .map(|l| {
                        let v = if vary_first { at(l, k) } else { at(k, l) };
                        (v - mu).powi(2)
                    })
                    .sum::<f64>()
                    / m as f64
            })
            .sum::<f64>()
            / m as f64
    };
    (
        [var_of_means(true) / var, var_of_means(false) / var],
        [mean_var(true) / var, mean_var(false) / var],
    )
}

/// On the default run (l1, l2 normal, weighted max pk-pk; its auto sample
/// count and 10⁴ samples) the reported
/// indices lie within ±0.03 (docs/model.md §12) of the grid's, the
/// intervals hold the grid values, and first order ≤ total. The grid's
/// own error is held below 0.005 by comparing 150² with 75² points.
#[test]
fn ride_figure_indices_match_an_equal_probability_grid() {
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let result = stochastic::response(&model, &|_| {}).unwrap();
    let ctx = RideContext::of(&s);
    let surrogate = Surrogate::new(&ctx, &result.basis, &result.variables, &result.pce);
    let (first, total) = grid_indices(&surrogate, &ctx, 150);
    let (coarse_first, coarse_total) = grid_indices(&surrogate, &ctx, 75);
    for overrides in [&[][..], &["ride.samples=10000"][..]] {
        let s = Scenario::default().with_overrides(overrides).unwrap();
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let det = model.deterministic_response().unwrap();
        let verdict = stochastic::judge(&model, &det.accel, &result, &|_| {}).unwrap();
        let report = Report::new(&model, &det, &result, verdict);
        eprintln!(
            "{overrides:?}: {} samples",
            report.ride.distribution.samples
        );
        holds_grid(&report, &result, first, total, coarse_first, coarse_total);
    }
}

fn holds_grid(
    report: &Report,
    result: &stochastic::StochasticResult,
    first: [f64; 2],
    total: [f64; 2],
    coarse_first: [f64; 2],
    coarse_total: [f64; 2],
) {
    let got = &report.sensitivity.ride.max_pkpk;
    for i in 0..2 {
        eprintln!(
            "{}: grid first {:.4} (75²: {:.4}) total {:.4} (75²: {:.4}); reported first {:.4} {:?} total {:.4} {:?}",
            result.variables[i].name(),
            first[i],
            coarse_first[i],
            total[i],
            coarse_total[i],
            got.first_order[i],
            got.first_order_ci95[i],
            got.total[i],
            got.total_ci95[i]
        );
        assert!((first[i] - coarse_first[i]).abs() < 0.005);
        assert!((total[i] - coarse_total[i]).abs() < 0.005);
        assert!((got.first_order[i] - first[i]).abs() <= 0.03);
        assert!((got.total[i] - total[i]).abs() <= 0.03);
        let [lo, hi] = got.first_order_ci95[i];
        assert!(lo <= first[i] && first[i] <= hi);
        let [lo, hi] = got.total_ci95[i];
        assert!(lo <= total[i] && total[i] <= hi);
        assert!(got.first_order[i] <= got.total[i]);
    }
}
