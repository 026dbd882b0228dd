//! Monte Carlo's lane step (two acceleration rows, the kinematic update,
//! fused multiply-adds) against the full transition map with separate
//! multiplies and adds, the form every run used before: on the paper
//! studies' scenarios, process mode's joint samples, a random shoe and
//! Newmark.
//!
//! Both are the same linear map of the same scheme, so they differ by
//! rounding only. The project holds a changed path to 1e-12 of the old:
//! the acceleration histories and the per-step mean and SD relative to
//! their peaks, and each sample's unweighted figures relative to
//! themselves. Measured, the histories move by ≤ 7e-14 of their peak, the
//! SD by ≤ 3e-13 and the unweighted figures by ≤ 8e-14.
//!
//! The weighted figures sit on a floor of their own: the Wd filter (a
//! cascade of second-order sections at dt = 1 ms, poles within 0.2 % of
//! the unit circle) amplifies rounding in its input. Bumping every other
//! sample of a history by one ulp moves its weighted max pk-pk by
//! 8e-13–1.3e-12 (measured), whatever integrated the history. The test
//! measures that floor per scenario and holds the weighted figures to
//! 1e-12 or four times the floor, whichever is larger (measured: the
//! weighted figures move by 7e-13–1.2e-12, the size of the floor).

use elevib::config::{ParameterValues, Scenario};
use elevib::model::car::CarParameters;
use elevib::model::{Model, observation_accel};
use elevib::random::Purpose;
use elevib::stochastic::basis::random_variables;
use elevib::stochastic::montecarlo::sample_parameters;
use elevib::stochastic::noise::NoiseGrid;
use elevib::stochastic::ride::{RideContext, RideFigures, Scratch};
use elevib::stochastic::{sample_groups, sample_loads};

/// Samples a scenario is checked with: two full lane groups' worth of
/// chunks and a short group at the end.
const SAMPLES: usize = 203;

/// Largest |x − y| over a series as a fraction of its peak |y|.
fn gap(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len());
    let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0, "an all-zero series checks nothing");
    x.iter()
        .zip(y)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / peak
}

/// Per-step mean and SD of histories (two-pass, in sample order).
fn mean_sd(histories: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let n = histories.len() as f64;
    let steps = histories[0].len();
    let mean: Vec<f64> = (0..steps)
        .map(|k| histories.iter().map(|h| h[k]).sum::<f64>() / n)
        .collect();
    let sd = (0..steps)
        .map(|k| {
            let ss: f64 = histories.iter().map(|h| (h[k] - mean[k]).powi(2)).sum();
            (ss / (n - 1.0)).sqrt()
        })
        .collect();
    (mean, sd)
}

fn figures(f: &RideFigures) -> [f64; 4] {
    [
        f.max_pkpk,
        f.a95_pkpk,
        f.max_pkpk_unweighted,
        f.a95_pkpk_unweighted,
    ]
}

/// The worst gaps of one scenario: histories, mean, SD, unweighted and
/// weighted figures, and the weighted figures' one-ulp floor.
fn worst_gaps(overrides: &[&str]) -> [f64; 6] {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let (h, dt, scheme) = (model.observation_height(), s.solver.dt, model.scheme);
    let vars = random_variables(&s);
    let samples: Vec<(usize, ParameterValues)> = (0..SAMPLES)
        .map(|i| {
            let p = sample_parameters(s.parameter_means(), &vars, s.montecarlo.seed, i).unwrap();
            (i, p)
        })
        .collect();
    let ctx = RideContext::of(&s);
    let process = s.stats.mode == elevib::config::StatsMode::Process;
    let grid = process.then(|| NoiseGrid::of(&model));
    let noise = grid
        .as_ref()
        .map(|g| (g, Purpose::SampleRailNoise, s.rail.seed));

    // the lane step, as Monte Carlo and process mode run it
    let groups = sample_groups(&model, noise, &samples, &ctx.filter.sections).unwrap();
    let lanes = elevib::model::batch::LaneGroup::accels(&groups);
    let lane_figures = ctx.figures_groups(&groups);

    // the full map, one car at a time, under the loads the samples feel
    let own = sample_loads(&model, noise, &samples);
    let mut scratch = Scratch::default();
    let mut full = Vec::with_capacity(SAMPLES);
    let mut full_figures = Vec::with_capacity(SAMPLES);
    for (k, (_, p)) in samples.iter().enumerate() {
        let car = CarParameters::from_values(p);
        let load = match &own {
            Some(own) => &own[k],
            None => &model.excitation.load,
        };
        let a = observation_accel(&car, load, h, scheme, dt).unwrap();
        full_figures.push(ctx.figures(&a, &mut scratch));
        full.push(a);
    }
    // the loads differ from sample to sample where they should
    assert_eq!(own.is_some(), process || s.random.shoe_is_random());

    let histories = lanes
        .iter()
        .zip(&full)
        .fold(0.0f64, |m, (x, y)| m.max(gap(x, y)));
    let ((m1, s1), (m0, s0)) = (mean_sd(&lanes), mean_sd(&full));
    let relative = |x: f64, y: f64| {
        assert!(y > 0.0);
        (x - y).abs() / y
    };
    let (mut unweighted, mut weighted, mut floor) = (0.0f64, 0.0f64, 0.0f64);
    for ((new, old), a) in lane_figures.iter().zip(&full_figures).zip(&full) {
        let (new, old) = (new.expect("figures"), old.expect("figures"));
        let [w1, wa1, u1, ua1] = figures(&new);
        let [w0, wa0, u0, ua0] = figures(&old);
        unweighted = unweighted.max(relative(u1, u0)).max(relative(ua1, ua0));
        weighted = weighted.max(relative(w1, w0)).max(relative(wa1, wa0));
        // the filter's floor: the old history with every other sample one ulp up
        let bumped: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                if k % 2 == 0 {
                    f64::from_bits(x.to_bits() + 1)
                } else {
                    x
                }
            })
            .collect();
        let b = ctx.figures(&bumped, &mut scratch).expect("figures");
        floor = floor.max(relative(b.max_pkpk, w0));
    }
    [
        histories,
        gap(&m1, &m0),
        gap(&s1, &s0),
        unweighted,
        weighted,
        floor,
    ]
}

fn show(gaps: &[f64]) -> String {
    gaps.iter()
        .map(|g| format!("{g:.1e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[test]
fn the_lane_step_equals_the_full_map_on_the_paper_studies() {
    let scenarios: [&[&str]; 9] = [
        &[],
        &["shoe.model=linear"],
        &["random.l1.cv=0.005", "random.l2.cv=0.005"],
        &["rail.scale=0.5"],
        &["stats.mode=process"],
        &["stats.mode=process", "shoe.model=linear"],
        &["stats.mode=process", "rail.scale=0.5"],
        &["random.shoe_E.cv=0.05", "random.shoe_k.cv=0.05"],
        &["solver.method=newmark"],
    ];
    for overrides in scenarios {
        let g = worst_gaps(overrides);
        let [histories, mean, sd, unweighted, weighted, floor] = g;
        eprintln!(
            "{overrides:?}: histories, mean, SD, unweighted, weighted, floor {}",
            show(&g)
        );
        let what = format!("{overrides:?}: {}", show(&g));
        assert!(
            histories.max(mean).max(sd).max(unweighted) <= 1e-12,
            "{what}"
        );
        assert!(weighted <= 1e-12f64.max(4.0 * floor), "{what}");
        // the floor is real (a filter that rounded nothing would leave the
        // weighted figures to the 1e-12 alone) and the forms differ
        assert!(floor > 1e-14 && histories > 0.0, "{what}");
    }
}
