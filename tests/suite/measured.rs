//! Measured rides (docs/measured.md): the meter CSV import and its bad
//! inputs, the rating against closed forms, the cruise found from z, and a
//! ride held against the prediction — the lag found, the rank counted from
//! the distribution's own samples, a ride at the mean parameters inside
//! the band.

use crate::util::{elevib, files_in, stderr, stdout};
use elevib::config::Scenario;
use elevib::measured::comparison::Alignment;
use elevib::measured::import::{AccelUnit, RideFormat, TimeUnit, parse};
use elevib::measured::rating::{WindowRule, max_pkpk_pair, rate};
use elevib::measured::synthetic::{Meter, record};
use elevib::measured::{MeasuredRide, MeterAxis};
use elevib::model::Model;
use elevib::report::measured::{MeasuredInput, run_with_ride};
use std::path::Path;

fn read(text: &str) -> Result<elevib::measured::import::ImportedRide, String> {
    parse(text, "m.csv", &RideFormat::default()).map_err(|e| e.to_string())
}

fn err(text: &str) -> String {
    read(text).unwrap_err()
}

/// Every bad input names the file, the line (and column) and the fix.
#[test]
fn every_bad_meter_csv_names_file_line_column_and_the_fix() {
    let cases: &[(&str, &[&str])] = &[
        ("", &["m.csv: empty", "header row"]),
        ("# only\n\n", &["m.csv: empty"]),
        ("time_s,y\n", &["m.csv: has a header row but no data rows"]),
        (
            "time_s,y\n0,0.1\n",
            &["m.csv: holds one sample", "two or more"],
        ),
        (
            "time_s,y\n0,0.1\n0.001,NaN\n",
            &["m.csv, line 3, column `y`", "finite"],
        ),
        (
            "time_s,y\n0,0.1\n0.001,\n",
            &["m.csv, line 3, column `y`", "blank"],
        ),
        (
            "time_s,y\n0,0.1\n,0.2\n",
            &["line 3, column `time_s`", "blank"],
        ),
        (
            "time_s,y\n0,0.1\n0.001,abc\n",
            &["line 3, column `y`", "`abc` is not a number"],
        ),
        (
            "time_s,y\n0,0.1\n0.001,0.2,7\n",
            &["m.csv, line 3", "malformed row", "2 columns"],
        ),
        (
            "time_s,y\n0,0\n0.001,0\n0.001,0\n",
            &["m.csv, line 4", "does not follow", "increase strictly"],
        ),
        (
            "time_s,y\n0,0\n0.001,0\n0.002,0\n0.005,0\n0.006,0\n",
            &["m.csv, line 5", "a gap", "3.00 times the record's step"],
        ),
        (
            "time_s,y\n0,0\n0.001,0\n0.0012,0\n0.002,0\n0.003,0\n",
            &["m.csv, line 4", "an extra row"],
        ),
        (
            "time_s,y\n0,0.1\n0.001,25\n",
            &[
                "m.csv, line 3, column `y`",
                "beyond 2 g",
                "--units",
                "--accept-large",
            ],
        ),
        ("speed,y\n0,0\n1,0\n", &["no time column", "--time-column"]),
        (
            "time_s,speed\n0,0\n1,0\n",
            &["no acceleration column", "--axis y=COL"],
        ),
        (
            "t,y,acc_y\n0,0,0\n1,0,0\n",
            &["`y` and `acc_y` both read as axis y", "--axis y=COL"],
        ),
        (
            "time_ms,y [g],z [mg]\n0,0,0\n1,0,0\n",
            &["name different units", "--units"],
        ),
    ];
    for (text, needles) in cases {
        let e = err(text);
        for n in *needles {
            assert!(e.contains(n), "{text:?}: {e}\n(missing {n:?})");
        }
    }
    // beyond 2 g is taken when asked
    let large = RideFormat {
        accept_large: true,
        ..RideFormat::default()
    };
    assert!(parse("time_s,y\n0,0.1\n0.001,25\n", "m.csv", &large).is_ok());
    // a flag that contradicts the header is refused, naming both
    let ms = RideFormat {
        time_units: Some(TimeUnit::Seconds),
        ..RideFormat::default()
    };
    let e = parse("time_ms,y\n0,0\n1,0\n", "m.csv", &ms)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`time_ms` names ms but --time-units says s"),
        "{e}"
    );
}

