//! Every scenario path with its type, unit and range: the vocabulary of
//! `--set`, the source of `elevib paths`, of the words in a type error
//! ("motion.speed expects a number in m/s (> 0)") and of the simple range
//! checks of validation. A test keeps it, the code's defaults and
//! `schemas/scenario.schema.json` in step.

use super::parameter::Parameter;
use super::scenario::Scenario;
use crate::text::{clip, num};
use serde_json::Value;

/// What a path holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    Number,
    /// A number or `null`.
    OptionalNumber,
    /// A whole number ≥ 0.
    Integer,
    Bool,
    /// One of these words.
    Choice(&'static [&'static str]),
    /// Anything else, described in words.
    Other(&'static str),
}

/// The simple range of a number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// Any finite number.
    Finite,
    Positive,
    NonNegative,
    /// `[lo, hi]`, or `[lo, hi)` when `open_hi`.
    Between {
        lo: f64,
        hi: f64,
        open_hi: bool,
    },
    /// Checked in code (its range depends on other paths).
    Checked(&'static str),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSpec {
    pub path: &'static str,
    pub kind: Kind,
    /// "" when dimensionless.
    pub unit: &'static str,
    pub bound: Bound,
}

impl Kind {
    /// "a number", "a whole number ≥ 0", "one of wd, none", …
    pub fn words(self) -> String {
        match self {
            Kind::Number => "a number".into(),
            Kind::OptionalNumber => "a number or null".into(),
            Kind::Integer => "a whole number ≥ 0".into(),
            Kind::Bool => "true or false".into(),
            Kind::Choice(words) => format!("one of {}", words.join(", ")),
            Kind::Other(words) => words.into(),
        }
    }
}

impl Bound {
    /// The range in words, "" for any finite number.
    pub fn words(self) -> String {
        match self {
            Bound::Finite => String::new(),
            Bound::Positive => "> 0".into(),
            Bound::NonNegative => "≥ 0".into(),
            Bound::Between { lo, hi, open_hi } => {
                format!(
                    "[{}, {}{}",
                    num(lo),
                    num(hi),
                    if open_hi { ")" } else { "]" }
                )
            }
            Bound::Checked(words) => words.into(),
        }
    }

    /// The requirement of a value outside the bound, or None inside it.
    pub(crate) fn violated(self, v: f64) -> Option<String> {
        let ok = match self {
            Bound::Finite => v.is_finite(),
            Bound::Positive => v.is_finite() && v > 0.0,
            Bound::NonNegative => v.is_finite() && v >= 0.0,
            Bound::Between { lo, hi, open_hi } => {
                v >= lo && (if open_hi { v < hi } else { v <= hi })
            }
            Bound::Checked(_) => true,
        };
        if ok {
            return None;
        }
        Some(match self {
            Bound::Finite => "must be a finite number".into(),
            Bound::Positive => "must be a finite number > 0".into(),
            Bound::NonNegative => "must be a finite number ≥ 0".into(),
            b => format!("must be in {}", b.words()),
        })
    }
}

impl PathSpec {
    /// "a number in m/s (> 0)".
    pub fn expects(&self) -> String {
        let mut s = self.kind.words();
        if !self.unit.is_empty() {
            s.push_str(&format!(" in {}", self.unit));
        }
        let range = self.bound.words();
        if !range.is_empty() {
            s.push_str(&format!(" ({range})"));
        }
        s
    }
}

const DISTRIBUTIONS: Kind = Kind::Choice(&["normal", "uniform", "exponential"]);
const CV: Bound = Bound::Checked("≥ 0, below 0.25 normal, 0.577 uniform, 1 exponential");

/// The two paths of a random parameter (from `config::parameter`'s table).
fn random(p: Parameter) -> [PathSpec; 2] {
    let [dist, cv] = p.paths();
    [
        PathSpec {
            path: dist,
            kind: DISTRIBUTIONS,
            unit: "",
            bound: Bound::Finite,
        },
        PathSpec {
            path: cv,
            kind: Kind::Number,
            unit: "",
            bound: CV,
        },
    ]
}

const fn spec(path: &'static str, kind: Kind, unit: &'static str, bound: Bound) -> PathSpec {
    PathSpec {
        path,
        kind,
        unit,
        bound,
    }
}

use Bound::{Finite, NonNegative, Positive};
use Kind::{Integer, Number, OptionalNumber};

