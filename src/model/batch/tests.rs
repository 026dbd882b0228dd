//! The lane step against the full map, lane independence, buffer reuse.

use super::*;
use crate::config::{Parameter, Scenario};
use crate::model::{Model, observation_accel};

/// Largest |x − y| over a history, as a fraction of its peak |y|.
fn gap(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len());
    let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0);
    x.iter()
        .zip(y)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / peak
}

/// The default scenario and its model.
fn default_model() -> (Scenario, Model) {
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    (s, model)
}

/// 11 cars (one full group and a short one) around the scenario's means.
fn cars(s: &Scenario) -> Vec<CarParameters> {
    (0..11)
        .map(|i| {
            let mut p = s.parameter_means();
            p[Parameter::UpperArm.index()] *= 1.0 + 0.01 * i as f64;
            p[Parameter::Mass.index()] *= 1.0 - 0.02 * i as f64;
            CarParameters::from_values(&p)
        })
        .collect()
}

/// A load per car: the scenario's, scaled.
fn per_car(e: &crate::model::Excitation, n: usize) -> Vec<GeneralizedLoad> {
    (0..n)
        .map(|i| e.load.scaled(1.0 + 0.1 * i as f64))
        .collect()
}

/// The lanes' two-part step against the full map with separate
/// multiplies and adds (the one-car loop, and the lane step before it
/// took two parts): the same linear map, so they differ by rounding
/// only. Over 6 251 steps of these cars that is ≤ 3e-14 of the
/// history's peak (measured), held here to 1e-13; a wrong kinematic
/// weight gives 1e-3 and more. The weighted histories and the figures
/// are compared on the paper studies in `tests/suite/lanes.rs`.
#[test]
fn every_lane_equals_the_full_map_to_rounding() {
    for method in ["wilson", "newmark"] {
        let s = Scenario::default()
            .with_overrides(&[format!("solver.method={method}")])
            .unwrap();
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let (e, dt) = (&model.excitation, s.solver.dt);
        let cars = cars(&s);
        let per = per_car(e, cars.len());
        let shared = Loads::Shared(&e.load);
        let wd = crate::signal::Filter::wd(dt);
        let two = crate::signal::Filter {
            sections: wd.sections[..2].to_vec(),
        };
        let mut worst = 0.0f64;
        for loads in [shared, Loads::PerCar(&per)] {
            for filter in [&wd, &two] {
                let groups =
                    observation_groups(&cars, loads, -1.2, model.scheme, dt, &filter.sections)
                        .unwrap();
                let accels = LaneGroup::accels(&groups);
                assert_eq!(accels.len(), cars.len());
                for (k, car) in cars.iter().enumerate() {
                    let full = observation_accel(car, loads.of(k), -1.2, model.scheme, dt).unwrap();
                    worst = worst.max(gap(&accels[k], &full));
                    let g = &groups[k / LANES];
                    let filtered = g.filtered_of(k % LANES);
                    // the lanes' filter is the one-history filter's arithmetic
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&filtered), bits(&filter.apply(&accels[k])));
                }
            }
        }
        assert!(worst < 1e-13, "{method}: {worst:e}");
    }
}

/// A car's history is the same bits whichever lane and group it is in:
/// what makes Monte Carlo's results independent of chunking and threads.
#[test]
fn a_cars_history_does_not_depend_on_its_lane() {
    let (s, model) = default_model();
    let (e, dt) = (&model.excitation, s.solver.dt);
    let cars = cars(&s);
    let per = per_car(e, cars.len());
    let wd = crate::signal::Filter::wd(dt);
    let shared = Loads::Shared(&e.load);
    for loads in [shared, Loads::PerCar(&per)] {
        let together =
            observation_groups(&cars, loads, -1.2, model.scheme, dt, &wd.sections).unwrap();
        // reversed: every car in another lane, the short group first
        let reversed: Vec<CarParameters> = cars.iter().rev().cloned().collect();
        let own: Vec<GeneralizedLoad>;
        let reversed_loads = match loads {
            Loads::Shared(_) => loads,
            Loads::PerCar(all) => {
                own = all.iter().rev().cloned().collect();
                Loads::PerCar(&own)
            }
        };
        let apart = observation_groups(
            &reversed,
            reversed_loads,
            -1.2,
            model.scheme,
            dt,
            &wd.sections,
        )
        .unwrap();
        let n = cars.len();
        for k in 0..n {
            let (g, s) = (&together[k / LANES], k % LANES);
            let r = n - 1 - k;
            let (h, q) = (&apart[r / LANES], r % LANES);
            assert_eq!(g.accel_of(s), h.accel_of(q), "car {k}");
            assert_eq!(g.filtered_of(s), h.filtered_of(q), "car {k}");
            // and alone
            let alone = observation_accels(
                &cars[k..=k],
                Loads::Shared(loads.of(k)),
                -1.2,
                model.scheme,
                dt,
            )
            .unwrap();
            assert_eq!(g.accel_of(s), alone[0], "car {k} alone");
        }
    }
}

/// A shorter run on the same thread reuses the buffers of a longer one:
/// its histories are the longer's first steps, no more.
#[test]
fn reused_buffers_hold_only_the_run_they_are_given() {
    let (s, model) = default_model();
    let (e, dt) = (&model.excitation, s.solver.dt);
    let cars = cars(&s);
    let wd = crate::signal::Filter::wd(dt);
    let shared = Loads::Shared(&e.load);
    let full = observation_accels(&cars, shared, -1.2, model.scheme, dt).unwrap();
    let first_steps = e.load.prefix(100);
    let short = Loads::Shared(&first_steps);
    let groups = observation_groups(&cars, short, -1.2, model.scheme, dt, &wd.sections).unwrap();
    for (k, g) in groups.iter().enumerate() {
        assert_eq!((g.accel.len(), g.filtered.len()), (100, 100));
        for s in 0..g.cars {
            assert_eq!(g.accel_of(s), full[k * LANES + s][..100]);
        }
    }
}
