//! Calibration (docs/calibration.md): the surrogate's gradient against
//! finite differences, the posterior against the exact one on a grid of
//! deterministic runs, the truth recovered in seeded synthetic rides of
//! three families, and the warnings that must fire.

use elevib::calibrate::{CalibrationWarning, Outcome, calibrate};
use elevib::config::Scenario;
use elevib::measured::synthetic::{Meter, record};
use elevib::measured::{MeasuredRide, MeterAxis};
use elevib::model::Model;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

fn model(overrides: &[String]) -> Model {
    let s = Scenario::default()
        .with_overrides(overrides)
        .unwrap()
        .validate()
        .unwrap();
    Model::build(&s, None).unwrap()
}

/// A ride made by a deterministic run at `truth`, with `lead` s of lag and
/// 4 mm/s² of noise.
fn ride_at(base: &[String], truth: &[String], lead: f64, seed: u64) -> MeasuredRide {
    let all: Vec<String> = base.iter().chain(truth).cloned().collect();
    let m = model(&all);
    let accel = m.deterministic_response().unwrap().accel;
    let meter = Meter {
        rate_hz: 512.0,
        lead_s: lead,
        tail_s: 0.5,
        noise: 4e-3,
        seed,
    };
    record(&m.excitation.t, &accel, MeterAxis::Y, false, &meter)
}

