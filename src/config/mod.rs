//! The scenario: every input of a run, with the paper's case as defaults.
//!
//! This module owns the scenario file format (JSON, `schemas/scenario.schema.json`),
//! and the `path=value` overrides users give on the command line. Its single
//! validation pass lives in `crate::validate` (it asks the model and the
//! expansion what they can take); its result is [`Validated`].
//! The dotted paths (`car.m`, `random.l1.cv`, …) are a public interface.

mod error;
mod measured;
pub mod parameter;
pub mod paths;
mod random;
mod ride;
mod scenario;

pub use error::ConfigError;
pub use measured::{CalibrationConfig, MeasuredAxis, MeasuredConfig};
pub use parameter::{Enters, PARAMETER_NAMES, PARAMETERS, Parameter, ParameterValues};
pub use random::RandomConfig;
pub use ride::{
    MAX_RIDE_SAMPLES, MILLI_G, MIN_RIDE_SAMPLES, RIDE_BATCH, RideConfig, RideSamples,
    RideWeighting, RideWindow,
};
pub use scenario::*;

use crate::text::{clip, clip_quoted};
use serde_json::Value;

impl Scenario {
    /// Parse a scenario from JSON text; `source_name` is used in messages.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let value: Value = serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
            source_name: source_name.to_string(),
            line: e.line(),
            column: e.column(),
            message: clip_quoted(&strip_position(&e.to_string())),
        })?;
        Self::from_value(value, source_name)
    }

    /// Build a scenario from a JSON value, naming the path of any misfit:
    /// a key the scenario does not have or a section that is not an
    /// object, against the scenario's own shape; a value of the wrong kind
    /// in its path's words ("motion.speed expects a number in m/s (> 0),
    /// got 'abc'"), at the nearest path of the table (an element of
    /// `ride.window` in the words of `ride.window`).
    pub fn from_value(value: Value, source_name: &str) -> Result<Self, ConfigError> {
        let prefix = if source_name == "--set" {
            String::new()
        } else {
            format!("{source_name}: ")
        };
        let shape =
            serde_json::to_value(Scenario::default()).expect("a scenario always serializes");
        check_shape(&value, &shape, "", &prefix)?;
        let tree = value.clone();
        let scenario: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            match table_path_of(&path) {
                Some((spec, at)) => ConfigError::Type {
                    prefix: prefix.clone(),
                    path: at.to_string(),
                    expects: spec.expects(),
                    got: paths::value_at(&tree, at).map_or_else(String::new, paths::shown),
                },
                None => ConfigError::Shape {
                    source_name: source_name.to_string(),
                    path,
                    message: clip_quoted(&e.into_inner().to_string()),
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
                    crate::kinematics::ramp_time(m.speed, m.acceleration, m.jerk)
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
}

/// The path of the table that holds `path` (itself, or the value an
/// element `…[i]` is part of), with the table's entry.
fn table_path_of(path: &str) -> Option<(paths::PathSpec, &str)> {
    let at = path.split('[').next().unwrap_or(path);
    paths::find(at).map(|spec| (spec, at))
}

/// `path` is not a key of the section `walked`, whose keys are `keys`:
/// the same words for a file and for `--set` (`prefix` "FILE: " or "").
fn unknown_key(
    prefix: &str,
    path: &str,
    walked: &str,
    keys: &serde_json::Map<String, Value>,
) -> ConfigError {
    let here = if walked.is_empty() {
        String::new()
    } else {
        format!("{walked}.")
    };
    let known: Vec<&str> = keys.keys().map(String::as_str).collect();
    ConfigError::UnknownKey {
        prefix: prefix.to_string(),
        path: clip(path),
        hint: format!("; known keys here: {here}{{{}}}", known.join(", ")),
    }
}

/// Every key of `given` one its `shape` has, and every section of the
/// shape an object in `given` (leaves are serde's to judge).
fn check_shape(
    given: &Value,
    shape: &Value,
    walked: &str,
    prefix: &str,
) -> Result<(), ConfigError> {
    let Value::Object(keys) = shape else {
        return Ok(());
    };
    let Value::Object(map) = given else {
        return Err(ConfigError::NotASection {
            prefix: prefix.to_string(),
            section: if walked.is_empty() {
                "the scenario".into()
            } else {
                format!("`{walked}`")
            },
            keys: keys
                .keys()
                .map(String::as_str)
                .collect::<Vec<_>>()
                .join(", "),
            got: paths::shown(given),
        });
    };
    for (key, value) in map {
        let path = if walked.is_empty() {
            key.clone()
        } else {
            format!("{walked}.{key}")
        };
        match keys.get(key) {
            Some(inner) => check_shape(value, inner, &path, prefix)?,
            None => return Err(unknown_key(prefix, &path, walked, keys)),
        }
    }
    Ok(())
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
                prefix: String::new(),
                path: clip(path),
                hint: format!(" (`{walked}` is a value, not a section)"),
            });
        };
        if !map.contains_key(key) {
            return Err(unknown_key("", path, &walked, map));
        }
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(key);
        node = map.get_mut(key).expect("checked above");
    }
    if node.is_object() {
        return Err(ConfigError::UnknownKey {
            prefix: String::new(),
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

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(s.random.of(Parameter::UpperArm).cv, 0.005);
        assert_eq!(s.rail.scale, 0.5);
        assert_eq!(s.shoe.model, ShoeModel::Linear);
        assert_eq!(s.motion.jerk, Some(2.5));
        assert!(!s.rail.pulse.alternate);
        assert_eq!(s.montecarlo.samples, 100);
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
    fn random_parameters_are_read_by_name_from_the_table() {
        // every parameter of the table is a `random.*` key, in its order
        let tree = serde_json::to_value(Scenario::default()).unwrap();
        let keys: Vec<&str> = tree["random"]
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(keys, PARAMETER_NAMES);
        let s = Scenario::from_json(r#"{"random": {"shoe_E": {"cv": 0.02}}}"#, "f.json").unwrap();
        assert_eq!(s.random.of(Parameter::ShoeModulus).cv, 0.02);
        assert_eq!(s.random.of(Parameter::UpperArm).cv, 0.05, "defaults kept");
        let e = Scenario::from_json(r#"{"random": {"q": {}}}"#, "f.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown key `random.q`") && e.contains("random.{m, J, k"),
            "{e}"
        );
    }
}
