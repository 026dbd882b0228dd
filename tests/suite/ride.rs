//! The ride verdict: peak-to-peak figures of real runs, the surrogate's
//! distribution against Monte Carlo, Sobol indices against pick-freeze on
//! the model itself, and the `ride.*` paths' errors.

use crate::util::{elevib, stderr, stdout};
use elevib::config::{MILLI_G, Scenario};
use elevib::model::Model;
use elevib::report::Report;
use elevib::signal::Filter;
use elevib::stochastic::{self, ride::RideSource};
use rand::SeedableRng;

fn scenario(overrides: &[&str]) -> Scenario {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    s.validate().unwrap();
    s
}

fn report(overrides: &[&str]) -> Report {
    let model = Model::build(&scenario(overrides).validate().unwrap(), None).unwrap();
    elevib::report::run(&model, &|_| {}).unwrap().1
}

/// Peak-to-peak values by the definition, written out independently of
/// `elevib::signal`: list the sign changes (zeros join the half-cycle
/// before), take each complete half-cycle's largest |a|, add neighbours.
fn brute_force_max_pkpk(x: &[f64]) -> f64 {
    let mut changes = Vec::new();
    let mut sign = 0i8;
    for (i, v) in x.iter().enumerate() {
        let s = if *v > 0.0 {
            1
        } else if *v < 0.0 {
            -1
        } else {
            continue;
        };
        if sign != 0 && s != sign {
            changes.push(i);
        }
        sign = s;
    }
    let peaks: Vec<f64> = changes
        .windows(2)
        .map(|w| x[w[0]..w[1]].iter().map(|v| v.abs()).fold(0.0, f64::max))
        .collect();
    peaks
        .windows(2)
        .map(|p| p[0] + p[1])
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn the_default_runs_figures_at_the_mean_agree_with_a_brute_force_scan() {
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let accel = model.deterministic_response().unwrap().accel;
    let r = report(&[]);
    let at = r.ride.at_mean_parameters;
    // the whole run is the cruise window at constant speed
    assert_eq!(r.ride.window, [0.0, 6.25]);
    assert_eq!(at.max_pkpk_unweighted, brute_force_max_pkpk(&accel));
    let weighted = Filter::wd(s.solver.dt).apply(&accel);
    assert_eq!(at.max_pkpk, brute_force_max_pkpk(&weighted));
    // Wd attenuates the joints' high-frequency content
    assert!(at.max_pkpk < at.max_pkpk_unweighted);
    assert!(at.a95_pkpk <= at.max_pkpk && at.a95_pkpk_unweighted <= at.max_pkpk_unweighted);
    // MODEL: the default weighted trace has fewer than 20 values, so A95 = max
    assert_eq!(at.a95_pkpk, at.max_pkpk);
}

/// 10⁴ surrogate samples against 10⁴ Monte Carlo samples of the model.
/// Percentiles within 2 % (the sampling error of a P5 from 10⁴ samples is
/// ≈ 0.3 %; the expansion's truncation adds ≈ 0.6 % of the SD); the
/// exceedance at a limit near the median: the two Wilson intervals overlap.
/// Monte Carlo's per-sample figures come from the cars' histories in lane
/// layout, filtered in the step loop and scanned lane by lane: the same
/// bits as filtering and scanning each history on its own.
#[test]
fn lane_figures_equal_the_figures_of_each_history() {
    use elevib::stochastic::basis::random_variables;
    use elevib::stochastic::montecarlo::sample_parameters;
    use elevib::stochastic::ride::RideContext;
    for overrides in [&[][..], &["random.shoe_E.cv=0.05"][..]] {
        let s = scenario(overrides);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let vars = random_variables(&s);
        // 13 samples: a full group of 8 and a short one
        let samples: Vec<_> = (0..13)
            .map(|i| {
                (
                    i,
                    sample_parameters(s.parameter_means(), &vars, 3, i).unwrap(),
                )
            })
            .collect();
        let ctx = RideContext::of(&s);
        let groups =
            stochastic::sample_groups(&model, None, &samples, &ctx.filter.sections).unwrap();
        let histories = stochastic::sample_histories(&model, None, &samples).unwrap();
        let lanes = ctx.figures_groups(&groups);
        let mut scratch = Default::default();
        let one_by_one: Vec<_> = histories
            .iter()
            .map(|h| ctx.figures(h, &mut scratch))
            .collect();
        assert_eq!(lanes.len(), 13);
        assert!(lanes.iter().all(Option::is_some));
        assert_eq!(lanes, one_by_one, "{overrides:?}");
    }
}

#[test]
fn the_surrogate_distribution_matches_monte_carlo() {
    let probe = report(&[]);
    let median_mg = probe.ride.distribution.max_pkpk.p50 / MILLI_G;
    let limit = format!("ride.limit_mg={median_mg}");
    let r = report(&["montecarlo.samples=10000", &limit]);
    let (s, mc) = (
        &r.ride.distribution,
        r.ride.montecarlo.as_ref().expect("Monte Carlo ran"),
    );
    assert_eq!(s.source, RideSource::Surrogate);
    assert_eq!(mc.distribution.source, RideSource::Montecarlo);
    assert_eq!((s.samples, mc.distribution.samples), (10_000, 10_000));
    let m = &mc.distribution.max_pkpk;
    for (name, a, b) in [
        ("P5", s.max_pkpk.p5, m.p5),
        ("P50", s.max_pkpk.p50, m.p50),
        ("P95", s.max_pkpk.p95, m.p95),
    ] {
        assert!((a - b).abs() / b < 0.02, "{name}: surrogate {a} vs MC {b}");
    }
    let (e, f) = (&r.ride.exceedance, &mc.exceedance);
    assert!(
        e.probability > 0.3 && e.probability < 0.7,
        "{}",
        e.probability
    );
    assert!(
        e.ci95[0] <= f.ci95[1] && f.ci95[0] <= e.ci95[1],
        "surrogate {:?} vs MC {:?}",
        e.ci95,
        f.ci95
    );
    // Wilson intervals contain their estimate
    assert!(e.ci95[0] <= e.probability && e.probability <= e.ci95[1]);
}

#[test]
fn sobol_indices_partition_the_variance() {
    let r = report(&[]);
    let sens = &r.sensitivity;
    assert_eq!(sens.variables, ["l1", "l2"]);
    let steps = r.response.t.len();
    for n in 0..steps {
        let first: f64 = sens.first_order.iter().map(|v| v[n]).sum();
        let total: f64 = sens.total.iter().map(|v| v[n]).sum();
        if r.response.sd_param[n] == 0.0 {
            assert_eq!((first, total), (0.0, 0.0), "step {n}");
            continue;
        }
        assert!(first <= 1.0 + 1e-12, "step {n}: Σ S_i = {first}");
        assert!(total >= 1.0 - 1e-12, "step {n}: Σ S_Ti = {total}");
        for i in 0..2 {
            assert!(sens.first_order[i][n] <= sens.total[i][n] + 1e-15);
        }
    }
    // the dominant variable is the one with the largest total share
    let w = &sens.window_average;
    let top = if w.total[0] > w.total[1] { "l1" } else { "l2" };
    assert_eq!(sens.dominant.name, top);
    // the ride figure's indices carry intervals around them
    let f = &sens.ride.max_pkpk;
    for i in 0..2 {
        assert!(f.first_order_ci95[i][0] <= f.first_order[i] + 1e-12);
        assert!(f.first_order[i] <= f.first_order_ci95[i][1] + 1e-12);
        assert!(f.total_ci95[i][0] <= f.total_ci95[i][1]);
    }
}

#[test]
fn a_response_of_one_variable_has_indices_one() {
    let r = report(&["random.l1.cv=0", "random.l2.cv=0", "random.m.cv=0.05"]);
    let sens = &r.sensitivity;
    assert_eq!(sens.variables, ["m"]);
    for n in 1..r.response.t.len() {
        if r.response.sd_param[n] > 0.0 {
            assert!((sens.first_order[0][n] - 1.0).abs() < 1e-12);
            assert!((sens.total[0][n] - 1.0).abs() < 1e-12);
        }
    }
    assert!((sens.window_average.first_order[0] - 1.0).abs() < 1e-12);
    assert_eq!(sens.dominant.name, "m");
    // pick-freeze of a one-variable function estimates 1 up to sampling
    // error (1 666 rows: SD ≈ 0.02), and its bootstrap interval holds 1
    let f = &sens.ride.max_pkpk;
    for (index, ci) in [
        (f.first_order[0], f.first_order_ci95[0]),
        (f.total[0], f.total_ci95[0]),
    ] {
        assert!((index - 1.0).abs() < 0.08, "{index}");
        assert!(ci[0] <= 1.0 && 1.0 <= ci[1], "{ci:?}");
    }
}

/// The window-averaged first-order indices from the coefficients against a
/// pick-freeze Monte Carlo on the model itself (4 000 rows, Saltelli's
/// estimator per step): within ±0.03 (the estimator's SD at 4 000 rows is
/// ≈ 0.01 here).
#[test]
fn window_averaged_indices_match_pick_freeze_on_the_model() {
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let result = stochastic::response(&model, &|_| {}).unwrap();
    let vars = &result.variables;
    let r = vars.len();
    let rows = 4000;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let draw = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
        vars.iter().map(|v| v.family.sample(rng)).collect()
    };
    let a: Vec<Vec<f64>> = (0..rows).map(|_| draw(&mut rng)).collect();
    let b: Vec<Vec<f64>> = (0..rows).map(|_| draw(&mut rng)).collect();
    let run = |xi: &[f64]| -> Vec<f64> {
        let mut p = s.parameter_means();
        for (v, x) in vars.iter().zip(xi) {
            p[v.parameter.index()] = v.value(*x);
        }
        stochastic::sample_histories(&model, None, &[(0, p)])
            .unwrap()
            .remove(0)
    };
    use rayon::prelude::*;
    let f_a: Vec<Vec<f64>> = a.par_iter().map(|x| run(x)).collect();
    let f_b: Vec<Vec<f64>> = b.par_iter().map(|x| run(x)).collect();
    let steps = f_a[0].len();
    let variance: f64 = (0..steps)
        .map(|t| {
            let mean = (0..rows).map(|j| f_a[j][t] + f_b[j][t]).sum::<f64>() / (2 * rows) as f64;
            (0..rows)
                .map(|j| (f_a[j][t] - mean).powi(2) + (f_b[j][t] - mean).powi(2))
                .sum::<f64>()
                / (2 * rows) as f64
        })
        .sum();
    let report = Report::new(
        &model,
        &model.deterministic_response().unwrap(),
        &result,
        stochastic::judge(
            &model,
            &model.deterministic_response().unwrap().accel,
            &result,
            &|_| {},
        )
        .unwrap(),
    );
    for i in 0..r {
        let mixed: Vec<Vec<f64>> = a
            .iter()
            .zip(&b)
            .map(|(x, y)| {
                let mut m = x.clone();
                m[i] = y[i];
                run(&m)
            })
            .collect();
        let v_i: f64 = (0..steps)
            .map(|t| {
                (0..rows)
                    .map(|j| f_b[j][t] * (mixed[j][t] - f_a[j][t]))
                    .sum::<f64>()
                    / rows as f64
            })
            .sum();
        let estimate = v_i / variance;
        let from_coefficients = report.sensitivity.window_average.first_order[i];
        eprintln!(
            "{}: pick-freeze {estimate:.4}, coefficients {from_coefficients:.4}",
            vars[i].name()
        );
        assert!(
            (estimate - from_coefficients).abs() < 0.03,
            "{}: pick-freeze {estimate:.4} vs coefficients {from_coefficients:.4}",
            vars[i].name()
        );
    }
}

