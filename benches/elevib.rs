//! elevib's benchmarks: `cargo bench` (everything) or `cargo bench -- NAME…`
//! to run the groups whose names contain NAME: `pce`, `montecarlo`,
//! `expansion`, `process`, `simulate`, `scaling`, `steps`, `ride`,
//! `machine`, `calibration`, and the whole command's `whole` (single runs)
//! and `sweep` (benches/elevib/whole.rs). Prints a Markdown table per
//! group; docs/performance.md records the figures.
//!
//! A plain timing harness (min and median of repeated runs) rather than a
//! statistics framework: the cases run from milliseconds to tens of seconds,
//! and the figures are read against targets, not against noise.

use elevib::config::{BasisKind, Scenario};
use elevib::model::{Model, observation_accel};
use elevib::record::writer::{Encoding, RecordOptions, write_run};
use elevib::stochastic::basis::random_variables;
use elevib::stochastic::expansion::{collocate, expand, solve_order};
use elevib::stochastic::galerkin::extended_system;
use elevib::stochastic::solve::solve;
use elevib::stochastic::{self, process};
use std::hint::black_box;
use std::time::{Duration, Instant};

#[path = "elevib/whole.rs"]
mod whole;

/// Min and median wall time of `reps` runs (after one warm-up when reps > 1).
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (Duration, Duration) {
    if reps > 1 {
        black_box(f());
    }
    let mut t: Vec<Duration> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            black_box(f());
            start.elapsed()
        })
        .collect();
    t.sort();
    (t[0], t[t.len() / 2])
}

fn ms(d: Duration) -> String {
    format!("{:.3}", d.as_secs_f64() * 1e3)
}

fn scenario(overrides: &[String]) -> Scenario {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    s.validate().unwrap();
    s
}

/// Random variables in order of influence: l1, l2, k, c, m, J.
fn random(r: usize) -> Vec<String> {
    // the shoe's two enter the load, not the matrices: as variables of the
    // operator they only widen the basis (the benchmark's load stays the
    // deterministic one, which costs the same a step)
    let names = ["l1", "l2", "k", "c", "m", "J", "shoe_E", "shoe_k"];
    let mut o: Vec<String> = names.iter().map(|n| format!("random.{n}.cv=0")).collect();
    for n in &names[..r] {
        o.push(format!("random.{n}.cv=0.05"));
    }
    o
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l.to_string())
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// The whole run of a model into MCAP bytes in memory.
fn record(model: &Model) -> Vec<u8> {
    let (result, report) = elevib::report::run(model, &|_| {}).unwrap();
    write_run(
        std::io::Cursor::new(Vec::new()),
        model,
        &result,
        &report,
        &RecordOptions::default(),
    )
    .unwrap()
    .into_inner()
}

fn pce() {
    println!("\n## Default PCE solve (order 3 tensor, 16 terms, 32 DOF, 6 251 steps)\n");
    println!("| case | min (ms) | median (ms) |\n|---|---|---|");
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let (a, b) = time(20, || {
        extended_system(&s.parameter_means(), &vars, &s.pce, s.pce.first_order())
    });
    println!("| assemble the extended system | {} | {} |", ms(a), ms(b));
    let system = extended_system(&s.parameter_means(), &vars, &s.pce, s.pce.first_order());
    let e = &model.excitation;
    let (a, b) = time(20, || {
        solve(&system, &e.load, -1.2, 1e-3, model.scheme).unwrap()
    });
    println!("| integrate (Wilson-θ) | {} | {} |", ms(a), ms(b));
    let (a, b) = time(20, || Model::build(&s.validate().unwrap(), None).unwrap());
    println!(
        "| model: rail, shoe law, excitation | {} | {} |",
        ms(a),
        ms(b)
    );
}