fn run(base: &[String], ride: &MeasuredRide, lag: f64) -> Outcome {
    let m = model(base);
    let result = elevib::stochastic::response(&m, &|_| {}).unwrap();
    calibrate(&m, None, &result, ride, lag, &|_| {}).unwrap()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Only the given variables random, a 3 s run, short chains.
fn base(random: &[(&str, f64)], draws: usize) -> Vec<String> {
    let mut v = strings(&["motion.duration=3", "random.l1.cv=0", "random.l2.cv=0"]);
    v.extend(random.iter().map(|(p, cv)| format!("random.{p}.cv={cv}")));
    v.push(format!("calibration.draws={draws}"));
    v
}

/// The log posterior's gradient is its finite-difference slope (central
/// differences at a relative step 1e-6: agreement to 1e-5 relative).
#[test]
fn the_log_posterior_gradient_is_exact() {
    use elevib::calibrate::posterior::{Data, LogPosterior, TraceSurrogate};
    let b = base(&[("k", 0.1), ("c", 0.2), ("shoe_E", 0.1)], 1000);
    let m = model(&b);
    let result = elevib::stochastic::response(&m, &|_| {}).unwrap();
    let surrogate = TraceSurrogate::of(&result, m.scenario.solver.dt);
    let ride = ride_at(&b, &strings(&["car.k=7900", "car.c=110"]), 0.5, 3);
    let (t, y): (Vec<f64>, Vec<f64>) = ride
        .t
        .iter()
        .zip(ride.axis(MeterAxis::Y).unwrap())
        .filter(|(t, _)| (0.6..3.4).contains(*t))
        .map(|(t, y)| (*t, *y))
        .unzip();
    let data = Data { t, y };
    for noise in [None, Some(5e-3)] {
        let lp = LogPosterior {
            surrogate: &surrogate,
            priors: &result.variables,
            data: &data,
            noise,
            lag_range: [0.45, 0.55],
        };
        let x = [7800.0, 112.0, 2.6e7, 0.5013];
        let (value, grad) = lp.gradient(&x);
        assert!((value - lp.log_density(&x)).abs() < 1e-9 * value.abs());
        for j in 0..x.len() {
            let h = 1e-6 * x[j].abs();
            let (mut up, mut down) = (x, x);
            up[j] += h;
            down[j] -= h;
            let fd = (lp.log_density(&up) - lp.log_density(&down)) / (2.0 * h);
            assert!(
                (grad[j] - fd).abs() <= 1e-5 * fd.abs().max(1e-3),
                "{j}: {} vs {fd}",
                grad[j]
            );
        }
    }
}

/// For two variables the posterior is the exact one — the deterministic
/// model's likelihood (σ marginalised) on a 25 × 25 grid over ±5 posterior
/// SDs, at the posterior lag — to the sampler's Monte Carlo error: means
/// within 4 MC standard errors, SDs and the 5/95 % quantiles within 10 %
/// of an SD.
#[test]
fn two_variables_match_the_exact_posterior_on_a_grid() {
    let b = base(&[("k", 0.1), ("c", 0.2)], 5000);
    let lead = 0.75;
    let ride = ride_at(&b, &strings(&["car.k=8400", "car.c=96"]), lead, 11);
    let out = run(&b, &ride, lead + 0.004);
    let c = &out.calibration;
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    let tau = c.lag_s.mean;
    let y = ride.axis(MeterAxis::Y).unwrap();
    let [w0, w1] = [0.0, 3.0];
    let data: Vec<(f64, f64)> = ride
        .t
        .iter()
        .zip(y)
        .filter(|(t, _)| (w0 + lead + 0.004 + 0.05..=w1 + lead + 0.004 - 0.05).contains(*t))
        .map(|(t, y)| (*t, *y))
        .collect();
    let (pk, pc) = (&c.parameters[0].posterior, &c.parameters[1].posterior);
    let n = 25;
    let axis = |q: &elevib::calibrate::Quantiles| -> Vec<f64> {
        (0..n)
            .map(|i| q.mean + q.sd * (-5.0 + 10.0 * i as f64 / (n - 1) as f64))
            .collect()
    };
    let (ks, cs) = (axis(pk), axis(pc));
    let mut logp = vec![vec![0.0; n]; n];
    for (i, &k) in ks.iter().enumerate() {
        for (j, &cc) in cs.iter().enumerate() {
            let m = model(&[b.clone(), vec![format!("car.k={k}"), format!("car.c={cc}")]].concat());
            let a = m.deterministic_response().unwrap().accel;
            let dt = m.scenario.solver.dt;
            let s: f64 = data
                .iter()
                .map(|&(t, y)| {
                    let u = (t - tau) / dt;
                    let q = u.floor() as usize;
                    let f = u - q as f64;
                    let model = (1.0 - f) * a[q] + f * a[q + 1];
                    (y - model).powi(2)
                })
                .sum();
            let prior = -0.5 * ((k - 7500.0) / 750.0).powi(2) - 0.5 * ((cc - 120.0) / 24.0).powi(2);
            logp[i][j] = prior - 0.5 * data.len() as f64 * s.ln();
        }
    }
    let top = logp
        .iter()
        .flatten()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<Vec<f64>> = logp
        .iter()
        .map(|r| r.iter().map(|l| (l - top).exp()).collect())
        .collect();
    let total: f64 = w.iter().flatten().sum();
    let marginal = |first: bool| -> Vec<f64> {
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| if first { w[i][j] } else { w[j][i] })
                    .sum::<f64>()
                    / total
            })
            .collect()
    };
    for (name, grid, post, m) in [
        ("k", &ks, pk, marginal(true)),
        ("c", &cs, pc, marginal(false)),
    ] {
        let mean: f64 = grid.iter().zip(&m).map(|(x, p)| x * p).sum();
        let sd = grid
            .iter()
            .zip(&m)
            .map(|(x, p)| (x - mean).powi(2) * p)
            .sum::<f64>()
            .sqrt();
        let ess = c.diagnostics.ess[name];
        assert!(
            (post.mean - mean).abs() < 4.0 * sd / ess.sqrt() + 0.05 * sd,
            "{name}: mean {} vs exact {mean}",
            post.mean
        );
        assert!(
            (post.sd / sd - 1.0).abs() < 0.1,
            "{name}: SD {} vs exact {sd}",
            post.sd
        );
        // the exact quantiles by interpolating the cumulative grid
        let mut cum = 0.0;
        let mut q = [f64::NAN; 2];
        for (k, p) in m.iter().enumerate() {
            let before = cum;
            cum += p;
            for (slot, level) in q.iter_mut().zip([0.05, 0.95]) {
                if slot.is_nan() && cum >= level {
                    let cell = grid[1] - grid[0];
                    *slot = grid[k] - cell / 2.0 + cell * (level - before) / p;
                }
            }
        }
        assert!(
            (post.q05 - q[0]).abs() < 0.1 * sd + 4.0 * sd / ess.sqrt(),
            "{name}: q05 {} vs {}",
            post.q05,
            q[0]
        );
        assert!(
            (post.q95 - q[1]).abs() < 0.1 * sd + 4.0 * sd / ess.sqrt(),
            "{name}: q95 {} vs {}",
            post.q95,
            q[1]
        );
    }
    // the first pass's surrogate was off; the refinement made it right:
    // the model's less the surrogate's log likelihood spread by more than
    // a nat over the first pass's posterior, and by less over the last's
    assert!(c.passes.len() >= 2, "{:?}", c.passes);
    assert!(c.surrogate_check.relative_rms < 1e-3);
    let tolerance = elevib::calibrate::LIKELIHOOD_TOLERANCE;
    assert!(
        c.passes[0].log_weight_spread > tolerance,
        "{:?}",
        c.passes[0]
    );
    let last = c.passes.last().unwrap();
    assert!(last.log_weight_spread <= tolerance, "{last:?}");
}