/// From the command line: a non-zero exit, the message, nothing written.
#[test]
fn a_bad_meter_csv_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.csv"), "time_s,y\n0,0.1\n0.001,NaN\n").unwrap();
    let before = std::fs::read(dir.path().join("m.csv")).unwrap();
    let o = elevib(&["import-ride", "m.csv", "-o", "ride.mcap"], dir.path());
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("m.csv, line 3, column `y`: `NaN` is not a finite number"),
        "{}",
        stderr(&o)
    );
    assert_eq!(files_in(dir.path()), ["m.csv"]);
    assert_eq!(std::fs::read(dir.path().join("m.csv")).unwrap(), before);
    let o = elevib(
        &["import-ride", "m.csv", "-o", "r.mcap", "--axis", "w=col"],
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("the axis is x, y or z"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn header_spellings_and_delimiters_are_recognised() {
    for (header, axes) in [
        ("t,x,y,z", "xyz"),
        ("time,ax,ay,az", "xyz"),
        ("Time_s,acc_x,acc_y,acc_z", "xyz"),
        ("TIME (s),a_x,a_y", "xy"),
        ("timestamp,Accel X,Accel Y,Accel Z", "xyz"),
        ("time_s,x_acc,z_acc", "xz"),
        ("elapsed,Acceleration Y [m/s^2]", "y"),
    ] {
        let cols = header.split(',').count();
        let row = |t: &str| format!("{t}{}", ",0.01".repeat(cols - 1));
        for sep in [",", ";", "\t"] {
            let text =
                format!("# meter\n{header}\n{}\n{}\n", row("0"), row("0.5")).replace(',', sep);
            let r = read(&text).unwrap_or_else(|e| panic!("{header} ({sep:?}): {e}"));
            let found: String = r.ride.axes.iter().map(|(a, _)| a.name()).collect();
            assert_eq!(found, axes, "{header}");
            assert_eq!(r.ride.t, [0.0, 0.5]);
        }
    }
    // named columns win, the others are still found
    let format = RideFormat {
        time_column: Some("Zeit".into()),
        axis_columns: vec![(MeterAxis::Y, "Quer".into())],
        ..RideFormat::default()
    };
    let r = parse("Zeit,Quer,z\n0,1,2\n1,3,4\n", "m.csv", &format).unwrap();
    assert_eq!(r.ride.axis(MeterAxis::Y), Some(&[1.0, 3.0][..]));
    assert_eq!(r.ride.axis(MeterAxis::Z), Some(&[2.0, 4.0][..]));
}

/// The same record in g, mg, Gal and m/s² reads as the same m/s²; time in
/// ms (flag or header) as the same seconds.
#[test]
fn units_convert_to_si() {
    let g = [0.0123, -0.0456, 0.0789, 0.001];
    let file = |scale: f64, header: &str, tscale: f64| {
        let mut s = format!("{header}\n");
        for (i, v) in g.iter().enumerate() {
            s += &format!("{},{}\n", i as f64 * 0.002 * tscale, v * scale);
        }
        s
    };
    let si = read(&file(9.806_65, "time_s,y", 1.0)).unwrap().ride;
    let with = |units, text: String| {
        let f = RideFormat {
            units: Some(units),
            ..RideFormat::default()
        };
        parse(&text, "m.csv", &f).unwrap().ride
    };
    for (ride, what) in [
        (with(AccelUnit::G, file(1.0, "time_s,y", 1.0)), "g"),
        (with(AccelUnit::MilliG, file(1000.0, "time_s,y", 1.0)), "mg"),
        (with(AccelUnit::Gal, file(980.665, "time_s,y", 1.0)), "gal"),
        (
            read(&file(1.0, "time_ms,y [g]", 1000.0)).unwrap().ride,
            "g and ms from the header",
        ),
    ] {
        let (a, b) = (
            ride.axis(MeterAxis::Y).unwrap(),
            si.axis(MeterAxis::Y).unwrap(),
        );
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-15 * y.abs().max(1e-3),
                "{what}: {x} vs {y}"
            );
        }
        for (x, y) in ride.t.iter().zip(&si.t) {
            assert!((x - y).abs() < 1e-15, "{what}: {x} vs {y}");
        }
    }
}

