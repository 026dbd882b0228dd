//! The campaign file and its expansion into runs: sweeps and named runs
//! over a base scenario, stable safe run names, shard selection.

use super::error::{CampaignError, MAX_NAME_LEN, MAX_RUNS};
use crate::config::Scenario;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// Whether `name` is safe as a file name inside the campaign folder:
/// `[A-Za-z0-9._-]`, not starting with `.` (no `..`, no hidden files, no
/// separators, no absolute paths), at most [`MAX_NAME_LEN`] characters.
pub fn is_safe_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
}

/// Whether a manifest's `file` is a run file elevib could have written:
/// a safe name plus `.mcap`.
pub fn is_safe_run_file(file: &str) -> bool {
    file.strip_suffix(".mcap").is_some_and(is_safe_name)
}

/// A named run of a campaign file, with its own overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub name: String,
    /// path → value, as for `--set`.
    #[serde(default)]
    pub set: BTreeMap<String, Value>,
}

/// A comparison the summary spells out (the paper's studies).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    pub title: String,
    /// `pce_vs_mc` (one run with Monte Carlo), `shoe_law` (nonlinear, linear),
    /// `cv` (larger CV, smaller CV), `irregularity` (×1, ×0.5).
    pub kind: StudyKind,
    /// Run names, in the order the kind expects.
    pub runs: Vec<String>,
    /// What the study should show, in words (e.g. a published finding).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub finding: String,
    /// Bounds on the kind's figures that, all met, show the finding.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub expect: BTreeMap<String, Bound>,
    /// Published values of the kind's figures: when ours differ from any by
    /// more than `caveat_beyond` (a fraction), an agreement is only
    /// qualitative, and `caveat` says why.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub published: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub caveat: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caveat_beyond: Option<f64>,
}

/// An open interval a figure must lie in (either end may be left open).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub above: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub below: Option<f64>,
}

impl Bound {
    pub fn holds(&self, x: f64) -> bool {
        self.above.is_none_or(|a| x > a) && self.below.is_none_or(|b| x < b)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StudyKind {
    PceVsMc,
    ShoeLaw,
    Cv,
    Irregularity,
}

impl StudyKind {
    /// The figures a study of this kind computes, which `expect` and
    /// `published` may name.
    pub fn figures(self) -> &'static [&'static str] {
        match self {
            StudyKind::PceVsMc => &["mean_relative", "sd_relative"],
            StudyKind::ShoeLaw => &["peak_ratio"],
            StudyKind::Cv => &["sd_ratio", "cv_ratio", "mean_change"],
            StudyKind::Irregularity => &["peak_ratio"],
        }
    }
}

/// The campaign file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    #[serde(default)]
    pub name: String,
    /// The scenario every run starts from: inline, or a path relative to the campaign file.
    #[serde(default)]
    pub base: Option<Value>,
    /// path → values: every combination is a run (cartesian product), for each named run.
    #[serde(default)]
    pub sweep: BTreeMap<String, Vec<Value>>,
    /// Named runs; without them the sweep runs on the base alone.
    #[serde(default)]
    pub runs: Vec<RunSpec>,
    #[serde(default)]
    pub studies: Vec<Study>,
    /// How each run file stores its per-step channels: `json` (Foxglove
    /// reads it) or `packed` (lossless, a quarter of the size).
    #[serde(default)]
    pub encoding: crate::record::sink::Encoding,
}

/// One run of an expanded campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    pub name: String,
    pub overrides: BTreeMap<String, Value>,
    pub scenario: crate::config::Validated,
}

impl PlannedRun {
    pub fn file_name(&self) -> String {
        format!("{}.mcap", self.name)
    }

    /// SHA-256 of the resolved scenario, as recorded in the run's `/run/config`.
    pub fn scenario_sha256(&self) -> String {
        crate::record::sha256_hex(
            serde_json::to_string_pretty(self.scenario.scenario())
                .expect("serializes")
                .as_bytes(),
        )
    }
}

