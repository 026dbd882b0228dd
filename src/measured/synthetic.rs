//! Synthetic meter records made from a run's lateral acceleration: what a
//! tri-axial meter on the car floor would have written had the car ridden
//! as the model says — sampled at the meter's rate, started before the
//! run, with the meter's noise on every axis. For samples, tests and
//! users who want to see a comparison work before they have a meter.

use super::comparison::interpolate;
use super::{MeasuredRide, MeterAxis};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A ride meter's sampling, clock and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meter {
    pub rate_hz: f64,
    /// The meter's clock at the run's t = 0 (s): it starts this long before.
    pub lead_s: f64,
    /// How long after the run's end it stops (s).
    pub tail_s: f64,
    /// SD of the meter's noise on every axis (m/s²).
    pub noise: f64,
    pub seed: u64,
}

/// The record: the lateral axis is the run's acceleration (0 where the run
/// has none: before it starts and after it ends); the other horizontal
/// axis and z, when asked for, a car's small vibrations at constant speed
/// (a few mg at 2–12 Hz), every axis with the meter's noise.
pub fn record(
    run_t: &[f64],
    lateral: &[f64],
    lateral_axis: MeterAxis,
    others: bool,
    meter: &Meter,
) -> MeasuredRide {
    let end = run_t[run_t.len() - 1];
    let samples = ((meter.lead_s + end + meter.tail_s) * meter.rate_hz).floor() as usize + 1;
    let t: Vec<f64> = (0..samples).map(|i| i as f64 / meter.rate_hz).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(meter.seed);
    let noise = Normal::new(0.0, meter.noise).expect("a finite SD");
    let mg = crate::config::MILLI_G;
    let two_pi = 2.0 * std::f64::consts::PI;
    let tone = |t: f64, parts: &[(f64, f64, f64)]| -> f64 {
        parts
            .iter()
            .map(|&(amp_mg, f, phase)| amp_mg * mg * (two_pi * f * t + phase).sin())
            .sum()
    };
    let axes: Vec<MeterAxis> = MeterAxis::ALL
        .into_iter()
        .filter(|&a| a == lateral_axis || others)
        .collect();
    let mut values = vec![Vec::with_capacity(samples); axes.len()];
    for &ti in &t {
        let run_time = ti - meter.lead_s;
        for (slot, &axis) in values.iter_mut().zip(&axes) {
            let clean = if axis == lateral_axis {
                interpolate(run_t, lateral, run_time).unwrap_or(0.0)
            } else if axis == MeterAxis::Z {
                tone(ti, &[(3.0, 11.3, 0.4), (1.2, 5.1, 1.9)])
            } else {
                tone(ti, &[(2.0, 2.3, 0.0), (1.0, 7.7, 2.5)])
            };
            slot.push(clean + noise.sample(&mut rng));
        }
    }
    MeasuredRide {
        t,
        axes: axes.into_iter().zip(values).collect(),
    }
}

/// A record as a meter's CSV export (`time_s` to the ns, the axes in m/s²
/// to six decimals, after the `#` lines of `comments`).
pub(crate) fn to_csv(ride: &MeasuredRide, comments: &[&str]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    for c in comments {
        let _ = writeln!(out, "# {c}");
    }
    let names: Vec<&str> = ride.axes.iter().map(|(a, _)| a.name()).collect();
    let _ = writeln!(out, "time_s,{}", names.join(","));
    for (i, t) in ride.t.iter().enumerate() {
        let _ = write!(out, "{t:.9}");
        for (_, v) in &ride.axes {
            let _ = write!(out, ",{:.6}", v[i]);
        }
        out.push('\n');
    }
    out
}

/// The parameter values the sample ride is made at (`car.k`, `car.c`).
pub(crate) const SAMPLE_RIDE_SETTINGS: [&str; 2] = ["car.k=8400", "car.c=96"];
/// The sample ride's meter.
pub(crate) const SAMPLE_METER: Meter = Meter {
    rate_hz: 512.0,
    lead_s: 3.0,
    tail_s: 0.0,
    noise: 4e-3,
    seed: 31,
};

/// `samples/ride.csv` from the text of `samples/survey.csv`: the default
/// car at `SAMPLE_RIDE_SETTINGS` on that rail, recorded by
/// `SAMPLE_METER`.
pub fn sample_ride_csv(survey_csv: &str) -> Result<String, Box<dyn std::error::Error>> {
    let rail = crate::survey::parse(survey_csv, "samples/survey.csv", &Default::default())?;
    let scenario = crate::config::Scenario::default()
        .with_overrides(&SAMPLE_RIDE_SETTINGS)?
        .validate()?;
    let model = crate::model::Model::build(&scenario, Some(&rail))?;
    let response = model.deterministic_response()?;
    let ride = record(
        &model.excitation.t,
        &response.accel,
        MeterAxis::Y,
        true,
        &SAMPLE_METER,
    );
    Ok(to_csv(
        &ride,
        &[
            "SYNTHETIC ride-meter record for elevib's walkthrough (NOT a measurement).",
            "Made by elevib (cargo run --release --example synthetic_ride): the default car with",
            "car.k = 8400 N/m and car.c = 96 N*s/m on the rail of samples/survey.csv at 8 m/s;",
            "y is the model's car-floor lateral acceleration, x and z small vibrations; 512 Hz,",
            "started 3 s before the car reaches the first surveyed height (lag 3 s), 4 mm/s^2",
            "of meter noise on every axis. Accelerations in m/s^2, time in s.",
        ],
    ))
}
