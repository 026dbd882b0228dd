//! The expansion against closed forms and Monte Carlo.

use elevib::config::{MatrixExpansion, Scenario};
use elevib::integrate::{Integrator, Scheme};
use elevib::model::Model;
use elevib::stochastic::basis::{Family, random_variables};
use elevib::stochastic::galerkin::{CarExpansion, galerkin_table};
use elevib::stochastic::{self, StochasticResult};
use nalgebra::{DMatrix, DVector, Matrix1, Matrix2, Vector1};

fn run(overrides: &[&str]) -> StochasticResult {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    s.validate().unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    stochastic::response(&model, &|_| {}).unwrap()
}

/// ẋ = −k(ξ) x, x(0) = 1, k = k̄ + σξ normal: E[x(t)] = exp(−k̄t + (σt)²/2).
/// The Galerkin system ẏ = −(k̄I + σG₁) y, y(0) = e₀ is solved exactly by
/// eigendecomposition, so the only error is the truncation of the basis.
#[test]
fn scalar_galerkin_decay_matches_the_lognormal_closed_form() {
    let (k, sigma, t): (f64, f64, f64) = (1.0, 0.2, 5.0);
    let exact = (-k * t + (sigma * t).powi(2) / 2.0).exp();
    let mut errors = Vec::new();
    for p in [1, 2, 4, 8] {
        let g1 = galerkin_table(Family::Hermite, p, 1, p + 2);
        let a = DMatrix::identity(p + 1, p + 1) * k + g1 * sigma;
        let eig = a.symmetric_eigen();
        let mut mean = 0.0;
        for i in 0..=p {
            let v0 = eig.eigenvectors[(0, i)];
            mean += v0 * v0 * (-eig.eigenvalues[i] * t).exp();
        }
        errors.push(((mean - exact) / exact).abs());
    }
    // spectral convergence in the order: each doubling gains ≥ 10×
    for w in errors.windows(2) {
        assert!(w[1] < w[0] / 10.0, "{errors:?}");
    }
    assert!(errors[3] < 1e-6, "{errors:?}");
}

/// SDOF with random stiffness under a step load: Galerkin (through the
/// integrator with the Hermite tables) against 20 000 sampled oscillators.
#[test]
fn sdof_with_random_stiffness_against_monte_carlo() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let (k, sigma, c, dt, steps) = (40.0, 4.0, 0.8, 0.01, 600);
    // Phase spread σ_ω·t reaches ≈ 1.9 rad at t = 6 s: order 8 keeps the
    // truncation error far below the MC error (order 4 drifts by 2 % there).
    let p = 8;
    let n = p + 1;
    let g1 = galerkin_table(Family::Hermite, p, 1, p + 2);
    let kk = DMatrix::identity(n, n) * k + g1 * sigma;
    let mut it = Integrator::new(
        DMatrix::identity(n, n),
        DMatrix::identity(n, n) * c,
        kk,
        dt,
        Scheme::NEWMARK_AVERAGE,
    )
    .unwrap();
    let mut load = DVector::zeros(n);
    load[0] = 1.0;
    let mut s = it.rest(&load);
    let mut pce = vec![(0.0, 0.0)];
    for _ in 0..steps {
        it.step(&mut s, &load, &load);
        pce.push((s.u[0], s.u.rows(1, p).norm()));
    }
    let samples = 20_000;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut sum = vec![0.0; steps + 1];
    let mut sum2 = vec![0.0; steps + 1];
    for _ in 0..samples {
        let xi: f64 = StandardNormal.sample(&mut rng);
        let mut it = Integrator::new(
            Matrix1::new(1.0),
            Matrix1::new(c),
            Matrix1::new(k + sigma * xi),
            dt,
            Scheme::NEWMARK_AVERAGE,
        )
        .unwrap();
        let f = Vector1::new(1.0);
        let mut s = it.rest(&f);
        for i in 1..=steps {
            it.step(&mut s, &f, &f);
            sum[i] += s.u[0];
            sum2[i] += s.u[0] * s.u[0];
        }
    }
    let nf = samples as f64;
    for i in (50..=steps).step_by(50) {
        let mean = sum[i] / nf;
        let sd = (sum2[i] / nf - mean * mean).max(0.0).sqrt();
        // 4 standard errors of the MC estimates (sd/√N, sd/√(2N))
        assert!(
            (pce[i].0 - mean).abs() < 4.0 * sd / nf.sqrt() + 1e-6,
            "step {i}: mean {} vs {mean}",
            pce[i].0
        );
        assert!(
            (pce[i].1 - sd).abs() < 4.0 * sd / (2.0 * nf).sqrt() + 2e-4 * sd,
            "step {i}: sd {} vs {sd}",
            pce[i].1
        );
    }
}