/// Seeded synthetic rides per family, true values drawn from the prior:
/// each parameter's 90 % interval holds its value in ≥ 16 of 20 cases (18
/// expected), the posterior SD at
/// most a third of the prior's for the parameters the ride informs.
fn truth_recovery(family: [(&str, &str, f64); 2], informed: [bool; 2]) {
    let b = base(
        &[(family[0].0, family[0].2), (family[1].0, family[1].2)],
        1000,
    );
    let prior = model(&b);
    let vars = elevib::stochastic::basis::random_variables(&prior.scenario);
    let mut held = [0usize; 2];
    for case in 0..20u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + case);
        let truth: Vec<f64> = vars
            .iter()
            .map(|v| {
                let z: f64 = StandardNormal.sample(&mut rng);
                v.mean + v.sd * z.clamp(-2.0, 2.0)
            })
            .collect();
        let set: Vec<String> = family
            .iter()
            .zip(&truth)
            .map(|((_, path, _), t)| format!("{path}={t}"))
            .collect();
        let ride = ride_at(&b, &set, 0.6, 1000 + case);
        let out = run(&b, &ride, 0.6);
        let c = &out.calibration;
        for (slot, (p, t)) in held.iter_mut().zip(c.parameters.iter().zip(&truth)) {
            *slot += (p.posterior.q05 <= *t && *t <= p.posterior.q95) as usize;
        }
        for ((p, v), inf) in c.parameters.iter().zip(&vars).zip(informed) {
            if inf {
                assert!(
                    p.posterior.sd <= v.sd / 3.0,
                    "case {case}: {} SD {} vs prior {}",
                    p.name,
                    p.posterior.sd,
                    v.sd
                );
            }
        }
    }
    eprintln!("{family:?}: the 90 % intervals held the truth in {held:?} of 20");
    assert!(
        held.iter().all(|&h| h >= 16),
        "{family:?}: the 90 % intervals held the truth in {held:?} of 20"
    );
}

#[test]
fn truth_is_recovered_for_stiffness_and_damping() {
    truth_recovery([("k", "car.k", 0.1), ("c", "car.c", 0.2)], [true, true]);
}

#[test]
fn truth_is_recovered_for_the_shoe() {
    // a 3 s ride pins the rubber's modulus, not the shoe's spring: its SD
    // falls to about 0.4 of the prior's only (the response hardly depends on it)
    truth_recovery(
        [("shoe_E", "shoe.E", 0.1), ("shoe_k", "shoe.k", 0.1)],
        [true, false],
    );
}