/// The expansion as a run makes it: one order alone, with its truncation
/// estimate (one more order), `auto`, and collocation.
fn expansion() {
    println!("\n## The expansion of the default scenario (6 251 steps)\n");
    println!("| case | min (ms) | median (ms) |\n|---|---|---|");
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let vars = random_variables(&s);
    let e = &model.excitation;
    let order = |p| solve_order(&model, &vars, &e.load, p).unwrap();
    let (a, b) = time(20, || order(3));
    println!("| Galerkin order 3 alone | {} | {} |", ms(a), ms(b));
    for (label, sets) in [
        (
            "Galerkin order 3 with its estimate (orders 3 and 4)",
            vec![],
        ),
        (
            "pce.order=auto (orders 2, 3, 4)",
            vec!["pce.order=auto".to_string()],
        ),
        (
            "collocation order 3 (16 runs) with its estimate (25 more)",
            vec!["pce.method=collocation".to_string()],
        ),
    ] {
        let s = scenario(&sets);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let (a, b) = time(20, || {
            expand(&model, &vars, &model.excitation.load).unwrap()
        });
        println!("| {label} | {} | {} |", ms(a), ms(b));
    }
    let basis = elevib::stochastic::basis::Basis::new(
        vars.iter().map(|v| v.family).collect(),
        3,
        BasisKind::Tensor,
    );
    let (a, b) = time(20, || collocate(&model, &vars, &basis, &e.load).unwrap());
    println!(
        "| collocation order 3 alone (16 runs) | {} | {} |",
        ms(a),
        ms(b)
    );
}

fn montecarlo() {
    println!("\n## Monte Carlo (default scenario, 6 251 steps per sample)\n");
    println!("| case | min (ms) | median (ms) |\n|---|---|---|");
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let e = &model.excitation;
    let (a, b) = time(50, || {
        observation_accel(&model.car, &e.load, -1.2, model.scheme, 1e-3).unwrap()
    });
    println!("| one sample | {} | {} |", ms(a), ms(b));
    montecarlo_stages(&model);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let s = scenario(&["montecarlo.samples=10000".into()]);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let (a, b) = time(3, || {
            pool.install(|| stochastic::response(&model, &|_| {}).unwrap())
        });
        println!(
            "| 10⁴ samples + PCE, {threads} thread(s) | {} | {} |",
            ms(a),
            ms(b)
        );
    }
}

/// 10⁴ samples on one thread, stage by stage: the cars, their statistics,
/// the Wd filter and the ride figures (what a Monte Carlo run adds).
fn montecarlo_stages(model: &Model) {
    use elevib::model::batch::{Loads, observation_groups};
    use elevib::stochastic::montecarlo::{Accumulator, ChunkHistories};
    use elevib::stochastic::ride::RideContext;
    let s = &model.scenario;
    let vars = random_variables(s);
    let cars: Vec<_> = (0..10_000)
        .map(|i| {
            let p = stochastic::montecarlo::sample_parameters(s.parameter_means(), &vars, 1, i)
                .unwrap();
            elevib::model::car::CarParameters::from_values(&p)
        })
        .collect();
    let e = &model.excitation;
    let loads = Loads::Shared(&e.load);
    let h = model.observation_height();
    let ctx = RideContext::of(s);
    let stepped = |cars: &[_], sections| {
        observation_groups(cars, loads, h, model.scheme, s.solver.dt, sections).unwrap()
    };
    let (a, b) = time(3, || {
        for chunk in cars.chunks(32) {
            black_box(stepped(chunk, &[]));
        }
    });
    println!("| 10⁴ samples, 1 thread: cars | {} | {} |", ms(a), ms(b));
    let (a, b) = time(3, || {
        for chunk in cars.chunks(32) {
            black_box(stepped(chunk, &ctx.filter.sections));
        }
    });
    println!(
        "| 10⁴ samples, 1 thread: cars with their Wd filter | {} | {} |",
        ms(a),
        ms(b)
    );
    let groups = stepped(&cars[..32], &ctx.filter.sections);
    let (a, b) = time(3, || {
        for _ in 0..10_000 / 32 {
            let mut acc = Accumulator::new(groups[0].accel.len());
            groups.accumulate(&mut acc);
            black_box(acc);
        }
    });
    println!(
        "| 10⁴ samples, 1 thread: statistics | {} | {} |",
        ms(a),
        ms(b)
    );
    let (a, b) = time(3, || {
        for _ in 0..10_000 / 32 {
            black_box(ctx.figures_groups(&groups));
        }
    });
    println!(
        "| 10⁴ samples, 1 thread: ride figures of the filtered histories | {} | {} |",
        ms(a),
        ms(b)
    );
}

