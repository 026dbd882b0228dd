//! The scenario: every input of a run, with the paper's case as defaults.
//!
//! This module owns the scenario file format (JSON, `schemas/scenario.schema.json`),
//! the `path=value` overrides users give on the command line, and the single
//! validation pass after which nothing downstream re-checks its inputs.
//! The dotted paths (`car.m`, `random.l1.cv`, …) are a public interface.

pub mod paths;
mod ride;

pub use ride::{
    MAX_RIDE_SAMPLES, MILLI_G, MIN_RIDE_SAMPLES, RideConfig, RideWeighting, RideWindow,
};

use crate::text::{clip, num, plural, serde_message};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

/// Why a scenario could not be built. Every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file is not JSON.
    #[error("{source_name}: not valid JSON at line {line}, column {column}: {message}")]
    Syntax {
        source_name: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// The JSON is well formed but a field does not fit the scenario.
    #[error("{source_name}: `{path}`: {message}")]
    Shape {
        source_name: String,
        path: String,
        message: String,
    },
    /// A value of the wrong kind at a known path, in the path's own words.
    #[error("{prefix}{path} expects {expects}, got '{got}'")]
    Type {
        /// "FILE: " for a scenario file, "" for --set (the user typed the path).
        prefix: String,
        path: String,
        expects: String,
        got: String,
    },
    /// An override names a key the scenario does not have.
    #[error("unknown key `{path}`{hint}")]
    UnknownKey { path: String, hint: String },
    /// An override is not of the form `path=value`.
    #[error("override `{0}` is not of the form path=value (e.g. --set random.l1.cv=0.005)")]
    OverrideSyntax(String),
    /// A value is outside its physical or numerical range.
    #[error("`{path}` = {value}: {requirement}")]
    Range {
        path: String,
        value: String,
        requirement: String,
    },
}

/// Probability distribution of a random car parameter (docs/model.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Distribution {
    /// `p = p̄ + σ·ξ`, ξ ~ N(0,1), Hermite basis.
    #[default]
    Normal,
    /// `p = p̄ + √3·σ·ξ`, ξ ~ U(−1,1), Legendre basis.
    Uniform,
    /// `p = p̄ − σ + σ·ξ`, ξ ~ Exp(1), Laguerre basis.
    Exponential,
}

impl Distribution {
    /// Largest coefficient of variation for which every draw stays physical
    /// (normal: p ≤ 0 lies more than 4 SD below the mean).
    pub fn max_cv(self) -> f64 {
        match self {
            Distribution::Normal => 0.25,
            Distribution::Uniform => 1.0 / 3f64.sqrt(),
            Distribution::Exponential => 1.0,
        }
    }
}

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

/// One parameter's randomness; `cv = 0` means deterministic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RandomParam {
    pub dist: Distribution,
    /// Coefficient of variation σ/p̄.
    pub cv: f64,
}