/// `i/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = CampaignError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || CampaignError::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Run k (in expansion order) belongs to shard k mod N.
    pub(crate) fn selects(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

/// Override text as `--set` takes it.
fn override_text(path: &str, value: &Value) -> String {
    match value {
        Value::String(s) => format!("{path}={s}"),
        other => format!("{path}={other}"),
    }
}

/// A file-name-safe rendering of overrides: `path-value` joined by `_`.
fn slug(overrides: &BTreeMap<String, Value>) -> String {
    overrides
        .iter()
        .map(|(p, v)| {
            let v = match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            format!("{p}-{v}")
        })
        .collect::<Vec<_>>()
        .join("_")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// A name within [`MAX_NAME_LEN`]: a longer one keeps its start and gains
/// 12 hex digits of its SHA-256, so distinct long names stay distinct; a
/// leading `.` (a swept value such as `.5`) becomes `_`.
fn bounded_name(name: String) -> String {
    let name = match name.strip_prefix('.') {
        Some(rest) => format!("_{rest}"),
        None => name,
    };
    if name.len() <= MAX_NAME_LEN {
        return name;
    }
    let hash = crate::record::sha256_hex(name.as_bytes());
    format!("{}-{}", &name[..MAX_NAME_LEN - 13], &hash[..12])
}

impl CampaignFile {
    pub fn parse(text: &str, file: &str) -> Result<Self, CampaignError> {
        let value: Value = serde_json::from_str(text).map_err(|e| CampaignError::Syntax {
            file: file.to_string(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let parsed: Self =
            serde_path_to_error::deserialize(value).map_err(|e| CampaignError::Shape {
                file: file.to_string(),
                path: e.path().to_string(),
                message: e.into_inner().to_string(),
            })?;
        parsed.check_study_figures(file)?;
        Ok(parsed)
    }

    /// Every figure a study's `expect` or `published` names is one its kind computes.
    fn check_study_figures(&self, file: &str) -> Result<(), CampaignError> {
        for (i, study) in self.studies.iter().enumerate() {
            let known = study.kind.figures();
            let named = study.expect.keys().map(|k| ("expect", k));
            let named = named.chain(study.published.keys().map(|k| ("published", k)));
            for (field, name) in named {
                if !known.contains(&name.as_str()) {
                    return Err(CampaignError::Shape {
                        file: file.to_string(),
                        path: format!("studies[{i}].{field}.{}", crate::text::clip(name)),
                        message: format!(
                            "a {} study computes {}; no `{}`",
                            crate::config::value_name(&study.kind),
                            known.join(", "),
                            crate::text::clip(name)
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The number of runs, counted before anything is expanded.
    pub fn run_count(&self) -> Option<usize> {
        self.sweep
            .values()
            .try_fold(self.runs.len().max(1), |n, v| n.checked_mul(v.len()))
    }

    fn check_size(&self, file: &str) -> Result<(), CampaignError> {
        let count = self.run_count();
        if count.is_some_and(|n| n <= MAX_RUNS) {
            return Ok(());
        }
        let mut factors: Vec<String> = self
            .sweep
            .iter()
            .map(|(p, v)| format!("{} values of {}", v.len(), crate::text::clip(p)))
            .collect();
        if !self.runs.is_empty() {
            factors.insert(
                0,
                crate::text::plural(self.runs.len(), "named run", "named runs"),
            );
        }
        Err(CampaignError::TooManyRuns {
            file: file.to_string(),
            runs: count.map_or_else(
                || {
                    let log10: f64 = self
                        .sweep
                        .values()
                        .map(|v| (v.len() as f64).log10())
                        .sum::<f64>()
                        + (self.runs.len().max(1) as f64).log10();
                    format!("about 10^{}", log10.floor())
                },
                |n| n.to_string(),
            ),
            detail: factors.join(" × "),
        })
    }

    /// Every run, in a stable order, each with a validated scenario. Any
    /// problem is found here, before anything runs.
    pub fn expand(&self, base: &Scenario, file: &str) -> Result<Vec<PlannedRun>, CampaignError> {
        for (path, values) in &self.sweep {
            if values.is_empty() {
                return Err(CampaignError::EmptySweep {
                    file: file.to_string(),
                    path: crate::text::clip(path),
                });
            }
        }
        self.check_size(file)?;
        for spec in &self.runs {
            if !is_safe_name(&spec.name) {
                return Err(CampaignError::UnsafeName {
                    file: file.to_string(),
                    name: crate::text::clip(&spec.name),
                });
            }
        }
        let mut combos: Vec<BTreeMap<String, Value>> = vec![BTreeMap::new()];
        for (path, values) in &self.sweep {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.insert(path.clone(), v.clone());
                        c
                    })
                })
                .collect();
        }
        let named: Vec<Option<&RunSpec>> = if self.runs.is_empty() {
            vec![None]
        } else {
            self.runs.iter().map(Some).collect()
        };
        let mut out: Vec<PlannedRun> = Vec::new();
        for spec in named {
            for combo in &combos {
                let mut overrides = spec.map(|s| s.set.clone()).unwrap_or_default();
                overrides.extend(combo.clone());
                let name = bounded_name(match (spec, combo.is_empty()) {
                    (Some(s), true) => s.name.clone(),
                    (Some(s), false) => format!("{}_{}", s.name, slug(combo)),
                    (None, true) => "base".to_string(),
                    (None, false) => slug(combo),
                });
                let texts: Vec<String> =
                    overrides.iter().map(|(p, v)| override_text(p, v)).collect();
                let run_err = |cause| CampaignError::Run {
                    file: file.to_string(),
                    run: name.clone(),
                    cause: Box::new(cause),
                };
                let scenario = base
                    .with_overrides(&texts)
                    .map_err(run_err)?
                    .validate()
                    .map_err(run_err)?;
                if out.iter().any(|r| r.name == name) {
                    return Err(CampaignError::DuplicateName {
                        file: file.to_string(),
                        name,
                    });
                }
                out.push(PlannedRun {
                    name,
                    overrides,
                    scenario,
                });
            }
        }
        if out.is_empty() {
            return Err(CampaignError::NoRuns {
                file: file.to_string(),
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_study_names_only_figures_its_kind_computes() {
        let text = |figure: &str| {
            format!(
                r#"{{"runs": [{{"name": "a"}}], "studies": [{{"title": "t", "kind": "shoe_law",
                    "runs": ["a"], "expect": {{"{figure}": {{"above": 1}}}}}}]}}"#
            )
        };
        assert!(CampaignFile::parse(&text("peak_ratio"), "c.json").is_ok());
        let e = CampaignFile::parse(&text("sd_ratio"), "c.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("studies[0].expect.sd_ratio") && e.contains("computes peak_ratio"),
            "{e}"
        );
    }

    use super::*;

    fn file(text: &str) -> Result<Vec<PlannedRun>, CampaignError> {
        CampaignFile::parse(text, "c.json")?.expand(&Scenario::default(), "c.json")
    }

    #[test]
    fn sweeps_are_cartesian_and_names_are_stable() {
        let runs =
            file(r#"{"sweep": {"rail.scale": [1, 0.5], "shoe.model": ["nonlinear", "linear"]}}"#)
                .unwrap();
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "rail.scale-1_shoe.model-nonlinear",
                "rail.scale-1_shoe.model-linear",
                "rail.scale-0.5_shoe.model-nonlinear",
                "rail.scale-0.5_shoe.model-linear"
            ]
        );
        assert_eq!(runs[3].scenario.rail.scale, 0.5);
        assert_eq!(
            runs[3].scenario.shoe.model,
            crate::config::ShoeModel::Linear
        );
        let named = file(r#"{"runs": [{"name": "a"}, {"name": "b", "set": {"car.m": 900}}], "sweep": {"rail.seed": [1, 2]}}"#).unwrap();
        let names: Vec<&str> = named.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "a_rail.seed-1",
                "a_rail.seed-2",
                "b_rail.seed-1",
                "b_rail.seed-2"
            ]
        );
        assert_eq!(named[2].scenario.car.m, 900.0);
        assert_eq!(file("{}").unwrap()[0].name, "base");
    }

    #[test]
    fn bad_campaigns_fail_before_anything_runs() {
        let e = file(r#"{"sweep": {"car.mass": [1]}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.json") && e.contains("unknown key `car.mass`"),
            "{e}"
        );
        let e = file(r#"{"sweep": {"rail.scale": []}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`rail.scale` has no values"), "{e}");
        let e = file(r#"{"runs": [{"name": "x", "set": {"car.m": -5}}]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("run `x`") && e.contains("car.m"), "{e}");
        let e = file(r#"{"runs": [{"name": "x"}, {"name": "x"}]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("both named `x`"), "{e}");
        let e = file(r#"{"sweeps": {}}"#).unwrap_err().to_string();
        assert!(e.contains("sweeps"), "{e}");
        let e = file("{\n\"sweep\": [}").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        for bad in ["2/2", "a/b", "1", "0/0", "-1/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        assert_eq!(
            "1/4".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 4 }
        );
    }

    #[test]
    fn shards_partition_the_runs() {
        let n = 11;
        for count in 1..5 {
            let mut seen = vec![0; n];
            for index in 0..count {
                let s = Shard { index, count };
                for (k, v) in seen.iter_mut().enumerate() {
                    if s.selects(k) {
                        *v += 1;
                    }
                }
            }
            assert!(seen.iter().all(|&c| c == 1));
        }
    }
}