fn uniform(rate: f64, seconds: f64, mut f: impl FnMut(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
    let n = (rate * seconds) as usize + 1;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
    let x = t.iter().map(|&t| f(t)).collect();
    (t, x)
}

/// A sine of amplitude A at f: unweighted pk-pk 2A where the samples hit
/// the crests (to 1e-9), weighted 2A·|Wd(f)| after the transient, within
/// the digital filter's gain error and the sampling of the crest.
#[test]
fn a_sine_rates_at_twice_its_amplitude_times_wd() {
    let rate_hz = 512.0;
    for f in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0] {
        let a = 0.05;
        let (t, x) = uniform(rate_hz, 40.0, |t| {
            a * (2.0 * std::f64::consts::PI * f * t).sin()
        });
        let ride = MeasuredRide {
            t,
            axes: vec![(MeterAxis::Y, x)],
        };
        // after 20 s the 0.4 Hz high-pass has settled to e^-30
        let r = rate(&ride, Some([20.0, 40.0]), 1.0 / rate_hz, true).unwrap();
        let fig = r.axes[0].figures;
        assert!(
            (fig.max_pkpk_unweighted - 2.0 * a).abs() < 1e-9,
            "{f} Hz: {fig:?}"
        );
        assert!((fig.a95_pkpk_unweighted - 2.0 * a).abs() < 1e-9, "{f} Hz");
        let analog = elevib::signal::wd_analog_gain(f);
        let digital = elevib::signal::Filter::wd(1.0 / rate_hz).gain(f, 1.0 / rate_hz);
        let sampling = 1.0 - (std::f64::consts::PI * f / rate_hz).cos();
        let bound = 2.0 * a * ((digital - analog).abs() + analog * sampling) + 1e-12;
        let expected = 2.0 * a * analog;
        assert!(
            (fig.max_pkpk - expected).abs() <= bound,
            "{f} Hz: {} vs {expected} (bound {bound})",
            fig.max_pkpk
        );
        assert!(fig.a95_pkpk <= fig.max_pkpk && fig.a95_pkpk >= expected - bound);
    }
}

/// The half-cycle rules of §12 by hand: a 0 joins the half-cycle before
/// it, the pieces before the first and after the last sign change do not
/// count; the max pair is the one the figures sum.
#[test]
fn half_cycles_are_counted_as_the_model_says() {
    // pieces: [1] | [-2, -3, 0] | [4] | [-1] | [5, 2]
    let x = [1.0, -2.0, -3.0, 0.0, 4.0, -1.0, 5.0, 2.0];
    let p = elevib::signal::peak_to_peak(&x).unwrap();
    // complete: [-2,-3,0] peak 3, [4] peak 4, [-1] peak 1 → values 7, 5
    assert_eq!((p.max, p.values), (7.0, 2));
    assert_eq!(max_pkpk_pair(&x), Some((2, 4)));
    assert_eq!(max_pkpk_pair(&[1.0, -1.0, 1.0]), None);
    // the pair's sum is the max on signals of every kind
    let mut seed = 7u64;
    for _ in 0..200 {
        let x: Vec<f64> = (0..300)
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let v = ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5;
                if v.abs() < 0.05 { 0.0 } else { v }
            })
            .collect();
        match (max_pkpk_pair(&x), elevib::signal::peak_to_peak(&x)) {
            (Some((a, b)), Some(p)) => assert_eq!(x[a].abs() + x[b].abs(), p.max),
            (None, None) => {}
            other => panic!("{other:?}"),
        }
    }
}