impl RandomParam {
    fn normal(cv: f64) -> Self {
        Self {
            dist: Distribution::Normal,
            cv,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomConfig {
    pub m: RandomParam,
    #[serde(rename = "J")]
    pub j: RandomParam,
    pub k: RandomParam,
    pub c: RandomParam,
    pub l1: RandomParam,
    pub l2: RandomParam,
    /// The shoe rubber's elastic modulus (`shoe.E`).
    #[serde(rename = "shoe_E")]
    pub shoe_e: RandomParam,
    /// The shoe spring's stiffness (`shoe.k`).
    pub shoe_k: RandomParam,
}

impl Default for RandomConfig {
    fn default() -> Self {
        Self {
            m: RandomParam::default(),
            j: RandomParam::default(),
            k: RandomParam::default(),
            c: RandomParam::default(),
            l1: RandomParam::normal(0.05),
            l2: RandomParam::normal(0.05),
            shoe_e: RandomParam::default(),
            shoe_k: RandomParam::default(),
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
    pub fn at_most(self, max: usize) -> usize {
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
}

/// Largest number of basis terms accepted (a 2·P-DOF dense system).
pub const MAX_BASIS_TERMS: usize = 5000;
/// Largest polynomial order accepted.
pub const MAX_ORDER: usize = 10;
/// Largest number of time steps accepted.
pub const MAX_STEPS: usize = 20_000_000;

/// How many parameters may be random.
pub const PARAMETERS: usize = 8;

/// The parameters that may be random, in the order used everywhere
/// (random-variable numbering, multi-index positions): the car's six, then
/// the shoe's two, which enter the excitation instead of M, C, K.
pub const PARAMETER_NAMES: [&str; PARAMETERS] =
    ["m", "J", "k", "c", "l1", "l2", "shoe_E", "shoe_k"];

/// Position of the first shoe parameter in `PARAMETER_NAMES`.
pub const FIRST_SHOE_PARAMETER: usize = 6;

impl RandomConfig {
    /// The parameters' randomness in `PARAMETER_NAMES` order.
    pub fn by_index(&self) -> [&RandomParam; PARAMETERS] {
        [
            &self.m,
            &self.j,
            &self.k,
            &self.c,
            &self.l1,
            &self.l2,
            &self.shoe_e,
            &self.shoe_k,
        ]
    }

    /// Whether a shoe parameter is random (the excitation depends on ξ).
    pub fn shoe_is_random(&self) -> bool {
        self.shoe_e.cv > 0.0 || self.shoe_k.cv > 0.0
    }
}

impl CarConfig {
    /// Mean car parameter values (the first six of `PARAMETER_NAMES`).
    pub fn means(&self) -> [f64; 6] {
        [self.m, self.j, self.k, self.c, self.l1, self.l2]
    }
}

impl Scenario {
    /// Mean values of every parameter, in `PARAMETER_NAMES` order.
    pub fn parameter_means(&self) -> [f64; PARAMETERS] {
        let c = self.car.means();
        [
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            c[5],
            self.shoe.modulus,
            self.shoe.k,
        ]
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
    /// Parse a scenario from JSON text; `source_name` is used in messages.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let value: Value = serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
            source_name: source_name.to_string(),
            line: e.line(),
            column: e.column(),
            message: serde_message(&strip_position(&e.to_string())),
        })?;
        Self::from_value(value, source_name)
    }

    /// Build a scenario from a JSON value, naming the path of any misfit:
    /// a value of the wrong kind at a known path in that path's words
    /// ("motion.speed expects a number in m/s (> 0), got 'abc'").
    pub fn from_value(value: Value, source_name: &str) -> Result<Self, ConfigError> {
        let tree = value.clone();
        let scenario: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let message = e.into_inner().to_string();
            let misfit = [
                "invalid type",
                "unknown variant",
                "invalid value",
                "expected",
            ]
            .iter()
            .any(|m| message.contains(m));
            match (paths::find(&path), paths::value_at(&tree, &path)) {
                (Some(spec), Some(got)) if misfit => ConfigError::Type {
                    prefix: if source_name == "--set" {
                        String::new()
                    } else {
                        format!("{source_name}: ")
                    },
                    path,
                    expects: spec.expects(),
                    got: paths::shown(got),
                },
                _ => ConfigError::Shape {
                    source_name: source_name.to_string(),
                    path,
                    message: serde_message(&message),
                },
            }
        })?;
        Ok(scenario.with_travel_resolved())
    }

    /// Apply `path=value` overrides in order. The value is read as JSON when
    /// it parses (numbers, booleans, null) and as a string otherwise, so
    /// `shoe.model=linear` needs no quotes; the target field decides whether
    /// the result fits.
    pub fn with_overrides<S: AsRef<str>>(&self, overrides: &[S]) -> Result<Self, ConfigError> {
        let mut tree = serde_json::to_value(self).expect("a scenario always serializes");
        for raw in overrides {
            let raw = raw.as_ref();
            let (path, text) = raw
                .split_once('=')
                .ok_or_else(|| ConfigError::OverrideSyntax(clip(raw)))?;
            let path = path.trim();
            if path.is_empty() {
                return Err(ConfigError::OverrideSyntax(clip(raw)));
            }
            let slot = lookup_mut(&mut tree, path)?;
            *slot = parse_override_value(slot, text.trim());
        }
        Self::from_value(tree, "--set")
    }

    /// `motion.duration` from `motion.travel` when the travel is given.
    fn with_travel_resolved(mut self) -> Self {
        let m = &mut self.motion;
        if let Some(travel) = m.travel {
            let ramp = match m.profile {
                MotionProfileKind::Constant => 0.0,
                MotionProfileKind::Trapezoid => {
                    crate::model::motion::ramp_time(m.speed, m.acceleration, m.jerk)
                }
            };
            let duration = travel / m.speed + ramp;
            // one the step divides (validation checks the rest)
            let dt = self.solver.dt;
            m.duration = if dt > 0.0 && duration.is_finite() {
                (duration / dt).ceil() * dt
            } else {
                duration
            };
        }
        self
    }

    /// Every leaf path of the scenario, dotted (the `--set` vocabulary).
    pub fn leaf_paths() -> Vec<String> {
        let tree = serde_json::to_value(Scenario::default()).expect("serializes");
        let mut out = Vec::new();
        collect_leaves(&tree, String::new(), &mut out);
        out
    }

    /// Check every value against its physical and numerical range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        // every plain range of the path table; what depends on other paths follows
        self.check_table_ranges()?;

        for (name, param) in PARAMETER_NAMES.iter().zip(self.random.by_index()) {
            let path = format!("random.{name}.cv");
            non_negative(&path, param.cv)?;
            let max = param.dist.max_cv();
            if param.cv >= max {
                return Err(range(
                    &path,
                    param.cv,
                    &format!(
                        "must be below {max:.4} for a {} parameter, or the parameter can become non-positive",
                        value_name(&param.dist)
                    ),
                ));
            }
        }

        let rail = &self.rail;
        positive("rail.pulse.width", rail.pulse.width)?;
        if rail.pulse.width > rail.length {
            return Err(range(
                "rail.pulse.width",
                rail.pulse.width,
                &format!(
                    "must not exceed rail.length = {} (pulses would overlap)",
                    num(rail.length)
                ),
            ));
        }

        let motion = &self.motion;
        if motion.profile == MotionProfileKind::Trapezoid {
            let ramp =
                crate::model::motion::ramp_time(motion.speed, motion.acceleration, motion.jerk);
            if motion.duration < 2.0 * ramp {
                return Err(range(
                    "motion.duration",
                    motion.duration,
                    &format!(
                        "a trapezoid to {} m/s needs at least {:.4} s (two ramps of {:.4} s); \
                         raise motion.duration or motion.acceleration, lower motion.speed, \
                         or give the distance instead (motion.travel in m) and the duration \
                         follows from it",
                        num(motion.speed),
                        2.0 * ramp,
                        ramp
                    ),
                ));
            }
        }

        let solver = &self.solver;
        positive("solver.dt", solver.dt)?;
        if solver.method == SolverMethod::Wilson {
            let min_theta = (1.0 + 3f64.sqrt()) / 2.0;
            if !(solver.theta >= min_theta && solver.theta <= 3.0) {
                return Err(range(
                    "solver.theta",
                    solver.theta,
                    &format!("Wilson-θ is unconditionally stable for θ in [{min_theta:.4}, 3]"),
                ));
            }
        }
        if solver.dt > motion.duration {
            return Err(range(
                "solver.dt",
                solver.dt,
                "must not exceed motion.duration",
            ));
        }
        let steps = (motion.duration / solver.dt).round();
        // a dt that does not divide the run would end it a fraction of a
        // step late (and ask the rail for heights beyond it)
        if (steps * solver.dt - motion.duration).abs() > 1e-9 * motion.duration
            && steps <= MAX_STEPS as f64
        {
            let whole = (motion.duration / solver.dt).floor().max(1.0);
            return Err(range(
                "solver.dt",
                solver.dt,
                &format!(
                    "does not divide motion.duration = {} s into whole steps ({:.2} of them); \
                     use solver.dt = {}{} or motion.duration = {} s ({} steps)",
                    num(motion.duration),
                    motion.duration / solver.dt,
                    num(dividing_dt(motion.duration, solver.dt)),
                    format_args!(
                        " ({} steps)",
                        num((motion.duration / dividing_dt(motion.duration, solver.dt)).round())
                    ),
                    num(whole * solver.dt),
                    num(whole),
                ),
            ));
        }
        if steps > MAX_STEPS as f64 {
            return Err(range(
                "solver.dt",
                solver.dt,
                &format!(
                    "gives {} steps over motion.duration; at most {MAX_STEPS} are accepted",
                    num(steps)
                ),
            ));
        }

        if self.pce.max_order > MAX_ORDER || self.pce.max_order < 1 {
            return Err(range(
                "pce.max_order",
                self.pce.max_order as f64,
                &format!("must be between 1 and {MAX_ORDER}"),
            ));
        }
        if !(self.pce.tolerance > 0.0 && self.pce.tolerance < 1.0) {
            return Err(range(
                "pce.tolerance",
                self.pce.tolerance,
                "must be above 0 and below 1 (a fraction of the peak SD, e.g. 0.01)",
            ));
        }
        let order = self.pce.first_order();
        if order > MAX_ORDER {
            return Err(range(
                "pce.order",
                order as f64,
                &format!("at most {MAX_ORDER}"),
            ));
        }
        if self.random.shoe_is_random() && self.stats.mode == StatsMode::Process {
            return Err(ConfigError::Range {
                path: "stats.mode".into(),
                value: "process".into(),
                requirement: "process mode takes the shoe law as deterministic; with random shoe \
                              parameters (random.shoe_E, random.shoe_k) use stats.mode=realization"
                    .into(),
            });
        }
        crate::stochastic::checks::definite_at(self, order)?;
        let terms = crate::stochastic::basis::basis_size(
            self.random_variable_count(),
            order,
            self.pce.basis,
        );
        if terms > MAX_BASIS_TERMS {
            return Err(range(
                "pce.order",
                order as f64,
                &format!(
                    "gives {terms} basis terms with {} and a {} basis; \
                     at most {MAX_BASIS_TERMS} are accepted (lower pce.order or use pce.basis=total)",
                    plural(
                        self.random_variable_count(),
                        "random variable",
                        "random variables"
                    ),
                    value_name(&self.pce.basis)
                ),
            ));
        }
        if self.pce.method == PceMethod::Collocation {
            let nodes = crate::stochastic::expansion::collocation_nodes(
                self.random_variable_count(),
                order,
            );
            let limit = crate::stochastic::expansion::MAX_COLLOCATION_NODES;
            if nodes > limit {
                return Err(range(
                    "pce.order",
                    order as f64,
                    &format!(
                        "collocation with {} needs {} deterministic runs ({} points per variable); \
                         at most {limit} are accepted: lower pce.order, or use pce.method=galerkin",
                        plural(
                            self.random_variable_count(),
                            "random variable",
                            "random variables"
                        ),
                        num(nodes as f64),
                        order + 1
                    ),
                ));
            }
        }
        if !(1..=8).contains(&self.stats.noise_chaos_degree) {
            return Err(range(
                "stats.noise_chaos_degree",
                self.stats.noise_chaos_degree as f64,
                "must be between 1 and 8",
            ));
        }
        if self.montecarlo.samples > 10_000_000 {
            return Err(range(
                "montecarlo.samples",
                self.montecarlo.samples as f64,
                "at most 10 000 000",
            ));
        }
        self.validate_ride()?;
        crate::footprint::check(self)
    }

    /// How many car parameters are random (CV > 0).
    pub fn random_variable_count(&self) -> usize {
        self.random.by_index().iter().filter(|p| p.cv > 0.0).count()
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

fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

fn lookup_mut<'a>(tree: &'a mut Value, path: &str) -> Result<&'a mut Value, ConfigError> {
    let mut node = tree;
    let mut walked = String::new();
    for key in path.split('.') {
        let Value::Object(map) = node else {
            return Err(ConfigError::UnknownKey {
                path: clip(path),
                hint: format!(" (`{walked}` is a value, not a section)"),
            });
        };
        if !map.contains_key(key) {
            let keys: Vec<&str> = map.keys().map(String::as_str).collect();
            let prefix = if walked.is_empty() {
                String::new()
            } else {
                format!("{walked}.")
            };
            return Err(ConfigError::UnknownKey {
                path: clip(path),
                hint: format!("; known keys here: {prefix}{{{}}}", keys.join(", ")),
            });
        }
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(key);
        node = map.get_mut(key).expect("checked above");
    }
    if node.is_object() {
        return Err(ConfigError::UnknownKey {
            path: clip(path),
            hint: " is a section; set one of its fields".to_string(),
        });
    }
    Ok(node)
}

fn parse_override_value(current: &Value, text: &str) -> Value {
    if current.is_string() && !text.starts_with('"') {
        return Value::String(text.to_string());
    }
    serde_json::from_str(text).unwrap_or_else(|_| Value::String(text.to_string()))
}

fn collect_leaves(node: &Value, prefix: String, out: &mut Vec<String>) {
    match node {
        Value::Object(map) => {
            for (key, child) in map {
                let path = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                collect_leaves(child, path, out);
            }
        }
        _ => out.push(prefix),
    }
}

fn range(path: &str, value: f64, requirement: &str) -> ConfigError {
    ConfigError::Range {
        path: path.to_string(),
        value: num(value),
        requirement: requirement.to_string(),
    }
}

/// The largest "round" step (1, 2, 2.5 or 5 × 10^k) at most `dt` that
/// divides `duration` into whole steps.
fn dividing_dt(duration: f64, dt: f64) -> f64 {
    let mut k = dt.log10().floor() as i32 + 1;
    for _ in 0..12 {
        for m in [5.0, 2.5, 2.0, 1.0] {
            let c = m * 10f64.powi(k);
            let n = (duration / c).round();
            if c <= dt && n >= 1.0 && (n * c - duration).abs() <= 1e-9 * duration {
                return c;
            }
        }
        k -= 1;
    }
    duration / (duration / dt).ceil()
}

fn positive(path: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(range(path, value, "must be a finite number > 0"))
    }
}

