//! The physical model: car, guide shoe, rail, motion and the excitation
//! they produce. Knows nothing of file formats or the command line.

pub mod car;
pub mod excitation;
pub mod motion;
pub mod rail;
pub mod shoe;

use crate::config::{Scenario, SolverMethod, StatsMode};
use crate::integrate::{IntegrateError, Integrator, Scheme};
use car::CarParameters;
use excitation::{Excitation, Stations, time_grid};
use motion::Motion;
use nalgebra::Vector2;
use rail::{RailError, RailProfile};
use shoe::ShoeLaw;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Rail(#[from] RailError),
    #[error(transparent)]
    Integrate(#[from] IntegrateError),
}

/// Everything deterministic about a run, resolved from its scenario.
#[derive(Debug, Clone)]
pub struct Model {
    pub scenario: Scenario,
    pub motion: Motion,
    pub stations: Stations,
    /// The profile samples the run uses (process mode: the deterministic part).
    pub rail: RailProfile,
    pub law: ShoeLaw,
    /// The car at its mean parameters.
    pub car: CarParameters,
    pub excitation: Excitation,
    pub scheme: Scheme,
}

impl Model {
    /// Resolve a validated scenario. `survey` replaces the generated rail.
    pub fn build(scenario: &Scenario, survey: Option<&RailProfile>) -> Result<Self, ModelError> {
        let motion = Motion::from_config(&scenario.motion);
        let stations = Stations {
            l1: scenario.car.l1,
            l2: scenario.car.l2,
        };
        let (lo, hi) = stations.reach(&motion, scenario.motion.duration);
        let rail = match survey {
            Some(profile) => {
                profile.check_covers(lo, hi)?;
                profile.cropped(lo, hi)
            }
            None => {
                let full = RailProfile::generate(&scenario.rail, lo, hi, 0);
                match scenario.stats.mode {
                    StatsMode::Realization => full,
                    StatsMode::Process => RailProfile {
                        deviation_mm: full.pulse_mm.clone().expect("generated"),
                        noise_mm: None,
                        ..full
                    },
                }
            }
        };
        let z_fit_mm = scenario.shoe.linear_fit_max_mm.unwrap_or_else(|| {
            // A flat rail has no deviation to fit over; fall back to 1 mm.
            let m = rail.max_abs_mm();
            if m > 0.0 { m } else { 1.0 }
        });
        let law = ShoeLaw::new(&scenario.shoe, z_fit_mm * 1e-3);
        let t = time_grid(scenario.steps(), scenario.solver.dt);
        let excitation = Excitation::build(&t, &motion, stations, &rail, &law)?;
        Ok(Self {
            scenario: scenario.clone(),
            motion,
            stations,
            rail,
            law,
            car: CarParameters::from_array(scenario.car.means()),
            excitation,
            scheme: scheme_of(scenario),
        })
    }

    /// Height of the observation point above the centroid (m).
    pub fn observation_height(&self) -> f64 {
        self.scenario.car.observation_height
    }

    /// The response at the mean parameters.
    pub fn deterministic_response(&self) -> Result<Response, ModelError> {
        response_of(
            &self.car,
            &self.excitation,
            self.observation_height(),
            self.scheme,
            self.scenario.solver.dt,
        )
    }
}

/// The scheme a scenario asks for.
pub fn scheme_of(scenario: &Scenario) -> Scheme {
    match scenario.solver.method {
        SolverMethod::Wilson => Scheme::Wilson {
            theta: scenario.solver.theta,
        },
        SolverMethod::Newmark => Scheme::NEWMARK_AVERAGE,
    }
}

/// Time histories of one 2-DOF car.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    pub x: Vec<f64>,
    pub theta: Vec<f64>,
    /// Lateral acceleration of the observation point, ẍ − h·θ̈ (m/s²).
    pub accel: Vec<f64>,
}