#[test]
fn truth_is_recovered_for_the_guide_distances() {
    truth_recovery(
        [("l1", "car.l1", 0.02), ("l2", "car.l2", 0.02)],
        [true, true],
    );
}

/// Six variables at once — m, k, c, l1, shoe_E and shoe_k (J fixed: with
/// it, scaling every mass, stiffness and damping together would leave the
/// ride unchanged) — on a ride made at chosen values: every check passes
/// (chains, the surrogate at the posterior mean under a fifth of the noise,
/// its likelihood within a nat of the model's across the posterior, no
/// warning), every 90 % interval holds its value, and the parameters the
/// ride informs are pinned far inside their priors. l1 moves the upper
/// shoes' station, which only the re-centred projections of deterministic
/// runs follow (the run's own expansion reads the rail at l̄1).
#[test]
fn six_variables_pass_every_check() {
    // base's l1 spread of 0 is overridden by the later one
    let random = [
        ("m", 0.05),
        ("k", 0.1),
        ("c", 0.2),
        ("l1", 0.02),
        ("shoe_E", 0.1),
        ("shoe_k", 0.1),
    ];
    let mut b = base(&random, 10_000);
    b.extend(strings(&["random.J.cv=0", "pce.order=2"]));
    let truth = [
        ("m", "car.m", 1020.0),
        ("k", "car.k", 8000.0),
        ("c", "car.c", 110.0),
        ("l1", "car.l1", 1.61),
        ("shoe_E", "shoe.E", 24e6),
        ("shoe_k", "shoe.k", 1.2e6),
    ];
    let set: Vec<String> = truth.iter().map(|(_, p, v)| format!("{p}={v}")).collect();
    let ride = ride_at(&b, &set, 0.6, 7);
    let out = run(&b, &ride, 0.6);
    let c = &out.calibration;
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    let last = c.passes.last().unwrap();
    assert!(last.expansion_runs > 0, "{last:?}");
    assert!(last.surrogate_rms_mg <= 0.2 * last.noise_mg, "{last:?}");
    assert!(last.log_weight_spread <= 1.0, "{last:?}");
    for (p, (name, _, value)) in c.parameters.iter().zip(truth) {
        assert_eq!(p.name, name);
        let q = &p.posterior;
        assert!(
            q.q05 <= value && value <= q.q95,
            "{name}: {value} outside {q:?}"
        );
        // the shoe's spring is the one a 3 s ride hardly informs
        if name != "shoe_k" {
            assert!(q.sd <= p.prior.sd / 3.0, "{name}: {q:?}");
        }
    }
}

/// A chain too short to converge says so; a ride 5 prior SDs away warns of
/// extrapolation, and calibrating again on the re-centred scenario lands on
/// it without the warning.
#[test]
fn the_diagnostics_warn_when_they_must() {
    let b = base(&[("k", 0.1), ("c", 0.2)], 100);
    let ride = ride_at(&b, &strings(&["car.k=8000", "car.c=110"]), 0.5, 21);
    let out = run(&b, &ride, 0.5);
    assert!(
        out.calibration.warnings.iter().any(
            |w| matches!(w, CalibrationWarning::NotConverged(poor) if !poor.is_empty())
                && w.to_string().contains("R̂")
        ),
        "{:?}",
        out.calibration.warnings
    );
    let b = base(&[("k", 0.1), ("c", 0.2)], 1000);
    let far = 7500.0 + 5.0 * 750.0;
    let ride = ride_at(&b, &[format!("car.k={far}"), "car.c=120".into()], 0.5, 22);
    let out = run(&b, &ride, 0.5);
    let w = &out.calibration.warnings;
    assert!(
        w.iter().any(
            |w| matches!(w, CalibrationWarning::Extrapolated { name, prior_sds }
                if name == "k" && *prior_sds > 3.0)
                && w.to_string().contains("--write-scenario")
        ),
        "{w:?}"
    );
    // again, from the re-centred scenario
    let s = &out.scenario;
    assert!(
        (s.car.k - far).abs() < 0.01 * far,
        "re-centred at {}",
        s.car.k
    );
    let again = base(
        &[
            ("k", s.random.of(elevib::config::Parameter::Stiffness).cv),
            ("c", s.random.of(elevib::config::Parameter::Damping).cv),
        ],
        1000,
    );
    let mut again = again;
    again.push(format!("car.k={}", s.car.k));
    again.push(format!("car.c={}", s.car.c));
    let second = run(&again, &ride, 0.5);
    // one case: within 3 posterior SDs (a 90 % interval misses one case in
    // ten by design; the coverage of the intervals is the truth-recovery
    // tests' to hold)
    let k = &second.calibration.parameters[0].posterior;
    assert!((k.mean - far).abs() <= 3.0 * k.sd, "{k:?}");
    assert!(
        !second
            .calibration
            .warnings
            .iter()
            .any(|w| matches!(w, CalibrationWarning::Extrapolated { .. })),
        "{:?}",
        second.calibration.warnings
    );
}

