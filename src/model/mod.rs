//! The physical model: car, guide shoe, rail, motion and the excitation
//! they produce. Knows nothing of file formats or the command line.

pub mod batch;
pub mod car;
pub mod excitation;
pub mod load;
pub mod motion;
pub mod rail;
pub mod shoe;

use crate::config::{Parameter, ParameterValues, Scenario, SolverMethod, StatsMode, Validated};
use crate::integrate::{IntegrateError, Scheme};
use car::CarParameters;
use excitation::{Excitation, Stations, time_grid};
pub use load::GeneralizedLoad;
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
    #[error(
        "the shoes reach heights [{reach_lo:.3}, {reach_hi:.3}] m but the rail profile covers only \
         [{have_lo:.3}, {have_hi:.3}] m (uncovered: {uncovered}); a run that fits: {fit}"
    )]
    Coverage {
        reach_lo: f64,
        reach_hi: f64,
        have_lo: f64,
        have_hi: f64,
        uncovered: String,
        fit: String,
    },
}

/// The error for a profile that does not cover the run, with settings that would fit.
fn coverage_error(scenario: &Scenario, profile: &RailProfile, reach: (f64, f64)) -> ModelError {
    let (a, b) = profile.range();
    let (lo, hi) = reach;
    let mut uncovered = Vec::new();
    if lo < a {
        uncovered.push(format!("[{lo:.3}, {a:.3}) m"));
    }
    if hi > b {
        uncovered.push(format!("({b:.3}, {hi:.3}] m"));
    }
    let (l1, l2) = (scenario.car.l1, scenario.car.l2);
    let start = scenario.motion.start.max(a + l2);
    let travel = b - l1 - start;
    let fit = if travel <= 0.0 {
        format!(
            "none: the profile ({:.3} m) is shorter than the car's shoe span (l1 + l2 = {:.3} m)",
            b - a,
            l1 + l2
        )
    } else {
        match scenario.motion.profile {
            crate::config::MotionProfileKind::Constant => format!(
                "motion.start={start:.3} with motion.duration ≤ {:.4} (at {} m/s)",
                travel / scenario.motion.speed,
                scenario.motion.speed
            ),
            crate::config::MotionProfileKind::Trapezoid => {
                format!("motion.start={start:.3} with at most {travel:.3} m of travel")
            }
        }
    };
    ModelError::Coverage {
        reach_lo: lo,
        reach_hi: hi,
        have_lo: a,
        have_hi: b,
        uncovered: uncovered.join(" and "),
        fit,
    }
}

/// Everything deterministic about a run, resolved from its scenario.
#[derive(Debug, Clone)]
pub struct Model {
    /// The scenario the model was built from, still vouched for.
    pub scenario: Validated,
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
    pub fn build(validated: &Validated, survey: Option<&RailProfile>) -> Result<Self, ModelError> {
        let scenario = validated.scenario();
        let motion = Motion::from_config(&scenario.motion);
        let stations = Stations {
            l1: scenario.car.l1,
            l2: scenario.car.l2,
        };
        let (lo, hi) = stations.reach(&motion, scenario.motion.duration);
        let rail = match survey {
            Some(profile) => {
                if profile.check_covers(lo, hi).is_err() {
                    return Err(coverage_error(scenario, profile, (lo, hi)));
                }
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
            scenario: validated.clone(),
            motion,
            stations,
            rail,
            law,
            car: CarParameters::from_values(&scenario.parameter_means()),
            excitation,
            scheme: scheme_of(scenario),
        })
    }

    /// The run's shoe law at other values of its parameters (one
    /// realization of random shoe parameters); the car's are not read.
    pub(crate) fn law_at(&self, p: &ParameterValues) -> ShoeLaw {
        let mut shoe = self.scenario.shoe.clone();
        shoe.modulus = p[Parameter::ShoeModulus.index()];
        shoe.k = p[Parameter::ShoeSpring.index()];
        ShoeLaw::new(&shoe, self.law.z_fit)
    }

    /// The generalized load of the run's deviations with the shoe law at parameter values `p`.
    pub(crate) fn load_at(&self, p: &ParameterValues) -> GeneralizedLoad {
        self.load_with(&self.law_at(p))
    }

