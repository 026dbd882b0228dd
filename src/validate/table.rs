//! The plain ranges of the path table (`config::paths`) applied to a
//! scenario: a bound per path, the same words `elevib paths` prints. The
//! ranges marked `Checked` depend on other paths and are checked in the
//! parent module beside them.

use crate::config::paths::{Kind, all, value_at};
use crate::config::{ConfigError, Scenario};
use crate::text::num;
use serde_json::Value;

/// The first value outside its table bound, as a range error.
pub(super) fn check_ranges(s: &Scenario) -> Result<(), ConfigError> {
    let tree = serde_json::to_value(s).expect("a scenario always serializes");
    for p in all() {
        // a NaN or infinity serializes as null: a number kind must not be null
        let v = match (value_at(&tree, p.path), p.kind) {
            (Some(Value::Null), Kind::Number) => f64::NAN,
            (Some(v), _) => match v.as_f64() {
                Some(v) => v,
                None => continue,
            },
            (None, _) => continue,
        };
        if let Some(requirement) = p.bound.violated(v) {
            return Err(ConfigError::Range {
                path: p.path.into(),
                value: num(v),
                requirement,
            });
        }
    }
    Ok(())
}