fn trapezoid_z(jerk: Option<f64>, seed: u64) -> (MeasuredRide, f64, f64) {
    use elevib::config::{MotionConfig, MotionProfileKind};
    let (speed, acceleration) = (4.0, 0.9);
    let ramp = elevib::model::motion::ramp_time(speed, acceleration, jerk);
    let cfg = MotionConfig {
        profile: MotionProfileKind::Trapezoid,
        speed,
        start: 0.0,
        duration: 2.0 * ramp + 8.0,
        acceleration,
        jerk,
        travel: None,
    };
    let motion = elevib::model::motion::Motion::from_config(&cfg);
    let (rest, rate_hz) = (2.0, 512.0);
    let total = cfg.duration + 2.0 * rest;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let noise = rand_distr::Normal::new(0.0, 0.03).unwrap();
    let (t, z) = uniform(rate_hz, total, |t| {
        let trip = t - rest;
        let a = if (0.0..=cfg.duration).contains(&trip) {
            motion.at(trip).acceleration
        } else {
            0.0
        };
        // a meter that reports gravity, with 3 mg of noise
        9.81 + a + rand_distr::Distribution::sample(&noise, &mut rng)
    });
    let y = vec![0.0; t.len()];
    let ride = MeasuredRide {
        t,
        axes: vec![(MeterAxis::Y, y), (MeterAxis::Z, z)],
    };
    (ride, rest + ramp, rest + cfg.duration - ramp)
}

/// The constant-speed region found from z ends the ramps within 0.1 s of
/// their true ends, with and without a jerk limit, through 3 mg of noise.
#[test]
fn the_cruise_is_found_from_z_within_a_tenth_of_a_second() {
    for (jerk, seed) in [(None, 1), (Some(1.0), 2), (Some(0.6), 3)] {
        let (ride, end, start) = trapezoid_z(jerk, seed);
        let z = ride.axis(MeterAxis::Z).unwrap();
        let (window, rule) = elevib::measured::rating::cruise(&ride.t, z, ride.step());
        let WindowRule::Cruise {
            ramp_end,
            ramp_start,
        } = rule
        else {
            panic!("{rule:?}");
        };
        let (found_end, found_start) = (ramp_end.unwrap(), ramp_start.unwrap());
        assert!(
            (found_end - end).abs() < 0.1,
            "{jerk:?}: ramp ends {found_end} vs {end}"
        );
        assert!(
            (found_start - start).abs() < 0.1,
            "{jerk:?}: ramp starts {found_start} vs {start}"
        );
        assert_eq!(window, [found_end, found_start]);
    }
    // no ramp in z: the whole record
    let (t, z) = uniform(512.0, 5.0, |t| 9.81 + 0.003 * (40.0 * t).sin());
    let (w, rule) = elevib::measured::rating::cruise(&t, &z, 1.0 / 512.0);
    assert_eq!(w, [0.0, 5.0]);
    assert!(matches!(rule, WindowRule::Whole { .. }));
}

fn model_at(settings: &[&str]) -> Model {
    let s = Scenario::default()
        .with_overrides(settings)
        .unwrap()
        .validate()
        .unwrap();
    Model::build(&s, None).unwrap()
}

fn meter(lead_s: f64, noise: f64, seed: u64) -> Meter {
    Meter {
        rate_hz: 512.0,
        lead_s,
        tail_s: 1.0,
        noise,
        seed,
    }
}

/// A synthetic ride made at `settings`, recorded with `lead` s of lag.
fn ride_at(settings: &[&str], lead: f64, noise: f64) -> MeasuredRide {
    let model = model_at(settings);
    let response = model.deterministic_response().unwrap();
    record(
        &model.excitation.t,
        &response.accel,
        MeterAxis::Y,
        true,
        &meter(lead, noise, 5),
    )
}