#[test]
fn first_order_assembles_the_papers_k1_k2_c1_c2() {
    let s = Scenario::default();
    let vars = random_variables(&s);
    let (k, c, l1, l2) = (7500.0, 120.0, 1.6, 1.4);
    let (s1, s2) = (0.08, 0.07);
    let e = CarExpansion::new(&s.parameter_means(), &vars, MatrixExpansion::FirstOrder);
    let paper = |a: f64, l: f64, sign: f64, sd: f64| {
        Matrix2::new(0.0, sign * 2.0 * a, sign * 2.0 * a, 4.0 * a * l) * sd
    };
    let close = |a: &Matrix2<f64>, b: &Matrix2<f64>| (a - b).abs().max() < 1e-9 * b.abs().max();
    assert!(close(&e.stiffness[&vec![1, 0]], &paper(k, l1, -1.0, s1)));
    assert!(close(&e.stiffness[&vec![0, 1]], &paper(k, l2, 1.0, s2)));
    assert!(close(&e.damping[&vec![1, 0]], &paper(c, l1, -1.0, s1)));
    assert!(close(&e.damping[&vec![0, 1]], &paper(c, l2, 1.0, s2)));
    let k0 = Matrix2::new(
        4.0 * k,
        -2.0 * k * (l1 - l2),
        -2.0 * k * (l1 - l2),
        2.0 * k * (l1 * l1 + l2 * l2),
    );
    assert!(close(&e.stiffness[&vec![0, 0]], &k0));
    assert_eq!(e.stiffness.len(), 3, "K0, K1, K2 only");
    // exact keeps the σ²ξ² terms of K22 = 2k(l1² + l2²)
    let x = CarExpansion::new(&s.parameter_means(), &vars, MatrixExpansion::Exact);
    assert!(close(
        &x.stiffness[&vec![2, 0]],
        &Matrix2::new(0.0, 0.0, 0.0, 2.0 * k * s1 * s1)
    ));
    assert!(close(
        &x.stiffness[&vec![0, 2]],
        &Matrix2::new(0.0, 0.0, 0.0, 2.0 * k * s2 * s2)
    ));
    assert_eq!(x.mass.len(), 1, "m, J deterministic");
}

/// docs/model.md §8: default scenario, order 3 tensor, exact matrices, 10 000
/// samples: mean within 0.5 % of max|mean_MC|, SD within 2 % of max SD_MC.
#[test]
fn default_scenario_against_ten_thousand_monte_carlo_samples() {
    let r = run(&["montecarlo.samples=10000"]);
    let a = r.agreement().unwrap();
    assert!(a.mean_relative < 0.005, "{a:?}");
    assert!(a.sd_relative < 0.02, "{a:?}");
    // the SD is real, not zero: peak SD of the paper's case is O(0.03 m/s²)
    let peak_sd = r.sd.iter().cloned().fold(0.0, f64::max);
    assert!(peak_sd > 0.01, "{peak_sd}");
}

/// docs/model.md §7: process mode against joint Monte Carlo over (ξ, noise):
/// total SD within 4 % of its maximum, mean within 0.5 %.
#[test]
fn process_mode_against_joint_monte_carlo() {
    let r = run(&["stats.mode=process", "montecarlo.samples=4000"]);
    let a = r.agreement().unwrap();
    assert!(a.sd_relative < 0.04, "{a:?}");
    assert!(a.mean_relative < 0.005, "{a:?}");
    // the noise matters: its SD is a sizeable part of the total
    let exc = r.sd_exc.iter().cloned().fold(0.0, f64::max);
    let par = r.sd_param.iter().cloned().fold(0.0, f64::max);
    assert!(exc > 0.2 * par, "sd_exc {exc} sd_param {par}");
    assert!(r.noise_chaos_capture.unwrap() > 0.99);
}

#[test]
fn same_seed_gives_identical_numbers_at_one_and_two_threads() {
    let at = |threads: usize, mode: &str| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&["montecarlo.samples=300", "motion.duration=2", mode]))
    };
    for mode in ["stats.mode=realization", "stats.mode=process"] {
        let (a, b) = (at(1, mode), at(2, mode));
        let (ma, mb) = (a.montecarlo.unwrap(), b.montecarlo.unwrap());
        assert_eq!(ma.mean, mb.mean, "{mode}");
        assert_eq!(ma.sd, mb.sd, "{mode}");
        assert_eq!(a.sd, b.sd, "{mode}");
    }
}