#[test]
fn process_mode_samples_parameters_and_noise_jointly() {
    let r = report(&[
        "stats.mode=process",
        "motion.duration=2",
        "ride.samples=200",
    ]);
    assert_eq!(r.ride.distribution.source, RideSource::JointSampling);
    assert_eq!(r.ride.distribution.samples, 200);
    let share = r
        .sensitivity
        .excitation_share
        .as_ref()
        .expect("process mode");
    assert_eq!(share.len(), r.response.t.len());
    assert!(share.iter().all(|s| (0.0..=1.0).contains(s)));
    let w = r.sensitivity.window_average.excitation_share.unwrap();
    assert!(w > 0.0 && w < 1.0, "{w}");
    // the band brackets the mean where the spread is large
    let n = r.response.t.len() - 1;
    assert!(r.response.p5[n] <= r.response.p95[n]);
}

#[test]
fn the_band_brackets_the_mean_and_is_reproducible() {
    let r = report(&[]);
    let resp = &r.response;
    let mut inside = 0;
    for n in 0..resp.t.len() {
        assert!(resp.p5[n] <= resp.p95[n], "step {n}");
        if resp.p5[n] <= resp.mean[n] && resp.mean[n] <= resp.p95[n] {
            inside += 1;
        }
    }
    assert!(inside as f64 > 0.99 * resp.t.len() as f64);
    // a normal-ish response: P95 − P5 ≈ 3.29 SD at the peak SD
    let k = (0..resp.t.len())
        .max_by(|&a, &b| resp.sd[a].total_cmp(&resp.sd[b]))
        .unwrap();
    let width = (resp.p95[k] - resp.p5[k]) / resp.sd[k];
    assert!((2.8..3.8).contains(&width), "{width}");
    let again = report(&[]);
    assert_eq!(again.response.p5, resp.p5);
    assert_eq!(again.ride, r.ride);
}