    /// The generalized load of the run's deviations under another shoe law.
    pub(crate) fn load_with(&self, law: &ShoeLaw) -> GeneralizedLoad {
        let e = &self.excitation;
        let mut load = GeneralizedLoad::with_capacity(e.t.len());
        for (du, dl) in e.d_upper_mm.iter().zip(&e.d_lower_mm) {
            load.push(
                self.stations
                    .generalized(law.force(du * 1e-3), law.force(dl * 1e-3)),
            );
        }
        load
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
pub(crate) fn scheme_of(scenario: &Scenario) -> Scheme {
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
///
/// The scheme's step applied as its exact linear map on the stacked state,
/// `z ← T z + L0 r_n + L1 r_{n+1}` (6×6 and 6×2, on the stack, separate
/// multiplies and adds): the same scheme as `for_each_step`, with no solve
/// and no allocation per step. Monte Carlo steps its cars in lanes through
/// the map's acceleration rows and the kinematic update instead
/// ([`batch`]); this full form is what that is held to.
pub fn observation_accel(
    car: &CarParameters,
    load: &GeneralizedLoad,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Vec<f64>, ModelError> {
    let GeneralizedLoad { force_x, moment } = load;
    let mut it = car.integrator(dt, scheme)?;
    let (t, l0, l1) = it.transition();
    let t: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| t[(i, j)]));
    // Both load matrices act on (fx, mθ) pairs: fold them into one 6×4 map.
    let l: [[f64; 4]; 6] =
        std::array::from_fn(|i| [l0[(i, 0)], l0[(i, 1)], l1[(i, 0)], l1[(i, 1)]]);
    let n = force_x.len();
    let mut accel = Vec::with_capacity(n);
    // at rest, acceleration M⁻¹ r_0 (M is diagonal)
    let mut z = [0.0, 0.0, 0.0, 0.0, force_x[0] / car.m, moment[0] / car.j];
    accel.push(z[4] - h_obs * z[5]);
    for k in 1..n {
        let r = [force_x[k - 1], moment[k - 1], force_x[k], moment[k]];
        let mut next = [0.0; 6];
        for (i, out) in next.iter_mut().enumerate() {
            let row = &t[i];
            let lr = &l[i];
            *out = row[0] * z[0]
                + row[1] * z[1]
                + row[2] * z[2]
                + row[3] * z[3]
                + row[4] * z[4]
                + row[5] * z[5]
                + lr[0] * r[0]
                + lr[1] * r[1]
                + lr[2] * r[2]
                + lr[3] * r[3];
        }
        z = next;
        accel.push(z[4] - h_obs * z[5]);
    }
    Ok(accel)
}

#[cfg(test)]
#[test]
fn the_transition_form_equals_the_stepped_scheme() {
    let s = Scenario::default();
    let m = Model::build(&s.validate().unwrap(), None).unwrap();
    let fast = observation_accel(&m.car, &m.excitation.load, -1.2, m.scheme, 1e-3).unwrap();
    let slow = m.deterministic_response().unwrap().accel;
    let peak = slow.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let worst = fast
        .iter()
        .zip(&slow)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    // same linear map, different rounding order: agreement to ~1e-12 of the peak
    assert!(worst < 1e-10 * peak, "{worst}");
}

/// Integrate one car under an excitation.
pub(crate) fn response_of(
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
    for_each_step(car, &excitation.load, scheme, dt, |s| {
        out.x.push(s.u[0]);
        out.theta.push(s.u[1]);
        out.accel.push(s.a[0] - h_obs * s.a[1]);
    })?;
    Ok(out)
}

/// Integrate one car under a generalized load and hand every state
/// (t_0 … t_N) to `visit`.
pub(crate) fn for_each_step(
    car: &CarParameters,
    load: &GeneralizedLoad,
    scheme: Scheme,
    dt: f64,
    mut visit: impl FnMut(&crate::integrate::State<nalgebra::U2>),
) -> Result<(), ModelError> {
    let mut it = car.integrator(dt, scheme)?;
    let at = |n: usize| Vector2::from(load.at(n));
    let mut r_now = at(0);
    let mut state = it.rest(&r_now);
    visit(&state);
    for n in 1..load.steps() {
        let r_next = at(n);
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
        let mut car = CarParameters::from_values(&Scenario::default().parameter_means());
        car.c = 0.0;
        let expect = car.natural_frequencies_hz();
        let dt = 2e-3;
        let n = 100_000; // 200 s: resolution 0.005 Hz, refined by a fine scan
        let mut it = car.integrator(dt, Scheme::Wilson { theta: 1.4 }).unwrap();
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
    fn a_short_survey_names_the_uncovered_heights_and_a_fitting_run() {
        let s = Scenario::default();
        let survey = RailProfile::survey(vec![0.0, 30.0], vec![0.0, 0.0]).unwrap();
        let e = Model::build(&s.validate().unwrap(), Some(&survey))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[-1.400, 0.000) m") && e.contains("(30.000, 51.600] m"),
            "{e}"
        );
        // start at 1.4 m (lower shoe at 0) and stop before the upper shoe passes 30 m
        assert!(
            e.contains("motion.start=1.400") && e.contains("motion.duration ≤ 3.3750"),
            "{e}"
        );
        let fit = s
            .with_overrides(&["motion.start=1.4", "motion.duration=3.375"])
            .unwrap();
        Model::build(&fit.validate().unwrap(), Some(&survey)).unwrap();
    }

    #[test]
    fn a_longer_survey_is_cropped_to_the_travel() {
        let s = Scenario::default();
        let y: Vec<f64> = (0..=1000).map(|i| -10.0 + 0.1 * i as f64).collect();
        let d: Vec<f64> = y.iter().map(|v| (v * 0.7).sin()).collect();
        let m = Model::build(
            &s.validate().unwrap(),
            Some(&RailProfile::survey(y, d).unwrap()),
        )
        .unwrap();
        let (a, b) = m.rail.range();
        assert!(
            (-1.7..=-1.4).contains(&a) && (51.6..51.9).contains(&b),
            "{a} {b}"
        );
    }

    #[test]
    fn default_model_resolves() {
        let s = Scenario::default();
        let m = Model::build(&s.validate().unwrap(), None).unwrap();
        assert_eq!(m.excitation.t.len(), 6251);
        // z_fit defaults to the largest |deviation| of the rail in use
        assert!((m.law.z_fit * 1e3 - m.rail.max_abs_mm()).abs() < 1e-15);
        let r = m.deterministic_response().unwrap();
        let peak = r.accel.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(peak > 0.01 && peak < 1.0, "peak {peak}");
    }
}