const CAR_AND_SHOE: [PathSpec; 15] = [
    spec("car.m", Number, "kg", Positive),
    spec("car.J", Number, "kg·m²", Positive),
    spec("car.k", Number, "N/m", Positive),
    spec("car.c", Number, "N·s/m", NonNegative),
    spec("car.l1", Number, "m", Positive),
    spec("car.l2", Number, "m", Positive),
    spec("car.observation_height", Number, "m", Finite),
    spec(
        "shoe.model",
        Kind::Choice(&["nonlinear", "linear"]),
        "",
        Finite,
    ),
    spec("shoe.L", Number, "m", Positive),
    spec("shoe.R", Number, "m", Positive),
    spec("shoe.d", Number, "m", Positive),
    spec(
        "shoe.mu",
        Number,
        "",
        Bound::Between {
            lo: 0.0,
            hi: 0.5,
            open_hi: true,
        },
    ),
    spec("shoe.E", Number, "Pa", Positive),
    spec("shoe.k", Number, "N/m", Positive),
    spec("shoe.linear_fit_max_mm", OptionalNumber, "mm", Positive),
];

const RAIL_MOTION_SOLVER: [PathSpec; 20] = [
    spec("rail.length", Number, "m", Positive),
    spec("rail.first_joint", Number, "m", Finite),
    spec(
        "rail.pulse.width",
        Number,
        "m",
        Bound::Checked("> 0, at most rail.length"),
    ),
    spec("rail.pulse.amplitude_mm", Number, "mm", Finite),
    spec("rail.pulse.alternate", Kind::Bool, "", Finite),
    spec("rail.noise_sd_mm", Number, "mm", NonNegative),
    spec("rail.grid", Number, "m", Positive),
    spec("rail.scale", Number, "", NonNegative),
    spec("rail.seed", Integer, "", Finite),
    spec(
        "motion.profile",
        Kind::Choice(&["constant", "trapezoid"]),
        "",
        Finite,
    ),
    spec("motion.speed", Number, "m/s", Positive),
    spec("motion.start", Number, "m", Finite),
    spec("motion.duration", Number, "s", Positive),
    spec("motion.acceleration", Number, "m/s²", Positive),
    spec("motion.jerk", OptionalNumber, "m/s³", Positive),
    spec("motion.travel", OptionalNumber, "m", Positive),
    spec(
        "solver.method",
        Kind::Choice(&["wilson", "newmark"]),
        "",
        Finite,
    ),
    spec(
        "solver.theta",
        Number,
        "",
        Bound::Checked("1.366 to 3 for wilson"),
    ),
    spec(
        "solver.dt",
        Number,
        "s",
        Bound::Checked("> 0, at most motion.duration"),
    ),
    spec(
        "stats.mode",
        Kind::Choice(&["realization", "process"]),
        "",
        Finite,
    ),
];

const EXPANSION_AND_SAMPLING: [PathSpec; 23] = [
    spec(
        "pce.order",
        Kind::Other("a whole number or auto"),
        "",
        Bound::Checked("0 to 10"),
    ),
    spec("pce.basis", Kind::Choice(&["tensor", "total"]), "", Finite),
    spec(
        "pce.matrices",
        Kind::Choice(&["exact", "first_order"]),
        "",
        Finite,
    ),
    spec(
        "pce.method",
        Kind::Choice(&["galerkin", "collocation"]),
        "",
        Finite,
    ),
    spec("pce.max_order", Integer, "", Bound::Checked("1 to 10")),
    spec(
        "pce.tolerance",
        Number,
        "",
        Bound::Checked("above 0 and below 1"),
    ),
    spec(
        "stats.noise_chaos_degree",
        Integer,
        "",
        Bound::Checked("1 to 8"),
    ),
    spec(
        "montecarlo.samples",
        Integer,
        "",
        Bound::Checked("0 to 10 000 000"),
    ),
    spec("montecarlo.seed", Integer, "", Finite),
    spec(
        "ride.window",
        Kind::Other("cruise or [t0, t1]"),
        "s",
        Bound::Checked("inside [0, motion.duration]"),
    ),
    spec("ride.weighting", Kind::Choice(&["wd", "none"]), "", Finite),
    spec("ride.limit_mg", Number, "mg", Positive),
    spec(
        "ride.samples",
        Kind::Other("auto or a whole number"),
        "",
        Bound::Checked("auto, or 100 to 1 000 000"),
    ),
    spec("ride.seed", Integer, "", Finite),
    spec(
        "ride.tolerance_pp",
        Number,
        "percentage points",
        Bound::Checked("above 0, at most 50"),
    ),
    spec(
        "ride.tolerance",
        Number,
        "",
        Bound::Checked("above 0 and below 1"),
    ),
    spec(
        "ride.max_samples",
        Integer,
        "",
        Bound::Checked("1 000 to 1 000 000"),
    ),
    spec("measured.axis", Kind::Choice(&["x", "y"]), "", Finite),
    spec(
        "calibration.stride",
        Integer,
        "",
        Bound::Between {
            lo: 1.0,
            hi: 1000.0,
            open_hi: false,
        },
    ),
    spec("calibration.noise_mg", OptionalNumber, "mg", Positive),
    spec("calibration.seed", Integer, "", Finite),
    spec(
        "calibration.draws",
        Integer,
        "",
        Bound::Between {
            lo: 100.0,
            hi: 1_000_000.0,
            open_hi: false,
        },
    ),
    spec(
        "measured.max_lag",
        Number,
        "s",
        Bound::Checked("above 0, at most 600"),
    ),
];