fn process_mode() {
    println!("\n## Process mode (SD under the random rail excitation)\n");
    println!("| case | min (ms) | median (ms) |\n|---|---|---|");
    let s = scenario(&["stats.mode=process".into()]);
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let noise = elevib::stochastic::noise::NoiseGrid::of(&model);
    let (a, b) = time(10, || process::chaos_loads(&model, &noise, 3));
    println!(
        "| noise chaos of the shoe force (degree 3) | {} | {} |",
        ms(a),
        ms(b)
    );
    let loads = process::chaos_loads(&model, &noise, 3);
    let vars = random_variables(&s);
    let (a, b) = time(5, || {
        process::excitation_variance(&model, &vars, &loads, 3).unwrap()
    });
    println!(
        "| E_ξ[Var(a|ξ)], {} parameter nodes, {} features | {} | {} |",
        process::parameter_rule(&vars, process::points_per_variable(2, 3)).len(),
        loads.last.len(),
        ms(a),
        ms(b)
    );
    let (a, b) = time(5, || stochastic::response(&model, &|_| {}).unwrap());
    println!("| whole process-mode analysis | {} | {} |", ms(a), ms(b));
}

fn simulate() {
    println!("\n## The whole `simulate` (model, PCE, report, MCAP in memory)\n");
    println!("| case | min (ms) | median (ms) | MCAP bytes |\n|---|---|---|---|");
    for (label, over) in [
        ("default", vec![]),
        (
            "default + 10⁴ MC",
            vec!["montecarlo.samples=10000".to_string()],
        ),
        ("process mode", vec!["stats.mode=process".to_string()]),
    ] {
        let s = scenario(&over);
        let mut size = 0;
        let (a, b) = time(if over.is_empty() { 10 } else { 3 }, || {
            size = record(&Model::build(&s.validate().unwrap(), None).unwrap()).len();
        });
        println!("| {label} | {} | {} | {size} |", ms(a), ms(b));
    }
    let model = Model::build(&Scenario::default().validate().unwrap(), None).unwrap();
    let (result, report) = elevib::report::run(&model, &|_| {}).unwrap();
    for encoding in [Encoding::Json, Encoding::Packed] {
        let options = RecordOptions {
            encoding,
            ..Default::default()
        };
        let mut size = 0;
        let (a, b) = time(10, || {
            let out = std::io::Cursor::new(Vec::new());
            size = write_run(out, &model, &result, &report, &options)
                .unwrap()
                .into_inner()
                .len();
        });
        println!(
            "| MCAP write alone (default, {encoding:?}) | {} | {} | {size} |",
            ms(a),
            ms(b)
        );
    }
}