/// Acceleration of the observation point of one car under a generalized load.
pub fn observation_accel(
    car: &CarParameters,
    force_x: &[f64],
    moment: &[f64],
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Vec<f64>, ModelError> {
    let mut accel = Vec::with_capacity(force_x.len());
    for_each_step(car, force_x, moment, scheme, dt, |s| {
        accel.push(s.a[0] - h_obs * s.a[1])
    })?;
    Ok(accel)
}

/// Integrate one car under an excitation.
pub fn response_of(
    car: &CarParameters,
    excitation: &Excitation,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Response, ModelError> {
    let n = excitation.t.len();
    let mut out = Response {
        x: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        accel: Vec::with_capacity(n),
    };
    for_each_step(
        car,
        &excitation.force_x,
        &excitation.moment,
        scheme,
        dt,
        |s| {
            out.x.push(s.u[0]);
            out.theta.push(s.u[1]);
            out.accel.push(s.a[0] - h_obs * s.a[1]);
        },
    )?;
    Ok(out)
}

/// Integrate one car under the generalized load `(force_x[n], moment[n])`
/// and hand every state (t_0 … t_N) to `visit`.
pub fn for_each_step(
    car: &CarParameters,
    force_x: &[f64],
    moment: &[f64],
    scheme: Scheme,
    dt: f64,
    mut visit: impl FnMut(&crate::integrate::State<nalgebra::U2>),
) -> Result<(), ModelError> {
    let mut it = Integrator::new(car.mass(), car.damping(), car.stiffness(), dt, scheme)?;
    let load = |n: usize| Vector2::new(force_x[n], moment[n]);
    let mut r_now = load(0);
    let mut state = it.rest(&r_now);
    visit(&state);
    for n in 1..force_x.len() {
        let r_next = load(n);
        it.step(&mut state, &r_now, &r_next);
        visit(&state);
        r_now = r_next;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_vibration_spectrum_peaks_at_the_eigenfrequencies() {
        // Undamped car released from an offset: the DFT of x(t) peaks at the
        // eigenfrequencies of M⁻¹K.
        let mut car = CarParameters::from_array(crate::config::CarConfig::default().means());
        car.c = 0.0;
        let expect = car.natural_frequencies_hz();
        let dt = 2e-3;
        let n = 100_000; // 200 s: resolution 0.005 Hz, refined by a fine scan
        let mut it = Integrator::new(
            car.mass(),
            car.damping(),
            car.stiffness(),
            dt,
            Scheme::Wilson { theta: 1.4 },
        )
        .unwrap();
        let zero = Vector2::zeros();
        let mut s = it.initial_state(Vector2::new(0.01, 0.004), zero, &zero);
        let mut x = Vec::with_capacity(n);
        for _ in 0..n {
            it.step(&mut s, &zero, &zero);
            x.push(s.u[0]);
        }
        let power = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f * dt;
            let (mut re, mut im) = (0.0, 0.0);
            for (i, xi) in x.iter().enumerate() {
                let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos();
                re += hann * xi * (w * i as f64).cos();
                im += hann * xi * (w * i as f64).sin();
            }
            re * re + im * im
        };
        let freqs: Vec<f64> = (0..=2000).map(|i| 0.6 + i as f64 * 0.0005).collect();
        let p: Vec<f64> = freqs.iter().map(|&f| power(f)).collect();
        let mut peaks: Vec<(f64, f64)> = (1..p.len() - 1)
            .filter(|&i| p[i] > p[i - 1] && p[i] > p[i + 1])
            .map(|i| (p[i], freqs[i]))
            .collect();
        peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut top: Vec<f64> = peaks.iter().take(2).map(|p| p.1).collect();
        top.sort_by(f64::total_cmp);
        for (got, want) in top.iter().zip(expect) {
            // grid 0.0005 Hz; Wilson's period elongation at dt/T = 0.002 is ~2e-6
            assert!((got - want).abs() < 1e-3, "peaks {top:?} vs {expect:?}");
        }
    }

    #[test]
    fn default_model_resolves() {
        let s = Scenario::default();
        let m = Model::build(&s, None).unwrap();
        assert_eq!(m.excitation.t.len(), 6251);
        // z_fit defaults to the largest |deviation| of the rail in use
        assert!((m.law.z_fit * 1e3 - m.rail.max_abs_mm()).abs() < 1e-15);
        let r = m.deterministic_response().unwrap();
        let peak = r.accel.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(peak > 0.01 && peak < 1.0, "peak {peak}");
    }
}