/// Rides made at other values of the parameters that leave the shoes'
/// geometry alone, with meter noise and a known lag: the lag is found to
/// one step. A different l1 moves the joint hits by Δl/v, and the lag found
/// moves with it (the words say the alignment cannot tell the two apart).
#[test]
fn the_lag_is_found_to_one_step() {
    let prediction = model_at(&[]);
    let dt = prediction.scenario.solver.dt;
    let lead = 2.5;
    for settings in [
        &["car.m=1080"][..],
        &["car.J=1350"],
        &["car.k=8400", "car.c=96"],
        &["shoe.E=2.2e7"],
        &["shoe.k=9e4"],
    ] {
        let ride = ride_at(settings, lead, 4e-3);
        let input = MeasuredInput {
            ride: &ride,
            alignment: Alignment::Search { max_lag: 5.0 },
        };
        let (_, report) = run_with_ride(&prediction, Some(input), &|_| {}).unwrap();
        let m = report.measured.unwrap();
        assert!(
            (m.lag_s - lead).abs() <= dt * 1.000_001,
            "{settings:?}: lag {}",
            m.lag_s
        );
        assert!(m.correlation > 0.8, "{settings:?}: r = {}", m.correlation);
    }
    let ride = ride_at(&["car.l1=1.68"], lead, 4e-3);
    let input = MeasuredInput {
        ride: &ride,
        alignment: Alignment::Search { max_lag: 5.0 },
    };
    let (_, report) = run_with_ride(&prediction, Some(input), &|_| {}).unwrap();
    let shift = 0.08 / 8.0;
    let lag = report.measured.as_ref().unwrap().lag_s;
    assert!((lag - lead).abs() <= shift + dt, "l1 +5 %: lag {lag}");
    assert!(report.measured_lines()[0].contains("cannot tell from meter lag"));
}

/// The rank is the fraction of the distribution's own samples at or
/// below the measured figure (counted here from judge's samples); a ride
/// at the mean parameters without noise lies inside P5–P95 and inside the
/// band at ≥ 95 % of the window's steps.
#[test]
fn a_ride_at_the_mean_parameters_lies_inside_and_ranks_by_the_samples() {
    let model = model_at(&[]);
    let det = model.deterministic_response().unwrap();
    let result = elevib::stochastic::response(&model, &|_| {}).unwrap();
    let verdict = elevib::stochastic::judge(&model, &det.accel, &result, &|_| {}).unwrap();
    for (settings, lead) in [(&[][..], 1.25), (&["car.k=8400", "car.c=96"][..], 0.5)] {
        let ride = ride_at(settings, lead, 0.0);
        let input = MeasuredInput {
            ride: &ride,
            alignment: Alignment::Fixed(lead),
        };
        let (_, report) = run_with_ride(&model, Some(input), &|_| {}).unwrap();
        let m = report.measured.clone().unwrap();
        let rated = m.rated(model.scenario.ride.weighting);
        let samples = &verdict.distribution_samples;
        let count = |pick: fn(&elevib::stochastic::ride::RideFigures) -> f64, v: f64| {
            samples
                .iter()
                .filter(|s| pick(&s.unwrap_or_default()) <= v)
                .count() as f64
                / samples.len() as f64
        };
        assert_eq!(m.rank.max_pkpk, count(|f| f.max_pkpk, rated.max_pkpk));
        assert_eq!(m.rank.a95_pkpk, count(|f| f.a95_pkpk, rated.a95_pkpk));
        if settings.is_empty() {
            assert!(
                m.inside_p5_p95.max_pkpk && m.inside_p5_p95.a95_pkpk,
                "{m:?}"
            );
            assert!(m.band_fraction >= 0.95, "band fraction {}", m.band_fraction);
            // its figures are the run's own at the mean parameters, to the
            // meter's sampling (512 Hz against the run's 1 kHz)
            let own = report.ride.at_mean_parameters.max_pkpk;
            assert!(
                (rated.max_pkpk - own).abs() < 0.01 * own,
                "{} vs {own}",
                rated.max_pkpk
            );
            assert!(report.measured_lines()[1].contains("inside its P5–P95"));
        }
    }
}

fn write_sample_ride(dir: &Path) {
    for f in ["survey.csv", "ride.csv"] {
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("samples")
                .join(f),
            dir.join(f),
        )
        .unwrap();
    }
}