fn scaling() {
    let only: Option<(usize, usize, String)> =
        std::env::var("ELEVIB_BENCH_CASE").ok().and_then(|v| {
            let mut it = v.split(',');
            Some((
                it.next()?.parse().ok()?,
                it.next()?.parse().ok()?,
                it.next()?.to_string(),
            ))
        });
    println!("\n## Scaling: R random variables × order p (default motion, 6 251 steps)\n");
    println!(
        "| basis | R | p | terms | DOF | solver | pattern entries / merged 2×2 blocks | assemble (ms) | solve (ms) | µs/step | MCAP MB | peak RSS MiB |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for kind in [BasisKind::Total, BasisKind::Tensor] {
        for r in 1..=8 {
            for p in 1..=5 {
                if r > 6 && only.is_none() {
                    continue;
                }
                let terms = elevib::stochastic::basis::basis_size(r, p, kind);
                let kind_name = if kind == BasisKind::Tensor {
                    "tensor"
                } else {
                    "total"
                };
                // above 4 096 terms only when asked for by ELEVIB_BENCH_CASE
                if (terms > 4096 && only.is_none())
                    || only
                        .as_ref()
                        .is_some_and(|(rr, pp, k)| (*rr, *pp, k.as_str()) != (r, p, kind_name))
                {
                    continue;
                }
                let mut over = random(r);
                // bases above the scenario's limit (MAX_BASIS_TERMS) are built
                // directly at order p from a scenario validated at order 1
                let beyond = terms > elevib::config::MAX_BASIS_TERMS;
                over.push(format!("pce.order={}", if beyond { 1 } else { p }));
                over.push(format!(
                    "pce.basis={}",
                    if kind == BasisKind::Tensor {
                        "tensor"
                    } else {
                        "total"
                    }
                ));
                let s = scenario(&over);
                let model = Model::build(&s.validate().unwrap(), None).unwrap();
                let vars = random_variables(&s);
                let start = Instant::now();
                let system = extended_system(&s.parameter_means(), &vars, &s.pce, p);
                let assemble = start.elapsed();
                let e = &model.excitation;
                let reps = if terms <= 64 { 3 } else { 1 };
                let mut stats = Default::default();
                let (solve_t, _) = time(reps, || {
                    let r = solve(&system, &e.load, -1.2, 1e-3, model.scheme).unwrap();
                    stats = r.solver;
                });
                let dofs = system.dofs();
                let solver = if stats.solves == 0 {
                    "dense inverse".to_string()
                } else {
                    format!(
                        "PCG, {:.1} it/step (max {})",
                        stats.mean_iterations, stats.max_iterations
                    )
                };
                let mcap = if terms >= 84 && !beyond {
                    format!("{:.1}", record(&model).len() as f64 / 1e6)
                } else {
                    String::new()
                };
                let mut all = system.operator.stiffness.clone();
                all.extend(
                    system
                        .operator
                        .mass
                        .iter()
                        .chain(&system.operator.damping)
                        .cloned(),
                );
                let blocks = elevib::sparse::BlockCsr::new(&system.operator, &all).nonzero_blocks();
                println!(
                    "| {kind:?} | {r} | {p} | {terms} | {dofs} | {solver} | {} / {blocks} | {} | {} | {:.1} | {mcap} | {:.0} |",
                    system.nonzeros(),
                    ms(assemble),
                    ms(solve_t),
                    solve_t.as_secs_f64() * 1e6 / 6250.0,
                    peak_rss_mib()
                );
            }
        }
    }
}

fn steps() {
    println!("\n## Cost against duration and dt (default PCE, order 3 tensor)\n");
    println!(
        "| duration (s) | dt (ms) | steps | PCE solve (ms) | µs/step |\n|---|---|---|---|---|"
    );
    for (duration, dt) in [
        (6.25, 1e-3),
        (12.5, 1e-3),
        (25.0, 1e-3),
        (6.25, 5e-4),
        (6.25, 2e-3),
    ] {
        let s = scenario(&[
            format!("motion.duration={duration}"),
            format!("solver.dt={dt}"),
        ]);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let vars = random_variables(&s);
        let system = extended_system(&s.parameter_means(), &vars, &s.pce, s.pce.first_order());
        let e = &model.excitation;
        let (a, _) = time(5, || {
            solve(&system, &e.load, -1.2, dt, model.scheme).unwrap()
        });
        let n = s.steps();
        println!(
            "| {duration} | {} | {n} | {} | {:.2} |",
            dt * 1e3,
            ms(a),
            a.as_secs_f64() * 1e6 / n as f64
        );
    }
}