/// Every path, in the scenario's order of sections.
pub fn all() -> Vec<PathSpec> {
    let mut v: Vec<PathSpec> = CAR_AND_SHOE[..7].to_vec();
    v.extend(Parameter::ALL.into_iter().flat_map(random));
    v.extend(&CAR_AND_SHOE[7..]);
    v.extend(RAIL_MOTION_SOLVER);
    v.extend(EXPANSION_AND_SAMPLING);
    v
}

/// The spec of a path.
pub fn find(path: &str) -> Option<PathSpec> {
    all().into_iter().find(|p| p.path == path)
}

/// The value at a dotted path of a JSON tree.
pub(crate) fn value_at<'a>(tree: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(tree, |node, key| node.get(key))
}

/// A value as the user wrote it, clipped.
pub fn shown(v: &Value) -> String {
    match v {
        Value::String(s) => clip(s),
        other => clip(&other.to_string()),
    }
}

/// `elevib paths`: every path, its type, unit, default and range.
pub fn table() -> String {
    let tree = serde_json::to_value(Scenario::default()).expect("serializes");
    let header = ["path", "type", "unit", "default", "range"].map(String::from);
    let mut rows: Vec<[String; 5]> = vec![header];
    rows.extend(all().iter().map(|p| {
        let default = value_at(&tree, p.path).map_or(String::new(), |v| match v {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        });
        [
            p.path.to_string(),
            p.kind.words(),
            if p.unit.is_empty() {
                "—".into()
            } else {
                p.unit.into()
            },
            default,
            p.bound.words(),
        ]
    }));
    let widths: Vec<usize> = (0..5)
        .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for r in rows {
        let cells: Vec<String> = r
            .iter()
            .zip(&widths)
            .map(|(c, &w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_every_path_of_the_scenario_once() {
        let mut table: Vec<&str> = all().iter().map(|p| p.path).collect();
        let mut leaves = Scenario::leaf_paths();
        table.sort_unstable();
        leaves.sort();
        assert_eq!(table, leaves);
    }

    /// The table and schemas/scenario.schema.json say the same of each path.
    #[test]
    fn the_table_agrees_with_the_scenario_schema() {
        let schema: Value =
            serde_json::from_str(include_str!("../../schemas/scenario.schema.json")).unwrap();
        for p in all() {
            let mut node = &schema;
            for key in p.path.split('.') {
                node = &node["properties"][key];
            }
            assert!(node.is_object(), "{} missing from the schema", p.path);
            let ty = &node["type"];
            match p.kind {
                Kind::Number => assert_eq!(ty, "number", "{}", p.path),
                Kind::Integer => assert_eq!(ty, "integer", "{}", p.path),
                Kind::Bool => assert_eq!(ty, "boolean", "{}", p.path),
                Kind::OptionalNumber => {
                    assert_eq!(ty, &serde_json::json!(["number", "null"]), "{}", p.path)
                }
                Kind::Choice(words) => {
                    let allowed: Vec<&str> = node["enum"]
                        .as_array()
                        .unwrap_or_else(|| panic!("{} has no enum", p.path))
                        .iter()
                        .map(|v| v.as_str().unwrap())
                        .collect();
                    assert_eq!(allowed, words, "{}", p.path);
                }
                Kind::Other(_) => {}
            }
            match p.bound {
                Bound::Positive => assert_eq!(node["exclusiveMinimum"], 0, "{}", p.path),
                Bound::NonNegative => assert_eq!(node["minimum"], 0, "{}", p.path),
                Bound::Between { lo, hi, open_hi } => {
                    assert_eq!(node["minimum"].as_f64(), Some(lo), "{}", p.path);
                    let key = if open_hi {
                        "exclusiveMaximum"
                    } else {
                        "maximum"
                    };
                    assert_eq!(node[key].as_f64(), Some(hi), "{}", p.path);
                }
                Bound::Finite | Bound::Checked(_) => {}
            }
        }
    }

    #[test]
    fn a_misfit_is_said_in_the_paths_words() {
        let e = Scenario::default()
            .with_overrides(&["motion.speed=abc"])
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "motion.speed expects a number in m/s (> 0), got 'abc'"
        );
        let e = Scenario::default()
            .with_overrides(&["ride.weighting=wk"])
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "ride.weighting expects one of wd, none, got 'wk'"
        );
        let e = Scenario::from_json(r#"{"car": {"m": "heavy"}}"#, "car.json").unwrap_err();
        assert_eq!(
            e.to_string(),
            "car.json: car.m expects a number in kg (> 0), got 'heavy'"
        );
        let mut s = Scenario::default();
        s.car.m = f64::NAN;
        assert_eq!(
            s.validate().unwrap_err().to_string(),
            "`car.m` = NaN: must be a finite number > 0"
        );
    }
}
