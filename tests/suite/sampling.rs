//! `ride.samples = auto`: batches of 1 000 until P(exceed) and the rated
//! figure's P5/P50/P95 are precise enough (docs/model.md §12), held by
//! recomputing the stopping batch from the samples themselves.

use elevib::config::{RIDE_BATCH, Scenario};
use elevib::model::Model;
use elevib::report::Report;
use elevib::stochastic::ride::{RideContext, RideQuality};
use elevib::stochastic::sampling::Precision;
use elevib::stochastic::surrogate::Surrogate;
use elevib::stochastic::{self};

fn run(overrides: &[&str]) -> (Scenario, Model, stochastic::StochasticResult, Report) {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let result = stochastic::response(&model, &|_| {}).unwrap();
    let det = model.deterministic_response().unwrap();
    let verdict = stochastic::judge(&model, &det.accel, &result, &|_| {}).unwrap();
    let report = Report::new(&model, &det, &result, verdict);
    (s, model, result, report)
}

/// The first batch end at which the rule holds, from the surrogate's own
/// samples drawn in the same order, up to `most` samples.
fn stopping_count(s: &Scenario, result: &stochastic::StochasticResult, most: usize) -> usize {
    let ctx = RideContext::of(s);
    let surrogate = Surrogate::new(&ctx, &result.basis, &result.variables, &result.pce);
    let points: Vec<Vec<f64>> = (0..most)
        .map(|i| surrogate.draw(elevib::random::Purpose::RideParameters, s.ride.seed, i))
        .collect();
    let rated: Vec<f64> = surrogate
        .figures(&points)
        .iter()
        .map(|f| f.map_or(0.0, |f| RideQuality::rated(ctx.weighting, &f)))
        .collect();
    (1..=most / RIDE_BATCH)
        .map(|b| b * RIDE_BATCH)
        .find(|&n| Precision::of(&rated[..n], ctx.limit).meets(&s.ride))
        .unwrap_or(most)
}

/// The default run stops where the rule says, and a limit near the
/// median (P(exceed) ≈ 0.5, whose Wilson interval needs ≈ 9 600 samples
/// for ±1 pp) makes it draw many more. Against 10⁵ samples the default's
/// P5/P50/P95 are within 1 % and P(exceed) within 1 pp.
#[test]
fn auto_stops_at_the_first_batch_the_rule_allows() {
    let (s, _, result, report) = run(&[]);
    let d = &report.ride.distribution;
    let sampling = d.sampling.as_ref().unwrap();
    assert_eq!(sampling.rule, "auto");
    assert!(sampling.met);
    assert_eq!(d.samples, stopping_count(&s, &result, 20_000));
    assert_eq!(sampling.batches * RIDE_BATCH, d.samples);
    let (_, _, _, reference) = run(&["ride.samples=100000"]);
    let r = &reference.ride.distribution.max_pkpk;
    for (got, want) in [
        (d.max_pkpk.p5, r.p5),
        (d.max_pkpk.p50, r.p50),
        (d.max_pkpk.p95, r.p95),
    ] {
        assert!((got / want - 1.0).abs() < 0.01, "{got} vs {want}");
    }
    let pe = report.ride.exceedance.probability - reference.ride.exceedance.probability;
    assert!(pe.abs() < 0.01);

    let median_mg = reference.ride.distribution.max_pkpk.p50 / elevib::config::MILLI_G;
    let limit = format!("ride.limit_mg={median_mg}");
    let (s, _, result, near) = run(&[&limit]);
    let n = near.ride.distribution.samples;
    eprintln!("default: {} samples; limit at the median: {n}", d.samples);
    assert!(n >= 9_000, "{n}");
    assert_eq!(n, stopping_count(&s, &result, 20_000));
    assert!((near.ride.exceedance.probability - 0.5).abs() < 0.02);
}

/// A fixed count draws exactly that many, in one batch, whatever it
/// meets; and auto gives the same figures and band at one and at two
/// threads.
#[test]
fn a_fixed_count_is_drawn_as_given_and_auto_is_thread_independent() {
    let (_, _, _, fixed) = run(&["ride.samples=1234"]);
    let sampling = fixed.ride.distribution.sampling.as_ref().unwrap();
    assert_eq!(
        (
            fixed.ride.distribution.samples,
            sampling.rule.as_str(),
            sampling.batches
        ),
        (1234, "fixed", 1)
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (_, _, _, a) = one.install(|| run(&["ride.limit_mg=45"]));
    let (_, _, _, b) = run(&["ride.limit_mg=45"]);
    assert_eq!(
        serde_json::to_string(&a.ride).unwrap(),
        serde_json::to_string(&b.ride).unwrap()
    );
    assert_eq!(a.response.p5, b.response.p5);
    assert_eq!(a.response.p95, b.response.p95);
}

/// Process mode draws its joint samples by the same rule.
#[test]
fn process_mode_draws_joint_samples_in_batches() {
    let (_, _, _, r) = run(&[
        "stats.mode=process",
        "motion.duration=2",
        "ride.tolerance=0.02",
    ]);
    let d = &r.ride.distribution;
    let sampling = d.sampling.as_ref().unwrap();
    assert_eq!(d.samples, sampling.batches * RIDE_BATCH);
    assert!(sampling.met || d.samples == sampling.max_samples);
}