fn ride() {
    println!("\n## Ride figures of the default scenario (10⁴ samples, 6 251 steps)\n");
    println!("| case | min (ms) | median (ms) |\n|---|---|---|");
    use elevib::stochastic::ride::RideContext;
    use elevib::stochastic::surrogate::Surrogate;
    let s = Scenario::default();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let at_mean = model.deterministic_response().unwrap().accel;
    let result = stochastic::response(&model, &|_| {}).unwrap();
    let ctx = RideContext::of(&s);
    let surrogate = Surrogate::new(&ctx, &result.basis, &result.variables, &result.pce);
    let points: Vec<Vec<f64>> = (0..10_000)
        .map(|i| surrogate.draw(elevib::random::Purpose::RideParameters, s.ride.seed, i))
        .collect();
    let (a, b) = time(7, || surrogate.figures(&points));
    println!(
        "| distribution: 10⁴ surrogate samples, weighted + unweighted | {} | {} |",
        ms(a),
        ms(b)
    );
    let (a, b) = time(7, || {
        surrogate.band(&points[..elevib::stochastic::ride::BAND_SAMPLES])
    });
    println!("| P5–P95 band from 1 000 samples | {} | {} |", ms(a), ms(b));
    let fixed = scenario(&["ride.samples=10000".to_string()]);
    let fixed_model = Model::build(&fixed.validate().unwrap(), None).unwrap();
    let (a, b) = time(7, || {
        stochastic::judge(&fixed_model, &at_mean, &result, &|_| {}).unwrap()
    });
    println!(
        "| whole verdict at ride.samples = 10⁴ (distribution, band, Sobol by regression) | {} | {} |",
        ms(a),
        ms(b)
    );
    let (a, b) = time(7, || {
        stochastic::judge(&model, &at_mean, &result, &|_| {}).unwrap()
    });
    let auto = stochastic::judge(&model, &at_mean, &result, &|_| {}).unwrap();
    println!(
        "| whole verdict, ride.samples = auto ({} samples) | {} | {} |",
        auto.ride.distribution.samples,
        ms(a),
        ms(b)
    );
    let families: Vec<_> = result.variables.iter().map(|v| v.family).collect();
    let figures = surrogate.figures(&points);
    let (a, b) = time(7, || {
        elevib::stochastic::sensitivity::RideSensitivity::of(
            &families,
            &points,
            &figures,
            s.ride.weighting,
        )
    });
    println!(
        "| ride-figure Sobol indices (regression on the 10⁴ samples, max and A95) | {} | {} |",
        ms(a),
        ms(b)
    );
    // six random variables: the surrogate over every term
    for (label, basis) in [
        ("total degree 3, 84 terms", "total"),
        ("tensor order 3, 4 096 terms", "tensor"),
    ] {
        let mut overrides = random(6);
        overrides.push(format!("pce.basis={basis}"));
        let s = scenario(&overrides);
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let at_mean = model.deterministic_response().unwrap().accel;
        let result = stochastic::response(&model, &|_| {}).unwrap();
        let (a, b) = time(3, || {
            stochastic::judge(&model, &at_mean, &result, &|_| {}).unwrap()
        });
        let verdict = stochastic::judge(&model, &at_mean, &result, &|_| {}).unwrap();
        println!(
            "| whole verdict, six variables, {label} (sampled: {} terms, {:.2} % of the variance) | {} | {} |",
            verdict.ride.surrogate.terms,
            100.0 * verdict.ride.surrogate.variance_share,
            ms(a),
            ms(b)
        );
    }
}