#[test]
fn a_rail_without_noise_has_no_excitation_sd_and_zero_cv_is_deterministic() {
    let r = run(&["random.l1.cv=0", "random.l2.cv=0"]);
    assert_eq!(r.basis.len(), 1);
    assert!(r.sd.iter().all(|&s| s == 0.0));
    // Process mode on a noiseless rail: the excitation chaos and covariance
    // recursion run and must find no excitation SD, and the rest of the
    // answer is realization mode's on the same rail.
    let quiet = run(&["stats.mode=process", "rail.noise_sd_mm=0"]);
    let plain = run(&["rail.noise_sd_mm=0"]);
    let peak = plain.sd.iter().cloned().fold(0.0, f64::max);
    assert!(peak > 0.0);
    let exc = quiet.sd_exc.iter().cloned().fold(0.0, f64::max);
    assert!(exc <= 1e-12 * peak, "sd_exc {exc} on a noiseless rail");
    // the process-mode mean load is a Gauss–Hermite sum of F(d) whose
    // weights add to 1 only to rounding: agreement to 1e-9 of the peak
    for (a, b) in quiet.sd.iter().zip(&plain.sd) {
        assert!((a - b).abs() <= 1e-9 * peak, "{a} vs {b}");
    }
}

#[test]
fn other_families_against_monte_carlo() {
    // uniform k and exponential c alongside the paper's l1, l2, total degree 3
    let r = run(&[
        "random.k.dist=uniform",
        "random.k.cv=0.1",
        "random.c.dist=exponential",
        "random.c.cv=0.3",
        "pce.basis=total",
        "montecarlo.samples=4000",
        "motion.duration=3",
    ]);
    let a = r.agreement().unwrap();
    // 4000 samples: MC SE of the SD ≈ 1.1 % of it; allow 3 %
    assert!(a.mean_relative < 0.005 && a.sd_relative < 0.03, "{a:?}");
}

/// An extended system integrated under the model's deterministic rail
/// load (on the α = 0 block), observed 1.2 m below the centre.
fn under_the_rail(
    model: &Model,
    system: &elevib::stochastic::galerkin::ExtendedSystem,
    assembly: elevib::stochastic::solve::Assembly,
) -> elevib::stochastic::solve::PceResponse {
    let e = &model.excitation;
    let load = elevib::stochastic::solve::BlockLoad {
        block: 0,
        load: e.load.clone(),
    };
    let dt = model.scenario.solver.dt;
    elevib::stochastic::solve::solve_with(system, &[load], -1.2, dt, model.scheme, assembly)
        .unwrap()
}

/// The structured operator (sparse Σ G ⊗ B, PCG) integrates the same system
/// as the dense factorisation: 4 random variables, total degree 3 (35 terms).
#[test]
fn structured_and_dense_extended_systems_agree() {
    use elevib::stochastic::galerkin::extended_system;
    use elevib::stochastic::solve::Assembly;
    let s = Scenario::default()
        .with_overrides(&[
            "random.m.cv=0.05",
            "random.k.dist=uniform",
            "random.k.cv=0.1",
            "pce.basis=total",
            "motion.duration=1.5",
        ])
        .unwrap();
    s.validate().unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let system = extended_system(&s.parameter_means(), &vars, &s.pce, s.pce.first_order());
    assert_eq!(system.basis.len(), 35);
    // the Kronecker patterns reproduce the dense Galerkin matrices exactly
    let run = |a| under_the_rail(&model, &system, a);
    let (dense, structured) = (run(Assembly::Dense), run(Assembly::Structured));
    assert_eq!(dense.recorded.len(), 35, "every term kept below 64");
    // the random mass is inverted exactly in the preconditioner: ≈ 2 PCG
    // iterations a step (block-Jacobi alone needs 5–6 here)
    assert!(
        structured.solver.solves > 0 && structured.solver.mean_iterations <= 3.0,
        "{:?}",
        structured.solver
    );
    let (a, b) = (&dense.accel.recorded, &structured.accel.recorded);
    let peak = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    // PCG stops at a relative residual of 1e-11 on u(t + θdt), which the
    // scheme amplifies by a4 = 6/(θ³dt²) ≈ 2e6 into the accelerations:
    // ~1e-8 of their size, 1e-6 allowed.
    assert!(worst < 1e-6 * peak, "worst {worst} of peak {peak}");
}

