//! How far the expansion can be trusted: the truncation estimate, `auto`
//! order, collocation against Galerkin, random shoe parameters, solvers
//! that fail loudly.

use elevib::config::Scenario;
use elevib::integrate::Integrator;
use elevib::model::Model;
use elevib::sparse::Structured;
use elevib::stochastic::basis::{Basis, random_variables};
use elevib::stochastic::expansion::{
    TruncationEstimator, collocate, collocation_rule, highest_degree_share, projection_weights,
    sd_change, solve_order,
};
use elevib::stochastic::galerkin::extended_system;
use elevib::stochastic::solve::{Assembly, BlockLoad, solve_on, solve_with};
use elevib::stochastic::{self, StochasticResult};

fn scenario(overrides: &[&str]) -> Scenario {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    s.validate().unwrap();
    s
}

fn run(overrides: &[&str]) -> StochasticResult {
    let model = Model::build(&scenario(overrides).validate().unwrap(), None).unwrap();
    stochastic::response(&model, &|_| {}).unwrap()
}

fn peak(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

const MKC: [&str; 3] = ["random.m.cv=0.05", "random.k.cv=0.08", "random.c.cv=0.1"];

#[test]
fn the_default_estimate_is_small_and_random_stiffness_is_flagged() {
    let r = run(&[]);
    let e = &r.expansion;
    assert_eq!(
        (e.order, e.estimator),
        (3, TruncationEstimator::OneMoreOrder)
    );
    // one more order on the default: 0.61 % of the peak SD (0.48 % true)
    assert!(
        e.truncation_estimate > 0.004 && e.truncation_estimate <= 0.01,
        "{e:?}"
    );
    assert!(e.warning.is_none());
    // the estimate is what an independent solve at order 4 says
    let s = scenario(&[]);
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let ex = &model.excitation;
    let four = solve_order(&model, &vars, &ex.load, 4).unwrap().1;
    let (change, _) = sd_change(&r.sd_param, &four.accel.sd, 1e-3);
    assert_eq!(change, e.truncation_estimate);

    // m, k, c random at order 3: a 1 024-term basis, estimated by the
    // highest-degree share (one more order would be 3 125 terms)
    let r = run(&MKC);
    let e = &r.expansion;
    assert_eq!(e.estimator, TruncationEstimator::HighestDegreeShare);
    assert!(e.truncation_estimate >= 0.01, "{e:?}");
    let w = e.warning.as_ref().unwrap();
    assert_eq!((w.order, w.auto_stopped_at_max), (3, None));
    let words = w.to_string();
    assert!(
        words.contains("the SD may be off by about") && words.contains("pce.order ≥ 4"),
        "{words}"
    );
}

/// Where one more order can be solved, the cheap indicator flags every
/// case the estimate flags, and passes every case well inside (e_p below
/// a quarter of the tolerance): it is conservative, by 1–4× measured.
#[test]
fn the_indicator_flags_what_one_more_order_flags() {
    let tol = 0.01;
    let mut compared = 0;
    for sets in [
        &[][..],
        &[
            "random.m.cv=0.05",
            "random.k.cv=0.08",
            "random.c.cv=0.1",
            "random.l1.cv=0",
            "random.l2.cv=0",
        ][..],
        &[
            "random.k.dist=uniform",
            "random.k.cv=0.15",
            "random.l1.cv=0",
            "random.l2.cv=0",
        ][..],
        &["random.m.cv=0.1", "random.l1.cv=0", "random.l2.cv=0"][..],
    ] {
        let s = scenario(sets);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let vars = random_variables(&s);
        let ex = &model.excitation;
        let sols: Vec<_> = (2..=6)
            .map(|p| solve_order(&model, &vars, &ex.load, p).unwrap().1)
            .collect();
        for w in sols.windows(2) {
            let (e, _) = sd_change(&w[0].accel.sd, &w[1].accel.sd, 1e-3);
            let (ind, _) = highest_degree_share(&w[0].accel, 1e-3);
            if e > tol {
                assert!(ind > tol, "{sets:?}: e_p {e}, indicator {ind}");
                compared += 1;
            } else if e < tol / 4.0 {
                assert!(ind < tol, "{sets:?}: e_p {e}, indicator {ind}");
                compared += 1;
            }
        }
    }
    assert!(compared >= 10, "{compared}");
}

#[test]
fn auto_keeps_the_lowest_order_that_meets_the_tolerance() {
    let r = run(&["pce.order=auto"]);
    let e = &r.expansion;
    assert_eq!(e.order, 3);
    let orders: Vec<usize> = e.orders_tried.iter().map(|o| o.order).collect();
    assert_eq!(orders, [2, 3]);
    assert!(e.orders_tried[0].change > 0.01 && e.orders_tried[1].change <= 0.01);
    assert!(e.warning.is_none());
    // identical to asking for order 3
    assert_eq!(r.sd, run(&[]).sd);
    // a tolerance it cannot meet by max_order: keeps max_order and says so
    let r = run(&["pce.order=auto", "pce.tolerance=1e-6", "pce.max_order=4"]);
    assert_eq!(r.expansion.order, 4);
    let w = r.expansion.warning.as_ref().unwrap();
    assert_eq!((w.order, w.auto_stopped_at_max), (4, Some(4)));
    assert!(w.to_string().contains("stopped at order 4"), "{w}");
}

/// The user's case: m, k, c random. Order 3 drifts late in the run; auto
/// goes to order 4, which Monte Carlo confirms.
#[test]
fn auto_on_random_mass_stiffness_damping_agrees_with_monte_carlo() {
    let mut sets = MKC.to_vec();
    sets.extend(["pce.order=auto", "montecarlo.samples=4000"]);
    let r = run(&sets);
    assert!(r.expansion.order >= 4, "{:?}", r.expansion);
    let mc = r.montecarlo.as_ref().unwrap();
    let agreement = r.agreement().unwrap();
    // 4 000 samples: the SD's standard error is SD/√(2N) ≈ 1.1 % at each
    // step; the largest deviation over 6 251 correlated steps stays within
    // about 3 standard errors. Order 4's own error is ≈ 0.8 %.
    let noise = 3.0 / (2.0 * mc.samples as f64).sqrt();
    assert!(
        agreement.sd_relative < 0.01 + noise,
        "SD {} (noise {noise})",
        agreement.sd_relative
    );
}

/// m, J, k, c enter M, C, K affinely: with a tensor basis, Galerkin and
/// collocation at order + 1 Gauss points coincide at every order.
#[test]
fn collocation_equals_galerkin_for_affinely_entering_parameters() {
    for order in 1..=3 {
        let s = scenario(&[
            "random.m.cv=0.08",
            "random.J.dist=uniform",
            "random.J.cv=0.1",
            "random.k.cv=0.1",
            "random.c.dist=exponential",
            "random.c.cv=0.2",
            "random.l1.cv=0",
            "random.l2.cv=0",
            "motion.duration=2",
        ]);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let vars = random_variables(&s);
        let ex = &model.excitation;
        let system = extended_system(&s.parameter_means(), &vars, &s.pce, order);
        let load = BlockLoad {
            block: 0,
            load: ex.load.clone(),
        };
        let h = model.observation_height();
        let galerkin =
            solve_with(&system, &[load], h, 1e-3, model.scheme, Assembly::Dense).unwrap();
        let (colloc, nodes) = collocate(&model, &vars, &system.basis, &ex.load).unwrap();
        assert_eq!(nodes, (order + 1).pow(4));
        let scale = peak(&galerkin.accel.sd);
        for (a, b) in [
            (&galerkin.accel.recorded, &colloc.accel.recorded),
            (&galerkin.accel.sd, &colloc.accel.sd),
            (&galerkin.accel.mean, &colloc.accel.mean),
        ] {
            let worst = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(
                worst <= 1e-10 * scale.max(peak(a)),
                "order {order}: {worst}"
            );
        }
    }
}

/// The projection routine is exact for a response that is a polynomial of
/// degree ≤ p in ξ: a wrong node or weight would break this.
#[test]
fn collocation_projects_a_polynomial_of_degree_p_exactly() {
    let s = scenario(&[
        "random.m.cv=0.05",
        "random.k.dist=uniform",
        "random.k.cv=0.1",
        "random.c.dist=exponential",
        "random.c.cv=0.2",
    ]);
    let vars = random_variables(&s);
    for order in [1, 2, 3] {
        let basis = Basis::new(vars.iter().map(|v| v.family).collect(), order, s.pce.basis);
        let truth: Vec<f64> = (0..basis.len())
            .map(|a| ((a * 7 + 3) % 11) as f64 - 5.0)
            .collect();
        let mut got = vec![0.0; basis.len()];
        for node in collocation_rule(&vars, &basis) {
            let value: f64 = basis
                .evaluate(&node.0)
                .iter()
                .zip(&truth)
                .map(|(p, c)| p * c)
                .sum();
            for (g, w) in got.iter_mut().zip(projection_weights(&basis, &node)) {
                *g += w * value;
            }
        }
        for (g, t) in got.iter().zip(&truth) {
            assert!((g - t).abs() < 1e-12 * 5.0, "order {order}: {g} vs {t}");
        }
    }
}

/// l1, l2 enter K quadratically: the two projections differ slightly and
/// converge together (max SD difference relative to the peak SD).
#[test]
fn collocation_and_galerkin_converge_together_on_the_default() {
    let s = scenario(&[]);
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let ex = &model.excitation;
    let mut diffs = Vec::new();
    for order in 2..=6 {
        let g = solve_order(&model, &vars, &ex.load, order).unwrap().1;
        let basis = Basis::new(vars.iter().map(|v| v.family).collect(), order, s.pce.basis);
        let (c, _) = collocate(&model, &vars, &basis, &ex.load).unwrap();
        let worst = g
            .accel
            .sd
            .iter()
            .zip(&c.accel.sd)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        diffs.push(worst / peak(&g.accel.sd));
    }
    eprintln!("collocation vs Galerkin, max |ΔSD| / peak SD, orders 2..6: {diffs:?}");
    assert!(diffs[0] < 5e-3, "{diffs:?}");
    assert!(diffs[4] < 1e-4, "{diffs:?}");
    assert!(diffs[4] < diffs[0] / 10.0, "{diffs:?}");
}

/// The rubber's modulus random (CV 0.1): collocation and Galerkin (with the
/// load projected at order + 1 points) against Monte Carlo.
#[test]
fn a_random_rubber_modulus_against_monte_carlo() {
    for method in ["collocation", "galerkin"] {
        let r = run(&[
            "random.shoe_E.cv=0.1",
            &format!("pce.method={method}"),
            "montecarlo.samples=4000",
        ]);
        assert_eq!(r.variables.len(), 3);
        assert_eq!(
            r.expansion.quadrature_points,
            if method == "galerkin" { 4 } else { 64 }
        );
        let a = r.agreement().unwrap();
        let n = r.montecarlo.as_ref().unwrap().samples as f64;
        assert!(
            a.mean_relative < 0.005,
            "{method}: mean {}",
            a.mean_relative
        );
        assert!(
            a.sd_relative < 0.02 + 3.0 / (2.0 * n).sqrt(),
            "{method}: SD {}",
            a.sd_relative
        );
        // the modulus matters: the SD is larger than with l1, l2 alone
        assert!(peak(&r.sd) > 1.05 * peak(&run(&[]).sd));
    }
    // process mode takes the shoe as deterministic: refused, with the reason
    let e = Scenario::default()
        .with_overrides(&["random.shoe_k.cv=0.1", "stats.mode=process"])
        .unwrap()
        .validate()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("stats.mode") && e.contains("random shoe parameters"),
        "{e}"
    );
}