#[test]
fn ride_paths_are_validated_with_their_names() {
    let dir = tempfile::tempdir().unwrap();
    for (set, expected) in [
        (
            "ride.window=[5,9]",
            "`ride.window` = [5, 9]: must lie inside the run, [0, 6.25] s (motion.duration)",
        ),
        (
            "ride.window=[3,2]",
            "`ride.window` = [3, 2]: must span t0 < t1 with at least two time steps",
        ),
        (
            "ride.limit_mg=0",
            "`ride.limit_mg` = 0: must be a finite number > 0",
        ),
        (
            "ride.limit_mg=-3",
            "`ride.limit_mg` = -3: must be a finite number > 0",
        ),
        (
            "ride.samples=99",
            "`ride.samples` = 99: must be auto or between 100",
        ),
        ("ride.weighting=wk", "ride.weighting"),
        (
            "ride.window=crusie",
            "ride.window expects cruise or [t0, t1] in s (inside [0, motion.duration]), got 'crusie'",
        ),
    ] {
        let o = elevib(&["simulate", "--no-record", "--set", set], dir.path());
        assert!(!o.status.success(), "{set} was accepted");
        assert!(stderr(&o).contains(expected), "{set}: {}", stderr(&o));
    }
    // an unknown weighting names the choices
    let o = elevib(
        &["simulate", "--no-record", "--set", "ride.weighting=wk"],
        dir.path(),
    );
    assert!(
        stderr(&o).contains("wd") && stderr(&o).contains("none"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_window_without_two_half_cycles_is_an_error_not_nan() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &["simulate", "--no-record", "--set", "ride.window=[1.0,1.05]"],
        dir.path(),
    );
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("ride.window [1, 1.05] s holds")
            && err.contains("a peak-to-peak value needs two: widen ride.window"),
        "{err}"
    );
    assert!(!err.contains("NaN"));
    // the default window of a short run warns instead
    let o = elevib(
        &["simulate", "--no-record", "--set", "motion.duration=0.05"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("(the figures are 0)"), "{}", stdout(&o));
}

#[test]
fn analyse_gives_the_ride_verdict_of_a_recorded_run() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "-o",
            "run.mcap",
            "--set",
            "motion.duration=2",
            "--quiet",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(
        &["analyse", "run.mcap", "-o", "again.mcap", "--quiet"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (first, again) = (
        stdout(&o),
        stdout(&elevib(
            &["simulate", "--no-record", "--set", "motion.duration=2"],
            dir.path(),
        )),
    );
    let ride = |s: &str| {
        s.lines()
            .filter(|l| l.contains("pk-pk"))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    assert!(!ride(&first).is_empty(), "{first}");
    assert_eq!(ride(&first), ride(&again));
}

#[test]
fn the_ride_block_is_printed_in_both_units() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(&["simulate", "--no-record"], dir.path());
    let out = stdout(&o);
    assert!(
        out.contains("ride (Wd-weighted, window [0, 6.25] s, limit 15 mg on the max pk-pk):"),
        "{out}"
    );
    assert!(out.contains("at the mean parameters: max pk-pk"), "{out}");
    assert!(out.contains(" mg)"), "{out}");
    assert!(out.contains("P(max pk-pk > 15 mg) = "), "{out}");
    assert!(out.contains("(95 % Wilson interval)"), "{out}");
    assert!(out.contains("scatter driven by l2"), "{out}");
}

#[test]
fn a_campaign_carries_ride_figures_and_plots_exceedance_against_speed() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("sweep.json"),
        r#"{"name": "ride-sweep",
            "sweep": {"motion.speed": [6, 7, 8]},
            "runs": [{"name": "r", "set": {"motion.duration": 2, "ride.samples": 200, "ride.limit_mg": 20}}]}"#,
    )
    .unwrap();
    let o = elevib(
        &["campaign", "sweep.json", "-o", "out", "--quiet"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let runs = manifest["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    for r in runs {
        let ride = &r["key_figures"]["ride"];
        assert_eq!(ride["limit_mg"], 20.0);
        let p = ride["p_exceed"].as_f64().unwrap();
        let ci = ride["p_exceed_ci95"].as_array().unwrap();
        assert!(ci[0].as_f64().unwrap() <= p && p <= ci[1].as_f64().unwrap());
        assert!(ride["max_pkpk_p5"].as_f64().unwrap() <= ride["max_pkpk_p95"].as_f64().unwrap());
    }
    let svg = std::fs::read_to_string(out.join("exceedance-vs-motion-speed.svg")).unwrap();
    assert!(
        // SVG text escapes ">"
        svg.contains("P(max pk-pk &gt; 20 mg) against motion.speed"),
        "{}",
        &svg[..svg.len().min(2000)]
    );
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("![exceedance-vs-motion-speed.svg]"),
        "{summary}"
    );
    assert!(summary.contains("max pk-pk P50 [P5, P95] (mg)") && summary.contains("(> 20 mg)"));
}

/// The verdict is the same at any thread count: samples in fixed blocks,
/// the band per step, Monte Carlo and joint samples in sample order.
#[test]
fn the_verdict_is_the_same_at_one_and_three_threads() {
    let at = |threads: usize, mode: &str| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                report(&[
                    "montecarlo.samples=100",
                    "ride.samples=300",
                    "motion.duration=2",
                    mode,
                ])
            })
    };
    for mode in ["stats.mode=realization", "stats.mode=process"] {
        let (a, b) = (at(1, mode), at(3, mode));
        assert_eq!(a.ride, b.ride, "{mode}");
        assert_eq!(a.sensitivity, b.sensitivity, "{mode}");
        assert_eq!(a.response.p5, b.response.p5, "{mode}");
        assert_eq!(a.response.p95, b.response.p95, "{mode}");
    }
}