fn non_negative(path: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(range(path, value, "must be a finite number ≥ 0"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_object_is_the_papers_case() {
        let s = Scenario::from_json("{}", "test").unwrap();
        assert_eq!(s, Scenario::default());
        assert_eq!(s.car.m, 1000.0);
        assert_eq!(s.random.l1.cv, 0.05);
        assert_eq!(s.steps(), 6250);
        s.validate().unwrap();
    }

    #[test]
    fn every_public_path_of_the_model_contract_exists() {
        let paths = Scenario::leaf_paths();
        for p in [
            "car.m",
            "car.J",
            "car.k",
            "car.c",
            "car.l1",
            "car.l2",
            "car.observation_height",
            "random.l1.dist",
            "random.J.cv",
            "shoe.model",
            "shoe.L",
            "shoe.R",
            "shoe.d",
            "shoe.mu",
            "shoe.E",
            "shoe.k",
            "shoe.linear_fit_max_mm",
            "rail.length",
            "rail.first_joint",
            "rail.pulse.width",
            "rail.pulse.amplitude_mm",
            "rail.pulse.alternate",
            "rail.noise_sd_mm",
            "rail.grid",
            "rail.scale",
            "rail.seed",
            "motion.profile",
            "motion.speed",
            "motion.start",
            "motion.duration",
            "motion.acceleration",
            "motion.jerk",
            "solver.method",
            "solver.theta",
            "solver.dt",
            "pce.order",
            "pce.basis",
            "pce.matrices",
            "stats.mode",
            "montecarlo.samples",
            "montecarlo.seed",
        ] {
            assert!(paths.iter().any(|q| q == p), "missing path {p}");
        }
    }

    #[test]
    fn overrides_are_typed_by_their_field() {
        let s = Scenario::default()
            .with_overrides(&[
                "random.l1.cv=0.005",
                "rail.scale=0.5",
                "shoe.model=linear",
                "motion.jerk=2.5",
                "rail.pulse.alternate=false",
                "montecarlo.samples=100",
            ])
            .unwrap();
        assert_eq!(s.random.l1.cv, 0.005);
        assert_eq!(s.rail.scale, 0.5);
        assert_eq!(s.shoe.model, ShoeModel::Linear);
        assert_eq!(s.motion.jerk, Some(2.5));
        assert!(!s.rail.pulse.alternate);
        assert_eq!(s.montecarlo.samples, 100);
    }

    #[test]
    fn negative_mass_names_the_path_and_range() {
        let s = Scenario::default().with_overrides(&["car.m=-1"]).unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("car.m") && e.contains("> 0"), "{e}");
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Scenario::default()
            .with_overrides(&["car.mass=1"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown key `car.mass`"), "{e}");
        assert!(e.contains("observation_height"), "lists known keys: {e}");
    }

    #[test]
    fn unknown_key_in_a_file_is_named() {
        let e = Scenario::from_json(r#"{"car": {"mass": 1}}"#, "s.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.json") && e.contains("mass"), "{e}");
    }

    #[test]
    fn malformed_json_gives_line_and_column() {
        let e = Scenario::from_json("{\n  \"car\": {\"m\": 1000,,}\n}", "bad.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.json") && e.contains("line 2") && e.contains("column"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_names_path_and_expected_type() {
        let e = Scenario::default()
            .with_overrides(&["car.m=heavy"])
            .unwrap_err()
            .to_string();
        assert_eq!(e, "car.m expects a number in kg (> 0), got 'heavy'");
        let e = Scenario::from_json(r#"{"pce": {"order": "three"}}"#, "f.json")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "f.json: pce.order expects a whole number or auto (0 to 10), got 'three'"
        );
        // a huge value is echoed as a line, not a page
        let long = format!("car.m={}", "9".repeat(40_000) + "x");
        let e = Scenario::default()
            .with_overrides(&[long])
            .unwrap_err()
            .to_string();
        assert!(e.len() < 300 && e.contains("40001 characters"), "{e}");
        // tiny numbers print in exponent form
        let s = Scenario::default()
            .with_overrides(&["rail.length=1e-300"])
            .unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("1e-300") && e.len() < 200, "{e}");
    }

    #[test]
    fn bad_distribution_and_cv_are_named() {
        let e = Scenario::default()
            .with_overrides(&["random.l1.dist=cauchy"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("random.l1.dist") && e.contains("normal"), "{e}");
        let s = Scenario::default()
            .with_overrides(&["random.l2.cv=-0.1"])
            .unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("random.l2.cv"), "{e}");
        let s = Scenario::default()
            .with_overrides(&["random.k.dist=exponential", "random.k.cv=1.0"])
            .unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("random.k.cv") && e.contains("non-positive"),
            "{e}"
        );
    }

    #[test]
    fn basis_size_limit_is_enforced() {
        let s = Scenario::default()
            .with_overrides(&[
                "random.m.cv=0.05",
                "random.J.cv=0.05",
                "random.k.cv=0.05",
                "random.c.cv=0.05",
                "pce.order=10",
            ])
            .unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("pce.order") && e.contains("basis terms"), "{e}");
    }

    #[test]
    fn trapezoid_too_short_names_duration() {
        let s = Scenario::default()
            .with_overrides(&["motion.profile=trapezoid"])
            .unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("motion.duration"), "{e}");
    }
}