#[test]
fn a_pcg_that_does_not_converge_is_an_error_not_numbers() {
    let s = scenario(&[
        "random.m.cv=0.05",
        "random.k.cv=0.05",
        "pce.order=2",
        "motion.duration=0.1",
    ]);
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let system = extended_system(&s.parameter_means(), &vars, &s.pce, 2);
    let mut structured = Structured::new(system.operator.clone(), true).unwrap();
    structured.tolerance = 0.0;
    structured.max_iterations = Some(1);
    let it = Integrator::with_system(structured, 1e-3, model.scheme).unwrap();
    let ex = &model.excitation;
    let load = BlockLoad {
        block: 0,
        load: ex.load.clone(),
    };
    let e = solve_on(it, &system.basis, &[load], -1.2, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("at t = 0.001 s") && e.contains("did not converge"),
        "{e}"
    );
    assert!(e.contains("1 iterations") && e.contains("residual"), "{e}");
    // and the solver statistics of a normal run are reported
    let r = run(&["random.m.cv=0.05", "random.k.cv=0.05", "pce.order=2"]);
    let report = r.pce.solver_report.unwrap();
    assert_eq!(
        (report.path.as_str(), report.preconditioner),
        ("pcg", elevib::integrate::Preconditioning::MassInverse)
    );
    assert!(report.iterations_max >= 1 && report.worst_residual <= 1e-11);
    assert_eq!(run(&[]).pce.solver_report.unwrap().path, "dense");
}
