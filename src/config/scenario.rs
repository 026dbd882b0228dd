//! The scenario's types: every input of a run, with the paper's case as
//! defaults, the limits on sizes, and the names of the random parameters.

use super::parameter::{Parameter, ParameterValues};
use super::random::RandomConfig;
pub use super::random::{Distribution, RandomParam};
use super::ride::{RideConfig, RideWindow};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ShoeModel {
    /// Hertz rubber contact in series with the spring (paper Eq. 8).
    #[default]
    Nonlinear,
    /// The least-squares linear fit of Eq. 8 (paper Fig. 7).
    Linear,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MotionProfileKind {
    #[default]
    Constant,
    Trapezoid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverMethod {
    #[default]
    Wilson,
    Newmark,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BasisKind {
    /// Every variable up to `order` (the paper's choice: (order+1)^R terms).
    #[default]
    Tensor,
    /// Total degree at most `order`.
    Total,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MatrixExpansion {
    /// Project the true parameter dependence (K22 is quadratic in l1, l2).
    #[default]
    Exact,
    /// The paper's Eqs. 22–23: first-order Taylor terms only.
    FirstOrder,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StatsMode {
    /// The rail is one realization; statistics over the car parameters.
    #[default]
    Realization,
    /// The rail noise is a random field too: statistics over parameters and noise.
    Process,
}

/// Mean car parameters (paper §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CarConfig {
    /// Car mass (kg).
    pub m: f64,
    /// Moment of inertia about the centroid (kg·m²).
    #[serde(rename = "J")]
    pub j: f64,
    /// Guide-shoe spring stiffness per shoe (N/m).
    pub k: f64,
    /// Guide-shoe damping per shoe (N·s/m).
    pub c: f64,
    /// Height of the upper shoe station above the centroid (m).
    pub l1: f64,
    /// Depth of the lower shoe station below the centroid (m).
    pub l2: f64,
    /// Height of the observation point (car-floor centre) above the centroid (m).
    pub observation_height: f64,
}

impl Default for CarConfig {
    fn default() -> Self {
        Self {
            m: 1000.0,
            j: 1500.0,
            k: 7500.0,
            c: 120.0,
            l1: 1.6,
            l2: 1.4,
            observation_height: -1.2,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShoeConfig {
    pub model: ShoeModel,
    /// Roller width (m).
    #[serde(rename = "L")]
    pub width: f64,
    /// Roller radius (m).
    #[serde(rename = "R")]
    pub radius: f64,
    /// Rubber thickness (m).
    pub d: f64,
    /// Poisson's ratio of the rubber.
    pub mu: f64,
    /// Elastic modulus of the rubber (Pa).
    #[serde(rename = "E")]
    pub modulus: f64,
    /// Stiffness of the shoe spring in series with the rubber (N/m).
    pub k: f64,
    /// Upper end of the linear fit (mm); `null` = the largest |deviation| of the rail.
    pub linear_fit_max_mm: Option<f64>,
}

impl Default for ShoeConfig {
    fn default() -> Self {
        Self {
            model: ShoeModel::Nonlinear,
            width: 0.05,
            radius: 0.1,
            d: 0.04,
            mu: 0.47,
            modulus: 2.5e7,
            k: 1.2e6,
            linear_fit_max_mm: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PulseConfig {
    /// Width of the raised-cosine joint pulse (m).
    pub width: f64,
    /// Peak deviation at a joint (mm).
    pub amplitude_mm: f64,
    /// Alternate the sign from joint to joint (+, −, +, …).
    pub alternate: bool,
}

impl Default for PulseConfig {
    fn default() -> Self {
        Self {
            width: 0.5,
            amplitude_mm: 1.0,
            alternate: true,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RailConfig {
    /// Length of one rail section (m): joints every `length` metres.
    pub length: f64,
    /// Height of the first joint (m).
    pub first_joint: f64,
    pub pulse: PulseConfig,
    /// Standard deviation of the white noise at each grid point (mm).
    pub noise_sd_mm: f64,
    /// Spacing of the sampling grid (m).
    pub grid: f64,
    /// Multiplies pulses and noise together.
    pub scale: f64,
    /// Seed of the rail-noise generator.
    pub seed: u64,
}

impl Default for RailConfig {
    fn default() -> Self {
        Self {
            length: 5.0,
            first_joint: 5.0,
            pulse: PulseConfig::default(),
            noise_sd_mm: 0.05,
            grid: 0.1,
            scale: 1.0,
            seed: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    pub profile: MotionProfileKind,
    /// Cruise speed (m/s).
    pub speed: f64,
    /// Centroid height at t = 0 (m).
    pub start: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// Trapezoid: acceleration and deceleration (m/s²).
    pub acceleration: f64,
    /// Trapezoid: jerk limit (m/s³); `null` = no limit.
    pub jerk: Option<f64>,
    /// Distance the car travels (m); when set, `duration` follows from it
    /// (constant speed: travel/speed; trapezoid: travel/speed + one ramp).
    pub travel: Option<f64>,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            profile: MotionProfileKind::Constant,
            speed: 8.0,
            start: 0.0,
            duration: 6.25,
            acceleration: 1.2,
            jerk: None,
            travel: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverConfig {
    pub method: SolverMethod,
    /// Wilson-θ parameter.
    pub theta: f64,
    /// Time step (s).
    pub dt: f64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            method: SolverMethod::Wilson,
            theta: 1.4,
            dt: 1e-3,
        }
    }
}

/// The expansion's order: fixed, or the lowest whose truncation estimate
/// meets `pce.tolerance` (docs/model.md §10).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PceOrder {
    Fixed(usize),
    Auto,
}

impl Serialize for PceOrder {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            PceOrder::Fixed(p) => s.serialize_u64(*p as u64),
            PceOrder::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for PceOrder {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bad = || serde::de::Error::custom("expected a whole number ≥ 0 or \"auto\"");
        match Value::deserialize(d)? {
            Value::Number(n) => n
                .as_u64()
                .and_then(|p| usize::try_from(p).ok())
                .map(PceOrder::Fixed)
                .ok_or_else(bad),
            // `--set pce.order=4` after `auto` arrives as text
            Value::String(t) if t == "auto" => Ok(PceOrder::Auto),
            Value::String(t) => t.trim().parse().map(PceOrder::Fixed).map_err(|_| bad()),
            _ => Err(bad()),
        }
    }
}

impl PceOrder {
    /// The order a fixed expansion uses, or `max` for `auto` (sizes are
    /// bounded by the largest order that may be tried).
    pub(crate) fn at_most(self, max: usize) -> usize {
        match self {
            PceOrder::Fixed(p) => p,
            PceOrder::Auto => max,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PceMethod {
    /// Galerkin projection to one extended deterministic system.
    #[default]
    Galerkin,
    /// Pseudo-spectral projection of deterministic runs at Gauss nodes.
    Collocation,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PceConfig {
    /// Polynomial order per variable (tensor) or in total (total degree),
    /// or `auto`.
    pub order: PceOrder,
    pub basis: BasisKind,
    pub matrices: MatrixExpansion,
    pub method: PceMethod,
    /// `auto`: the highest order tried.
    pub max_order: usize,
    /// Largest acceptable truncation estimate (relative to the peak SD).
    pub tolerance: f64,
}

impl PceConfig {
    /// The first order a run solves: the fixed one, or where `auto` starts
    /// (2, or `max_order` if lower). Validation checks this order; `auto`
    /// stops below any higher one it cannot solve.
    pub fn first_order(&self) -> usize {
        match self.order {
            PceOrder::Fixed(p) => p,
            PceOrder::Auto => 2.min(self.max_order),
        }
    }
}

impl Default for PceConfig {
    fn default() -> Self {
        Self {
            order: PceOrder::Fixed(3),
            basis: BasisKind::Tensor,
            matrices: MatrixExpansion::Exact,
            method: PceMethod::Galerkin,
            max_order: 8,
            tolerance: 0.01,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatsConfig {
    pub mode: StatsMode,
    /// Process mode: degree of the Hermite chaos of the shoe force in the
    /// rail-noise variables (3 keeps > 99 % of the force variance).
    pub noise_chaos_degree: usize,
}

impl Default for StatsConfig {
    fn default() -> Self {
        Self {
            mode: StatsMode::Realization,
            noise_chaos_degree: 3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonteCarloConfig {
    /// Number of samples; 0 = no Monte Carlo.
    pub samples: usize,
    pub seed: u64,
}

impl Default for MonteCarloConfig {
    fn default() -> Self {
        Self {
            samples: 0,
            seed: 2,
        }
    }
}

/// A complete scenario. `Scenario::default()` is the paper's case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub car: CarConfig,
    pub random: RandomConfig,
    pub shoe: ShoeConfig,
    pub rail: RailConfig,
    pub motion: MotionConfig,
    pub solver: SolverConfig,
    pub pce: PceConfig,
    pub stats: StatsConfig,
    pub montecarlo: MonteCarloConfig,
    pub ride: RideConfig,
    pub measured: super::measured::MeasuredConfig,
    pub calibration: super::measured::CalibrationConfig,
}

/// Largest number of basis terms accepted (a 2·P-DOF dense system).
pub const MAX_BASIS_TERMS: usize = 5000;
/// Largest polynomial order accepted.
pub(crate) const MAX_ORDER: usize = 10;
/// Largest number of time steps accepted.
pub(crate) const MAX_STEPS: usize = 20_000_000;

impl Scenario {
    /// A parameter's mean value: the scenario's own value of it.
    pub(crate) fn mean_of(&self, p: Parameter) -> f64 {
        match p {
            Parameter::Mass => self.car.m,
            Parameter::Inertia => self.car.j,
            Parameter::Stiffness => self.car.k,
            Parameter::Damping => self.car.c,
            Parameter::UpperArm => self.car.l1,
            Parameter::LowerArm => self.car.l2,
            Parameter::ShoeModulus => self.shoe.modulus,
            Parameter::ShoeSpring => self.shoe.k,
        }
    }

    /// Set a parameter's mean value.
    pub(crate) fn set_mean(&mut self, p: Parameter, value: f64) {
        let slot = match p {
            Parameter::Mass => &mut self.car.m,
            Parameter::Inertia => &mut self.car.j,
            Parameter::Stiffness => &mut self.car.k,
            Parameter::Damping => &mut self.car.c,
            Parameter::UpperArm => &mut self.car.l1,
            Parameter::LowerArm => &mut self.car.l2,
            Parameter::ShoeModulus => &mut self.shoe.modulus,
            Parameter::ShoeSpring => &mut self.shoe.k,
        };
        *slot = value;
    }

    /// Mean values of every parameter.
    pub fn parameter_means(&self) -> ParameterValues {
        Parameter::ALL.map(|p| self.mean_of(p))
    }
}

/// The name a scenario file uses for an enum value (`first_order`, `normal`, …):
/// its serde serialization, so outputs never drift from the file format.
pub fn value_name<T: Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(Value::String(s)) => s,
        other => panic!("value_name takes a unit enum, got {other:?}"),
    }
}

impl Scenario {
    /// How many car parameters are random (CV > 0).
    pub(crate) fn random_variable_count(&self) -> usize {
        Parameter::ALL
            .iter()
            .filter(|&&p| self.random.of(p).cv > 0.0)
            .count()
    }

    /// Number of time steps (the response has `steps() + 1` samples).
    pub fn steps(&self) -> usize {
        (self.motion.duration / self.solver.dt).round() as usize
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = serde_json::to_string_pretty(self).map_err(|_| fmt::Error)?;
        f.write_str(&text)
    }
}

/// A scenario that passed [`Scenario::validate`] (`src/validate/mod.rs`): the
/// only kind `Model::build` takes, so nothing downstream re-checks inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Validated(Scenario);

impl Validated {
    /// Only the validation pass vouches for a scenario.
    pub(crate) fn vouched(scenario: Scenario) -> Self {
        Validated(scenario)
    }

    pub fn scenario(&self) -> &Scenario {
        &self.0
    }

    pub fn into_scenario(self) -> Scenario {
        self.0
    }
}

impl std::ops::Deref for Validated {
    type Target = Scenario;
    fn deref(&self) -> &Scenario {
        &self.0
    }
}

impl Scenario {
    /// The ride window `[t0, t1]` (s) this scenario resolves to.
    pub fn ride_window(&self) -> [f64; 2] {
        let m = &self.motion;
        match self.ride.window {
            RideWindow::Span(span) => span,
            RideWindow::Cruise => match m.profile {
                MotionProfileKind::Constant => [0.0, m.duration],
                MotionProfileKind::Trapezoid => {
                    let ramp = crate::kinematics::ramp_time(m.speed, m.acceleration, m.jerk);
                    [ramp, m.duration - ramp]
                }
            },
        }
    }
}
