//! The single validation pass over a scenario, and everything it checks
//! with: every value against its physical and numerical range (the plain
//! ones from the path table of `config::paths`, applied in `table`; the
//! rest here with the paths they depend on), the expansion's admissibility
//! (`expansion`) and size (`sizes`), and the run's memory footprint
//! ([`footprint`]). Its result, [`Validated`], is the only scenario the
//! model builds from.

pub(crate) mod expansion;
pub mod footprint;
pub(crate) mod sizes;
mod table;

use crate::config::{
    ConfigError, MAX_BASIS_TERMS, MAX_ORDER, MAX_RIDE_SAMPLES, MAX_STEPS, MIN_RIDE_SAMPLES,
    MotionProfileKind, Parameter, PceMethod, RideWindow, Scenario, SolverMethod, StatsMode,
    Validated, value_name,
};
use crate::text::{num, plural};

impl Scenario {
    /// Check every value against its physical and numerical range, section
    /// by section in the order a user meets them; the first failure is the
    /// one reported.
    pub fn validate(&self) -> Result<Validated, ConfigError> {
        // every plain range of the path table; what depends on other paths follows
        table::check_ranges(self)?;
        self.validate_random()?;
        self.validate_rail()?;
        self.validate_motion()?;
        self.validate_solver()?;
        self.validate_pce()?;
        self.validate_expansion_size()?;
        self.validate_sampling()?;
        self.validate_ride()?;
        self.validate_measured()?;
        footprint::check(self)?;
        Ok(Validated::vouched(self.clone()))
    }

    /// Each CV below the largest its distribution keeps positive.
    fn validate_random(&self) -> Result<(), ConfigError> {
        for (name, param) in Parameter::ALL.map(|p| (p.name(), self.random.of(p))) {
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
        Ok(())
    }

    /// The joint pulse fits in one rail length.
    fn validate_rail(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// A trapezoid run long enough for its two ramps.
    fn validate_motion(&self) -> Result<(), ConfigError> {
        let motion = &self.motion;
        if motion.profile == MotionProfileKind::Trapezoid {
            let ramp = crate::kinematics::ramp_time(motion.speed, motion.acceleration, motion.jerk);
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
        Ok(())
    }

    /// A stable scheme and a step that divides the run into few enough whole steps.
    fn validate_solver(&self) -> Result<(), ConfigError> {
        let motion = &self.motion;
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
        Ok(())
    }

    /// The expansion's orders and tolerance, and a shoe law process mode can take.
    fn validate_pce(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// A definite operator and a basis (or collocation grid) small enough to solve.
    fn validate_expansion_size(&self) -> Result<(), ConfigError> {
        let order = self.pce.first_order();
        expansion::definite_at(self, order)?;
        let terms = sizes::basis_size(self.random_variable_count(), order, self.pce.basis);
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
            let nodes = sizes::collocation_nodes(self.random_variable_count(), order);
            let limit = sizes::MAX_COLLOCATION_NODES;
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
        Ok(())
    }

    /// The excitation chaos degree and the Monte Carlo sample count.
    fn validate_sampling(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The alignment's search window.
    fn validate_measured(&self) -> Result<(), ConfigError> {
        let lag = self.measured.max_lag;
        if !(lag > 0.0 && lag <= 600.0) {
            return Err(range(
                "measured.max_lag",
                lag,
                "must be above 0 and at most 600 (s, e.g. 5)",
            ));
        }
        Ok(())
    }

    fn validate_ride(&self) -> Result<(), ConfigError> {
        let ride = &self.ride;
        if !(ride.limit_mg.is_finite() && ride.limit_mg > 0.0) {
            return Err(range(
                "ride.limit_mg",
                ride.limit_mg,
                "must be a finite number > 0 (mg peak-to-peak, e.g. 15)",
            ));
        }
        if let crate::config::RideSamples::Fixed(n) = ride.samples
            && !(MIN_RIDE_SAMPLES..=MAX_RIDE_SAMPLES).contains(&n)
        {
            return Err(range(
                "ride.samples",
                n as f64,
                &format!(
                    "must be auto or between {MIN_RIDE_SAMPLES} and {MAX_RIDE_SAMPLES} \
                     (P5 and P95 need at least five samples beyond them)"
                ),
            ));
        }
        let batch = crate::config::RIDE_BATCH;
        if !(batch..=MAX_RIDE_SAMPLES).contains(&ride.max_samples) {
            return Err(range(
                "ride.max_samples",
                ride.max_samples as f64,
                &format!("must be between {batch} (one batch) and {MAX_RIDE_SAMPLES}"),
            ));
        }
        if !(ride.tolerance_pp > 0.0 && ride.tolerance_pp <= 50.0) {
            return Err(range(
                "ride.tolerance_pp",
                ride.tolerance_pp,
                "must be above 0 and at most 50 (percentage points, e.g. 1)",
            ));
        }
        if !(ride.tolerance > 0.0 && ride.tolerance < 1.0) {
            return Err(range(
                "ride.tolerance",
                ride.tolerance,
                "must be above 0 and below 1 (a fraction of the P50, e.g. 0.01)",
            ));
        }
        let duration = self.motion.duration;
        let [t0, t1] = self.ride_window();
        let shown = || format!("[{}, {}]", num(t0), num(t1));
        let fail = |requirement: String| ConfigError::Range {
            path: "ride.window".into(),
            value: shown(),
            requirement,
        };
        if !(t0.is_finite() && t1.is_finite()) {
            return Err(fail("both ends must be finite times in s".into()));
        }
        if self.ride.window == RideWindow::Cruise && t1 - t0 < 2.0 * self.solver.dt {
            return Err(fail(
                "the trapezoid has no cruise phase to judge; give ride.window=[t0, t1] in s".into(),
            ));
        }
        if t0 < 0.0 || t1 > duration * (1.0 + 1e-12) {
            return Err(fail(format!(
                "must lie inside the run, [0, {}] s (motion.duration)",
                num(duration)
            )));
        }
        if t1 - t0 < 2.0 * self.solver.dt {
            return Err(fail(format!(
                "must span t0 < t1 with at least two time steps ({} s each)",
                num(self.solver.dt)
            )));
        }
        Ok(())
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
        assert_eq!(s.random.of(Parameter::UpperArm).cv, 0.05);
        assert_eq!(s.steps(), 6250);
        s.validate().unwrap();
    }

    #[test]
    fn negative_mass_names_the_path_and_range() {
        let s = Scenario::default().with_overrides(&["car.m=-1"]).unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("car.m") && e.contains("> 0"), "{e}");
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
