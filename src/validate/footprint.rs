//! What a scenario will cost before it runs — rail points, time steps,
//! basis terms, process-mode features, memory — and the limits validation
//! holds it to, so that no value a user can type makes elevib allocate
//! without bound or index past its arrays (docs/model.md §11).

use crate::config::{ConfigError, MotionProfileKind, Scenario, StatsMode};
use crate::text::num;

/// Most rail samples a generated profile may have (48 bytes each in the run).
pub(crate) const MAX_RAIL_POINTS: f64 = 1e7;
/// Largest |height| a shoe may reach (m): grid indices stay exact integers.
pub(crate) const MAX_HEIGHT_M: f64 = 1e6;
/// Most memory a run may plan to use (bytes).
pub(crate) const MAX_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Sizes a scenario implies (as f64: a careless value may exceed any integer).
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Lowest and highest height a shoe reaches (m), an upper bound.
    pub reach: (f64, f64),
    pub rail_points: f64,
    pub steps: f64,
    pub basis_terms: usize,
    /// Estimated peak memory (bytes).
    pub bytes: f64,
}

impl Footprint {
    pub fn of(s: &Scenario) -> Self {
        // A trapezoid never travels further than its cruise speed would.
        let travel = s.motion.speed * s.motion.duration;
        let reach = (
            s.motion.start - s.car.l2,
            s.motion.start + travel + s.car.l1,
        );
        let rail_points = (reach.1 - reach.0) / s.rail.grid + 4.0;
        let steps = s.motion.duration / s.solver.dt;
        let basis_terms = super::sizes::basis_size(
            s.random_variable_count(),
            s.pce.order.at_most(s.pce.max_order),
            s.pce.basis,
        );
        let kept = basis_terms.min(crate::stochastic::recorded::MAX_RECORDED_TERMS) as f64;
        // Per step: three coefficient histories, the excitation and result
        // vectors, the run file's JSON (≈ 25 bytes a number) and the Monte
        // Carlo accumulators of the chunks merged together.
        let mut per_step = 3.0 * (kept + 3.0) * 8.0 + 208.0 + (3.0 * kept + 20.0) * 25.0;
        if s.montecarlo.samples > 0 {
            per_step += (crate::stochastic::montecarlo::CHUNKS_IN_FLIGHT as f64) * 16.0;
        }
        if s.stats.mode == StatsMode::Process {
            let d = s.stats.noise_chaos_degree as f64;
            // features active at a step: two stations, each with Σ_{r ≤ d} (r + 1) terms
            per_step += 2.0 * d * (d + 3.0) / 2.0 * 24.0 + 48.0;
            // the ride band keeps its first samples' traces (f32)
            per_step += (s
                .ride
                .samples
                .at_most(s.ride.max_samples)
                .min(crate::stochastic::ride::BAND_SAMPLES) as f64)
                * 4.0;
        }
        // the acceleration's coefficients of every term the surrogate may
        // sample (when they are more than the kept ones), then the
        // surrogate: its terms' traces three times (all steps, raw and
        // weighted in the window), a filtered copy, P5/P95, and the Sobol
        // sums and indices
        let every = basis_terms as f64 * steps * 8.0
            <= crate::stochastic::recorded::SAMPLED_BUDGET_BYTES as f64;
        let sampled = if every { basis_terms as f64 } else { kept };
        if sampled > kept {
            per_step += sampled * 8.0;
        }
        let variables = s.random_variable_count() as f64;
        per_step +=
            3.0 * sampled * 8.0 + 4.0 * 8.0 + 3.0 * 2.0 * variables * 8.0 + 2.0 * variables * 25.0;
        let bytes = steps * per_step + rail_points * 48.0;
        Footprint {
            reach,
            rail_points,
            steps,
            basis_terms,
            bytes,
        }
    }
}

fn too_big(path: &str, value: f64, requirement: String) -> ConfigError {
    ConfigError::Range {
        path: path.to_string(),
        value: num(value),
        requirement,
    }
}