/// `samples/ride.csv` is what its generator makes from the survey (the
/// sample is elevib's own, and says so).
#[test]
fn the_sample_ride_is_what_its_generator_makes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    let survey = std::fs::read_to_string(root.join("survey.csv")).unwrap();
    let made = elevib::measured::synthetic::sample_ride_csv(&survey).unwrap();
    let shipped = std::fs::read_to_string(root.join("ride.csv")).unwrap();
    assert!(
        made == shipped,
        "samples/ride.csv differs: run `cargo run --release --example synthetic_ride`"
    );
    assert!(shipped.starts_with("# SYNTHETIC"));
}

/// The walkthrough: import-ride → rate → analyse --ride, every output
/// readable, the report's `measured` in §15's fields, the new channels
/// valid by `inspect`, `rate` of a run equal to its own ride block.
#[test]
fn the_measured_ride_walkthrough_works_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sample_ride(d);
    let ok = |args: &[&str]| {
        let o = elevib(args, d);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        stdout(&o)
    };
    ok(&["import", "survey.csv", "-o", "survey.mcap"]);
    let out = ok(&["import-ride", "ride.csv", "-o", "ride.mcap"]);
    assert!(
        out.contains("imported 4737 samples at 512 samples/s"),
        "{out}"
    );
    let out = ok(&["rate", "ride.mcap"]);
    assert!(
        out.contains("(the whole record: z shows no ramp, so constant speed throughout)"),
        "{out}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["rate", "ride.mcap", "--json", "--window", "3,9.25"])).unwrap();
    assert_eq!(json["window"], serde_json::json!([3.0, 9.25]));
    assert_eq!(json["rate_hz"], 512.0);
    for axis in ["x", "y", "z"] {
        for f in [
            "max_pkpk",
            "a95_pkpk",
            "max_pkpk_unweighted",
            "a95_pkpk_unweighted",
        ] {
            assert!(json["axes"][axis][f].as_f64().unwrap() > 0.0, "{axis}.{f}");
        }
    }
    ok(&["rate", "ride.mcap", "--plot", "rate-plots"]);
    assert_eq!(
        files_in(&d.join("rate-plots")),
        ["rate-x.svg", "rate-y.svg", "rate-z.svg"]
    );
    let out = ok(&[
        "analyse",
        "survey.mcap",
        "--ride",
        "ride.mcap",
        "-o",
        "run.mcap",
        "--report",
        "r.json",
        "--plot",
        "plots",
    ]);
    // the README's block is what the program prints, line by line up to any "…"
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let block: Vec<&str> = readme
        .lines()
        .skip_while(|l| *l != "measured ride (ride.mcap):")
        .take_while(|l| !l.starts_with("```"))
        .collect();
    assert!(block.len() >= 5, "README has no measured-ride block");
    for line in block {
        let shown = line.split('…').next().unwrap().trim();
        assert!(
            out.lines().any(|l| l.trim().starts_with(shown)),
            "README shows `{shown}`; printed:\n{out}"
        );
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("r.json")).unwrap()).unwrap();
    let m = &report["measured"];
    for key in [
        "axis",
        "lag_s",
        "correlation",
        "figures",
        "rank",
        "inside_p5_p95",
        "band_fraction",
        "rms_z",
    ] {
        assert!(!m[key].is_null(), "report.measured.{key}");
    }
    assert_eq!(m["axis"], "y");
    assert!(files_in(&d.join("plots")).contains(&"measured-vs-predicted.svg".to_string()));
    let inspect = ok(&["inspect", "run.mcap", "--json"]);
    let inspect: serde_json::Value = serde_json::from_str(&inspect).unwrap();
    let text = inspect.to_string();
    assert!(
        text.contains("/comparison/summary") && text.contains("/measured/acceleration"),
        "{text}"
    );
    for f in ["run.mcap", "ride.mcap"] {
        let o = elevib(&["inspect", f], d);
        assert!(o.status.success(), "{f}: {}", stdout(&o));
    }
    // a run file rated by `rate` gives its own ride block's figures
    ok(&[
        "simulate",
        "-o",
        "plain.mcap",
        "--report",
        "plain.json",
        "--quiet",
    ]);
    let rated: serde_json::Value =
        serde_json::from_str(&ok(&["rate", "plain.mcap", "--json"])).unwrap();
    let own: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("plain.json")).unwrap()).unwrap();
    for f in [
        "max_pkpk",
        "a95_pkpk",
        "max_pkpk_unweighted",
        "a95_pkpk_unweighted",
    ] {
        assert_eq!(
            rated["axes"]["y"][f], own["ride"]["at_mean_parameters"][f],
            "{f}"
        );
    }
}