/// `calibrate`, whole calibration after the prior run, wall time: two
/// variables (k, c) on the sample ride (samples/ride.csv on
/// samples/survey.csv), and six (m, k, c, l1, shoe_E, shoe_k) on a ride
/// made by a deterministic run at m = 1 020 kg, k = 8 000 N/m,
/// c = 110 N·s/m, l1 = 1.61 m, shoe_E = 24 MPa with 4 mm/s² of meter noise
/// on the generated rail.
fn calibration() {
    println!("\n## Calibration (3 149 samples fitted)\n");
    println!("| case | min (ms) | median (ms) | passes | last pass's likelihood spread (nats) |");
    println!("|---|---|---|---|---|");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    let survey = std::fs::read_to_string(root.join("survey.csv")).unwrap();
    let rail = elevib::survey::parse(&survey, "survey.csv", &Default::default()).unwrap();
    let text = std::fs::read_to_string(root.join("ride.csv")).unwrap();
    let sample_ride = elevib::measured::import::parse(&text, "ride.csv", &Default::default())
        .unwrap()
        .ride;
    let strings = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let two = strings(&[
        "random.l1.cv=0",
        "random.l2.cv=0",
        "random.k.cv=0.1",
        "random.c.cv=0.2",
    ]);
    let six = strings(&[
        "random.J.cv=0",
        "random.l2.cv=0",
        "random.m.cv=0.05",
        "random.k.cv=0.1",
        "random.c.cv=0.2",
        "random.l1.cv=0.02",
        "random.shoe_E.cv=0.1",
        "random.shoe_k.cv=0.1",
        "pce.order=2",
        "calibration.draws=10000",
    ]);
    let truth = strings(&[
        "car.m=1020",
        "car.k=8000",
        "car.c=110",
        "car.l1=1.61",
        "shoe.E=24e6",
    ]);
    let made = Model::build(
        &scenario(&[six.clone(), truth].concat()).validate().unwrap(),
        None,
    )
    .unwrap();
    let meter = elevib::measured::synthetic::Meter {
        rate_hz: 512.0,
        lead_s: 0.6,
        tail_s: 0.5,
        noise: 4e-3,
        seed: 7,
    };
    let accel = made.deterministic_response().unwrap().accel;
    let six_ride = elevib::measured::synthetic::record(
        &made.excitation.t,
        &accel,
        elevib::measured::MeterAxis::Y,
        false,
        &meter,
    );
    let cases = [
        (
            "two variables (k, c), sample ride",
            two,
            Some(&rail),
            &sample_ride,
            3.0,
        ),
        (
            "six variables (m, k, c, l1, shoe_E, shoe_k)",
            six,
            None,
            &six_ride,
            0.6,
        ),
    ];
    for (name, overrides, rail, ride, lag) in cases {
        let s = scenario(&overrides);
        let model = Model::build(&s.validate().unwrap(), rail).unwrap();
        let result = stochastic::response(&model, &|_| {}).unwrap();
        let run = || elevib::calibrate::calibrate(&model, rail, &result, ride, lag, &|_| {});
        let (a, b) = time(3, || run().unwrap());
        let out = run().unwrap();
        let passes = &out.calibration.passes;
        println!(
            "| {name} | {} | {} | {} | {:.3} |",
            ms(a),
            ms(b),
            passes.len(),
            passes.last().map_or(f64::NAN, |p| p.log_weight_spread)
        );
    }
}

/// Fused multiply-adds on one core: twelve independent chains of eight
/// lanes, enough to cover an FMA's latency at its issue rate, so the loop
/// runs at the core's peak (the ceiling the products of the ride verdict
/// are measured against). Compiled per SIMD level like the library's
/// kernels: on the baseline target `mul_add` is a call to a software
/// routine, not an instruction.
#[multiversion::multiversion(targets = "simd")]
fn fma_chains(rounds: usize, x: f64) -> f64 {
    let mut acc = [[0.0f64; 8]; 12];
    let (a, b) = ([x; 8], [1.0 - 1e-12; 8]);
    for _ in 0..rounds {
        for chain in acc.iter_mut() {
            for lane in 0..8 {
                chain[lane] = chain[lane].mul_add(b[lane], a[lane]);
            }
        }
    }
    acc.iter().flatten().sum()
}

fn machine() {
    println!("\n## The machine\n");
    println!("| case | min (ms) | median (ms) | rate at the minimum |");
    println!("|---|---|---|---|");
    let rounds = 10_000_000;
    let (a, b) = time(5, || fma_chains(rounds, black_box(1e-3)));
    let fmas = (rounds * 12 * 8) as f64;
    println!(
        "| {:.1e} f64 fused multiply-adds on one core (12 chains × 8 lanes) | {} | {} | {:.1} GFMA/s |",
        fmas,
        ms(a),
        ms(b),
        fmas / a.as_secs_f64() / 1e9
    );
}

fn main() {
    // the command's allocator settings, so in-process figures are its own
    elevib::memory::keep_freed_memory();
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let groups: [(&str, fn()); 12] = [
        ("machine", machine),
        ("ride", ride),
        ("pce", pce),
        ("expansion", expansion),
        ("montecarlo", montecarlo),
        ("process", process_mode),
        ("simulate", simulate),
        ("steps", steps),
        ("scaling", scaling),
        ("calibration", calibration),
        ("whole", whole::single_runs),
        ("sweep", whole::sweep),
    ];
    println!(
        "# elevib benchmarks ({} threads available)",
        rayon::current_num_threads()
    );
    for (name, run) in groups {
        if filters.is_empty() || filters.iter().any(|f| name.contains(f.as_str())) {
            run();
        }
    }
}