/// The extended system at order 2 of the default scenario with k as
/// `k_overrides` say and an exponential c (CV 0.2) random as well.
fn order_two_system(
    k_overrides: &[&str],
) -> (
    Scenario,
    Vec<elevib::stochastic::basis::RandomVariable>,
    elevib::stochastic::galerkin::ExtendedSystem,
) {
    let mut overrides = k_overrides.to_vec();
    overrides.extend([
        "random.c.dist=exponential",
        "random.c.cv=0.2",
        "pce.order=2",
    ]);
    let s = Scenario::default().with_overrides(&overrides).unwrap();
    let vars = random_variables(&s);
    let system = elevib::stochastic::galerkin::extended_system(
        &s.parameter_means(),
        &vars,
        &s.pce,
        s.pce.first_order(),
    );
    (s, vars, system)
}

/// The sparse patterns equal a brute-force projection by tensor Gauss
/// quadrature of the same polynomial matrix.
#[test]
fn sparse_galerkin_patterns_match_brute_force_quadrature() {
    let (s, vars, system) = order_two_system(&["random.k.cv=0.1"]);
    let k = system.dense(&system.operator.stiffness);
    // brute force: E[ψ_α K(ξ) ψ_β] by a 6-point rule per variable
    let rules: Vec<_> = vars.iter().map(|v| v.family.gauss(6)).collect();
    let n = system.basis.len();
    let mut brute = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut idx = vec![0usize; vars.len()];
    loop {
        let (mut w, mut xi) = (1.0, vec![0.0; vars.len()]);
        for (v, &i) in idx.iter().enumerate() {
            w *= rules[v].weights[i];
            xi[v] = rules[v].nodes[i];
        }
        let mut p = s.parameter_means();
        for (v, &x) in vars.iter().zip(&xi) {
            p[v.parameter.index()] = v.value(x);
        }
        let kk = elevib::model::car::CarParameters::from_values(&p).stiffness();
        let psi = system.basis.evaluate(&xi);
        for a in 0..n {
            for b in 0..n {
                for i in 0..2 {
                    for j in 0..2 {
                        brute[(2 * a + i, 2 * b + j)] += w * psi[a] * psi[b] * kk[(i, j)];
                    }
                }
            }
        }
        let mut v = 0;
        while v < idx.len() {
            idx[v] += 1;
            if idx[v] < 6 {
                break;
            }
            idx[v] = 0;
            v += 1;
        }
        if v == idx.len() {
            break;
        }
    }
    let diff = (&k - &brute).abs().max();
    assert!(diff < 1e-9 * brute.abs().max(), "max |Δ| = {diff}");
}

/// A large basis keeps 64 coefficients per step plus the energy of the rest,
/// from which the SD is rebuilt exactly.
#[test]
fn large_bases_keep_leading_terms_and_the_rest_energy() {
    let r = run(&["random.k.cv=0.05", "pce.order=4", "motion.duration=0.5"]);
    let pce = &r.pce;
    assert_eq!(pce.terms, 125);
    assert_eq!(pce.recorded.len(), 64);
    assert_eq!(pce.recorded[0], 0, "the mean is always kept");
    let degree = |i: usize| r.basis.indices[i].iter().sum::<usize>();
    let kept_max = pce.recorded.iter().map(|&i| degree(i)).max().unwrap();
    let left_min = (0..125)
        .filter(|i| !pce.recorded.contains(i))
        .map(degree)
        .min()
        .unwrap();
    assert!(kept_max <= left_min, "lowest degrees first");
    for n in (0..pce.steps()).step_by(50) {
        let kept = pce.accel.at(n, 64);
        let energy: f64 = kept[1..].iter().map(|a| a * a).sum::<f64>() + pce.accel.rest_energy[n];
        let sd = pce.accel.sd[n];
        assert!(
            (energy.sqrt() - sd).abs() <= 1e-12 * sd.max(1e-300),
            "step {n}"
        );
    }
}

/// Spectral convergence in the order, and the hard case: at the resonant
/// speed (joint rate at the rotational mode) the truncation error of a
/// fixed order grows with time, so order 3 is further from the converged
/// answer (order 8) there than on the default run.
#[test]
fn truncation_error_falls_with_order_and_grows_at_resonance() {
    let sd_error = |extra: &[&str], order: usize| {
        let mut over: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        over.push(format!("pce.order={order}"));
        let refs: Vec<&str> = over.iter().map(String::as_str).collect();
        let r = run(&refs);
        over.pop();
        over.push("pce.order=8".into());
        let refs: Vec<&str> = over.iter().map(String::as_str).collect();
        let reference = run(&refs);
        let peak = reference.sd.iter().cloned().fold(0.0, f64::max);
        r.sd.iter()
            .zip(&reference.sd)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
            / peak
    };
    let default: Vec<f64> = [2, 3, 4, 5].iter().map(|&o| sd_error(&[], o)).collect();
    for w in default.windows(2) {
        assert!(w[1] < w[0] / 2.0, "{default:?}");
    }
    assert!(
        default[1] < 0.01,
        "order 3 within 1 % of converged: {default:?}"
    );
    let resonant = sd_error(&["motion.speed=5.375", "motion.duration=10"], 3);
    assert!(
        resonant > 2.0 * default[1],
        "resonant {resonant} vs default {}",
        default[1]
    );
}