/// The path most responsible for a long rail: a fine grid, a long travel or
/// a tall car.
fn rail_driver(s: &Scenario) -> (&'static str, f64) {
    let travel = s.motion.speed * s.motion.duration;
    if s.rail.grid < 1e-4 {
        ("rail.grid", s.rail.grid)
    } else if s.car.l1.max(s.car.l2) > travel {
        if s.car.l1 >= s.car.l2 {
            ("car.l1", s.car.l1)
        } else {
            ("car.l2", s.car.l2)
        }
    } else if s.motion.speed > 100.0 || s.motion.profile == MotionProfileKind::Trapezoid {
        ("motion.speed", s.motion.speed)
    } else {
        ("motion.duration", s.motion.duration)
    }
}

/// `value ≤ limit`, false for NaN (an overflowed size is never within).
fn within(value: f64, limit: f64) -> bool {
    value <= limit
}

/// Refuse a scenario whose sizes exceed the limits, naming the path that
/// drives the size and the limit.
pub fn check(s: &Scenario) -> Result<(), ConfigError> {
    let f = Footprint::of(s);
    let height = f.reach.0.abs().max(f.reach.1.abs());
    if !within(height, MAX_HEIGHT_M) {
        let (path, value) = if s.motion.start.abs() > MAX_HEIGHT_M / 2.0 {
            ("motion.start", s.motion.start)
        } else {
            rail_driver(s)
        };
        return Err(too_big(
            path,
            value,
            format!(
                "the shoes would reach height {} m; heights beyond ±{} m are not accepted",
                num(height),
                num(MAX_HEIGHT_M)
            ),
        ));
    }
    if !within(f.rail_points, MAX_RAIL_POINTS) {
        let (path, value) = rail_driver(s);
        return Err(too_big(
            path,
            value,
            format!(
                "the shoes travel over {} m, {} rail points at rail.grid = {} m; at most {} are \
                 accepted (raise rail.grid, or shorten the run)",
                num(f.reach.1 - f.reach.0),
                num(f.rail_points.round()),
                num(s.rail.grid),
                num(MAX_RAIL_POINTS)
            ),
        ));
    }
    if !within(f.bytes, MAX_BYTES) {
        return Err(too_big(
            "motion.duration",
            s.motion.duration,
            format!(
                "{} steps of solver.dt = {} s would need about {} GiB; at most {} GiB are \
                 accepted (shorten motion.duration, raise solver.dt{})",
                num(f.steps.round()),
                num(s.solver.dt),
                num((f.bytes / (1u64 << 30) as f64 * 10.0).round() / 10.0),
                num(MAX_BYTES / (1u64 << 30) as f64),
                match s.stats.mode {
                    StatsMode::Process =>
                        ", or lower stats.noise_chaos_degree or ride.samples; the ride band keeps up to 1000 sample traces",
                    StatsMode::Realization => "",
                }
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(overrides: &[&str]) -> String {
        let s = Scenario::default().with_overrides(overrides).unwrap();
        s.validate().unwrap_err().to_string()
    }

    #[test]
    fn the_default_is_small() {
        let f = Footprint::of(&Scenario::default());
        assert!(f.bytes < 50e6, "{f:?}");
        assert!((f.rail_points - (50.0 + 3.0) / 0.1 - 4.0).abs() < 1e-9);
    }

    #[test]
    fn every_unbounded_size_is_refused_naming_its_path() {
        for (set, path) in [
            (&["motion.speed=1e300"][..], "motion.speed"),
            (&["car.l2=1e100"][..], "car.l2"),
            (&["car.l1=1e9"][..], "car.l1"),
            (&["motion.start=1e20"][..], "motion.start"),
            (&["rail.grid=1e-300"][..], "rail.grid"),
            (&["rail.grid=1e-12"][..], "rail.grid"),
            (
                &["stats.mode=process", "motion.duration=10000"][..],
                "motion.duration",
            ),
        ] {
            let e = refused(set);
            assert!(e.starts_with(&format!("`{path}`")), "{set:?}: {e}");
            assert!(e.contains("at most") || e.contains("beyond"), "{e}");
            assert!(e.len() < 400, "short: {e}");
        }
    }
}