/// A run file from before measured rides is still rated and analysed with one.
#[test]
fn earlier_run_files_read_with_a_measured_ride() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sample_ride(d);
    let old =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/run-before-viewer-schemas.mcap");
    std::fs::copy(&old, d.join("old.mcap")).unwrap();
    let o = elevib(&["rate", "old.mcap"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(&["import-ride", "ride.csv", "-o", "ride.mcap"], d);
    assert!(o.status.success());
    let o = elevib(
        &[
            "analyse",
            "old.mcap",
            "--ride",
            "ride.mcap",
            "--no-record",
            "--quiet",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("measured ride (ride.mcap)"));
}

/// The channels of a measured ride and of a run held against one are in
/// the shapes the viewer reads, and every message matches its schema.
#[test]
fn measured_channels_are_readable_by_the_viewer_and_valid() {
    use elevib::record::MeasuredSourceMsg;
    use elevib::record::measured::write_ride;
    use elevib::record::reader;
    use std::io::Cursor;
    let model = model_at(&["motion.duration=2"]);
    let ride = ride_at(&["motion.duration=2", "car.k=8000"], 0.75, 4e-3);
    let input = MeasuredInput {
        ride: &ride,
        alignment: Alignment::Search { max_lag: 2.0 },
    };
    let (result, report) = run_with_ride(&model, Some(input), &|_| {}).unwrap();
    let opts = elevib::record::writer::RecordOptions {
        record_every: 1,
        ..Default::default()
    };
    let run =
        elevib::record::writer::write_run(Cursor::new(Vec::new()), &model, &result, &report, &opts)
            .unwrap()
            .into_inner();
    let imported = elevib::measured::import::ImportedRide {
        ride: ride.clone(),
        time_column: "time_s".into(),
        axis_columns: vec![
            (MeterAxis::X, "x".into()),
            (MeterAxis::Y, "y".into()),
            (MeterAxis::Z, "z".into()),
        ],
        units: AccelUnit::MetresPerSecondSquared,
        time_units: TimeUnit::Seconds,
    };
    let source = MeasuredSourceMsg::of(&imported, "m.csv", "00");
    let file = write_ride(Cursor::new(Vec::new()), &ride, &source)
        .unwrap()
        .into_inner();
    for (what, bytes, topics) in [
        (
            "run",
            &run,
            &["/measured/acceleration", "/comparison/summary"][..],
        ),
        (
            "ride",
            &file,
            &["/measured/acceleration", "/measured/source"][..],
        ),
    ] {
        let mut rec = reader::read(bytes).unwrap();
        elevib::record::integrity::check_consistency(&mut rec, true);
        assert!(rec.errors().next().is_none(), "{what}: {:?}", rec.problems);
        for t in topics {
            assert!(rec.topic_messages(t).next().is_some(), "{what}: no {t}");
        }
        for schema in rec.schemas.values() {
            let value: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            let v = crate::viewer_schemas::violations(&value, &schema.name);
            assert!(v.is_empty(), "{what}: {v:#?}");
        }
    }
    // the aligned trace at the run's steps is the record at t + lag
    let m = report.measured.unwrap();
    let rec = reader::read(&run).unwrap();
    let first: serde_json::Value = serde_json::from_slice(
        &rec.topic_messages("/measured/acceleration")
            .nth(100)
            .unwrap()
            .data,
    )
    .unwrap();
    let t = first["t"].as_f64().unwrap();
    let expected = elevib::measured::comparison::interpolate(
        &ride.t,
        ride.axis(MeterAxis::Y).unwrap(),
        t + m.lag_s,
    )
    .unwrap();
    assert_eq!(first["y"].as_f64().unwrap(), expected);
}