/// From the command line on the sample ride: the report's `calibration`
/// has §16's fields, the run file's /calibration/posterior validates, the
/// plots and the re-centred scenario are written.
#[test]
fn calibrate_works_from_the_command_line() {
    use crate::util::{elevib, files_in, stderr, stdout};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    for f in ["survey.csv", "ride.csv"] {
        std::fs::copy(root.join(f), d.join(f)).unwrap();
    }
    for args in [
        &["import", "survey.csv", "-o", "survey.mcap"][..],
        &["import-ride", "ride.csv", "-o", "ride.mcap"],
    ] {
        assert!(elevib(args, d).status.success());
    }
    let o = elevib(
        &[
            "calibrate",
            "survey.mcap",
            "--ride",
            "ride.mcap",
            "--set",
            "random.l1.cv=0",
            "--set",
            "random.l2.cv=0",
            "--set",
            "random.k.cv=0.1",
            "--set",
            "random.c.cv=0.2",
            "-o",
            "cal.mcap",
            "--report",
            "cal.json",
            "--plot",
            "plots",
            "--write-scenario",
            "rec.json",
            "--quiet",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("k: prior 7500.0 ± 750.00 N/m → posterior 839"),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("cal.json")).unwrap()).unwrap();
    let c = &report["calibration"];
    for key in [
        "parameters",
        "sigma_mg",
        "diagnostics",
        "predictive",
        "surrogate_check",
        "lag1_autocorrelation",
        "warnings",
    ] {
        assert!(!c[key].is_null(), "calibration.{key}");
    }
    for key in ["name", "unit", "prior", "posterior"] {
        assert!(!c["parameters"][0][key].is_null(), "parameters[0].{key}");
    }
    for key in ["mean", "sd", "q05", "q50", "q95"] {
        assert!(
            c["parameters"][1]["posterior"][key].is_number(),
            "posterior.{key}"
        );
    }
    for key in ["sampler", "chains", "draws", "acceptance", "rhat", "ess"] {
        assert!(!c["diagnostics"][key].is_null(), "diagnostics.{key}");
    }
    let plots = files_in(&d.join("plots"));
    for p in [
        "calibration-marginals.svg",
        "calibration-pairs.svg",
        "calibration-predictive.svg",
    ] {
        assert!(plots.contains(&p.to_string()), "{plots:?}");
    }
    let o = elevib(&["inspect", "cal.mcap"], d);
    assert!(
        o.status.success() && stdout(&o).contains("/calibration/posterior"),
        "{}",
        stdout(&o)
    );
    let rec = std::fs::read_to_string(d.join("rec.json")).unwrap();
    let s = Scenario::from_json(&rec, "rec.json").unwrap();
    assert!((s.car.k - 8399.0).abs() < 10.0, "{}", s.car.k);
}