/// Process mode with four random variables (the parameter rule then has two
/// points per variable) against joint Monte Carlo.
#[test]
fn process_mode_with_four_random_variables_against_joint_monte_carlo() {
    let r = run(&[
        "stats.mode=process",
        "random.k.cv=0.1",
        "random.m.cv=0.05",
        "montecarlo.samples=4000",
        "motion.duration=3",
    ]);
    let a = r.agreement().unwrap();
    assert!(a.sd_relative < 0.04 && a.mean_relative < 0.005, "{a:?}");
}

/// A tensor basis's patterns are the Kronecker products of its univariate
/// tables: the factors the factor-by-factor products use expand to exactly
/// the patterns the block-CSR products use (three families, exponents up
/// to 3 from k·l1²·… terms).
#[test]
fn tensor_factors_expand_to_the_galerkin_patterns() {
    let (_, _, system) = order_two_system(&["random.k.dist=uniform", "random.k.cv=0.1"]);
    let factors = system.operator.factors.as_ref().expect("a tensor basis");
    assert_eq!(system.basis.len(), 81);
    assert!(system.operator.patterns.len() > 5);
    for (i, pattern) in system.operator.patterns.iter().enumerate() {
        let expanded = factors.expand(i);
        assert_eq!(expanded.len(), pattern.len(), "pattern {i}");
        for (a, b) in expanded.iter().zip(pattern) {
            assert_eq!((a.0, a.1), (b.0, b.1), "pattern {i}");
            // the same table entries multiplied, the identity's diagonal
            // (1 ± 1e-16 by quadrature) left out
            assert!(
                (a.2 - b.2).abs() <= 1e-14 * b.2.abs(),
                "pattern {i}: {a:?} {b:?}"
            );
        }
    }
}

/// R = 6, tensor order 3 (8 192 DOF): PCG with the products made factor by
/// factor integrates the same system as with merged block-CSR products, to
/// rounding. The two sum the same products in other orders and PCG takes
/// the same iterations; over 500 steps the displacements agree to 6e-13 of
/// their peak (2e-12 allowed). The accelerations agree to 8e-12 (3e-11
/// allowed): the scheme forms them as a4·(u(t+θdt) − u(t) − …) with
/// a4 = 6/(θ³dt²) ≈ 2.2e6 s⁻², which magnifies the rounding of u by
/// a4·|u|/|a| (the measured ratio of the two is ≈ 14).
#[test]
fn factor_by_factor_and_block_csr_products_agree_at_r6() {
    use elevib::stochastic::galerkin::extended_system;
    use elevib::stochastic::solve::Assembly;
    let s = Scenario::default()
        .with_overrides(&[
            "random.m.cv=0.05",
            "random.J.cv=0.05",
            "random.k.cv=0.05",
            "random.c.cv=0.05",
            "motion.duration=0.5",
        ])
        .unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let factored = extended_system(&s.parameter_means(), &vars, &s.pce, s.pce.first_order());
    assert_eq!(factored.dofs(), 8192);
    let mut merged = factored.clone();
    merged.operator.factors = None;
    let (a, b) = (
        under_the_rail(&model, &factored, Assembly::Auto),
        under_the_rail(&model, &merged, Assembly::Auto),
    );
    assert_eq!(
        a.solver.products,
        elevib::integrate::ProductForm::FactorByFactor
    );
    assert_eq!(b.solver.products, elevib::integrate::ProductForm::BlockCsr);
    assert_eq!(a.solver.max_iterations, b.solver.max_iterations);
    for (name, x, y, allowed) in [
        ("mean", &a.accel.mean, &b.accel.mean, 3e-11),
        ("sd", &a.accel.sd, &b.accel.sd, 3e-11),
        ("coefficients", &a.accel.recorded, &b.accel.recorded, 3e-11),
        ("x mean", &a.x.mean, &b.x.mean, 2e-12),
        ("x sd", &a.x.sd, &b.x.sd, 2e-12),
        ("x coefficients", &a.x.recorded, &b.x.recorded, 2e-12),
    ] {
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = x
            .iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(worst <= allowed * peak, "{name}: {worst:e} of {peak:e}");
    }
}
