//! Campaigns: many variants of one scenario, expanded, named, sharded,
//! archived with a manifest and compared (`schemas/campaign.schema.json`,
//! `schemas/manifest.schema.json`).
//!
//! This module owns the campaign file, the expansion into runs with stable
//! names, shard selection, the manifest and the `summary.md` comparison —
//! including the paper's findings (Figs. 11–14, Table 1). Running is the caller's.

use crate::config::{ConfigError, Scenario};
use crate::report::Report;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("{file}: not valid JSON at line {line}, column {column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: `{path}`: {message}")]
    Shape {
        file: String,
        path: String,
        message: String,
    },
    #[error("{file}: sweep `{path}` has no values; give at least one or remove it")]
    EmptySweep { file: String, path: String },
    #[error("{file}: run `{run}`: {cause}")]
    Run {
        file: String,
        run: String,
        cause: Box<ConfigError>,
    },
    #[error("{file}: two runs are both named `{name}`; give them distinct names or overrides")]
    DuplicateName { file: String, name: String },
    #[error("{file}: the campaign has no runs")]
    NoRuns { file: String },
    #[error(
        "shard `{0}` is not of the form i/N with 0 ≤ i < N (e.g. --shard 0/4; Slurm: $SLURM_ARRAY_TASK_ID/N)"
    )]
    Shard(String),
    #[error(
        "{file}: run name `{name}` is not a safe file name: use letters, digits, `.`, `_` and `-` \
         only, not starting with `.`, at most {MAX_NAME_LEN} characters"
    )]
    UnsafeName { file: String, name: String },
    #[error(
        "{file}: the campaign would have {runs} runs ({detail}); at most {MAX_RUNS} are accepted: \
         split it into several campaigns or shorten the sweep"
    )]
    TooManyRuns {
        file: String,
        runs: String,
        detail: String,
    },
}

/// Most runs one campaign may expand to.
pub const MAX_RUNS: usize = 100_000;
/// Longest run name (the file name adds `.mcap`).
pub const MAX_NAME_LEN: usize = 200;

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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StudyKind {
    PceVsMc,
    ShoeLaw,
    Cv,
    Irregularity,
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
    pub fn selects(&self, k: usize) -> bool {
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
        serde_path_to_error::deserialize(value).map_err(|e| CampaignError::Shape {
            file: file.to_string(),
            path: e.path().to_string(),
            message: e.into_inner().to_string(),
        })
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

/// Figures that characterise one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyFigures {
    /// Peak |mean| of the observation acceleration (m/s²).
    pub peak_abs_mean: f64,
    /// Peak SD (m/s²).
    pub peak_sd: f64,
    /// Mean of SD/|mean| over the ten instants whose |mean| is at least
    /// `CV_MEAN_FLOOR` of the peak |mean| (near a zero of the mean the CV
    /// is unbounded and says nothing about the scatter).
    pub mean_cv_at_instants: f64,
    /// The instants (s) left out of that mean.
    #[serde(default)]
    pub cv_left_out_t: Vec<f64>,
    /// Mean SD at the ten instants (m/s²).
    pub mean_sd_at_instants: f64,
    /// Mean, SD and CV at the ten instants.
    pub instants: Vec<crate::report::InstantRow>,
    /// max |mean − mean_MC| / max |mean_MC|, when Monte Carlo ran.
    pub pce_mc_mean_relative: Option<f64>,
    /// max |SD − SD_MC| / max SD_MC, when Monte Carlo ran.
    pub pce_mc_sd_relative: Option<f64>,
    pub montecarlo_samples: usize,
    /// The run's ride figures (absent from manifests written before them).
    #[serde(default)]
    pub ride: Option<RideKey>,
}

/// A run's ride verdict in the manifest (m/s² unless named mg).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RideKey {
    pub limit_mg: f64,
    /// Rated max peak-to-peak at the mean parameters.
    pub max_pkpk_at_mean: f64,
    pub max_pkpk_p5: f64,
    pub max_pkpk_p50: f64,
    pub max_pkpk_p95: f64,
    pub p_exceed: f64,
    pub p_exceed_ci95: [f64; 2],
    /// The variable behind most of the scatter, and its share.
    pub dominant: String,
    pub dominant_share: f64,
}

impl RideKey {
    pub fn of(report: &Report) -> Self {
        use crate::stochastic::ride::RideQuality;
        let r = &report.ride;
        let d = &r.distribution;
        let spread = match r.weighting {
            crate::config::RideWeighting::Wd => &d.max_pkpk,
            crate::config::RideWeighting::None => &d.max_pkpk_unweighted,
        };
        RideKey {
            limit_mg: r.limit_mg,
            max_pkpk_at_mean: RideQuality::rated(r.weighting, &r.at_mean_parameters),
            max_pkpk_p5: spread.p5,
            max_pkpk_p50: spread.p50,
            max_pkpk_p95: spread.p95,
            p_exceed: r.exceedance.probability,
            p_exceed_ci95: r.exceedance.ci95,
            dominant: report.sensitivity.dominant.name.clone(),
            dominant_share: report.sensitivity.dominant.share,
        }
    }
}

/// Instants whose |mean| is below this share of the peak |mean| are left
/// out of CV averages.
pub const CV_MEAN_FLOOR: f64 = 0.1;

/// Whether instant `row` counts in a CV average of a run with this peak.
fn cv_counts(row: &crate::report::InstantRow, peak_abs_mean: f64) -> bool {
    row.mean.abs() >= CV_MEAN_FLOOR * peak_abs_mean
}

/// Mean CV over the instants `keep` selects (0 when none does).
fn mean_cv(instants: &[crate::report::InstantRow], keep: impl Fn(usize) -> bool) -> f64 {
    let kept: Vec<f64> = (0..instants.len())
        .filter(|&i| keep(i))
        .map(|i| instants[i].cv)
        .collect();
    if kept.is_empty() {
        0.0
    } else {
        kept.iter().sum::<f64>() / kept.len() as f64
    }
}

impl KeyFigures {
    pub fn of(report: &Report) -> Self {
        let n = report.instants.len().max(1) as f64;
        let peak = report.peaks.max_abs_mean;
        let rows = &report.instants;
        KeyFigures {
            peak_abs_mean: report.peaks.max_abs_mean,
            peak_sd: report.peaks.max_sd,
            mean_cv_at_instants: mean_cv(rows, |i| cv_counts(&rows[i], peak)),
            cv_left_out_t: rows
                .iter()
                .filter(|r| !cv_counts(r, peak))
                .map(|r| r.t)
                .collect(),
            mean_sd_at_instants: report.instants.iter().map(|r| r.sd).sum::<f64>() / n,
            instants: report.instants.clone(),
            pce_mc_mean_relative: report
                .montecarlo
                .as_ref()
                .map(|m| m.agreement.mean_relative),
            pce_mc_sd_relative: report.montecarlo.as_ref().map(|m| m.agreement.sd_relative),
            montecarlo_samples: report.montecarlo.as_ref().map_or(0, |m| m.samples),
            ride: Some(RideKey::of(report)),
        }
    }
}

/// One run in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestRun {
    pub name: String,
    pub overrides: BTreeMap<String, Value>,
    pub file: String,
    pub sha256: String,
    /// SHA-256 of the run's resolved scenario: a resumed run must match it.
    pub scenario_sha256: String,
    pub elevib_version: String,
    pub key_figures: KeyFigures,
    /// Wall time of the run (s); 0 when it was resumed from an earlier one.
    pub wall_time_s: f64,
    /// The run's mean and SD histories are kept out of the manifest; the
    /// summary plots read them from the run files.
    pub file_bytes: u64,
    /// Position of the run in the campaign (merged shards are put back in
    /// this order).
    #[serde(default)]
    pub order: usize,
}

/// A run that failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestFailure {
    pub name: String,
    pub error: String,
}

/// `manifest.json` (or a shard's `manifest-shard-i-of-N.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub campaign: String,
    pub elevib_version: String,
    /// The shard this manifest covers, or null for a whole campaign.
    pub shard: Option<Shard>,
    pub runs: Vec<ManifestRun>,
    pub failures: Vec<ManifestFailure>,
    pub studies: Vec<Study>,
}

impl Manifest {
    pub fn file_name(shard: Option<Shard>) -> String {
        match shard {
            None => "manifest.json".to_string(),
            Some(s) => format!("manifest-shard-{}-of-{}.json", s.index, s.count),
        }
    }

    /// Merge shard manifests: runs in the campaign's order, failures
    /// dropped where another shard has the run.
    pub fn merge(parts: Vec<Manifest>) -> Manifest {
        let mut runs: BTreeMap<String, ManifestRun> = BTreeMap::new();
        let mut failures: BTreeMap<String, ManifestFailure> = BTreeMap::new();
        let mut campaign = String::new();
        let mut studies = Vec::new();
        for p in parts {
            if campaign.is_empty() {
                campaign = p.campaign;
            }
            if studies.is_empty() {
                studies = p.studies;
            }
            for r in p.runs {
                runs.insert(r.name.clone(), r);
            }
            for f in p.failures {
                failures.insert(f.name.clone(), f);
            }
        }
        failures.retain(|name, _| !runs.contains_key(name));
        let mut runs: Vec<ManifestRun> = runs.into_values().collect();
        runs.sort_by_key(|r| r.order);
        Manifest {
            campaign,
            elevib_version: crate::VERSION.to_string(),
            shard: None,
            runs,
            failures: failures.into_values().collect(),
            studies,
        }
    }
}

/// A finding of the paper next to ours.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    pub study: String,
    pub paper: String,
    pub ours: String,
    /// Does our result show the paper's finding?
    pub agrees: bool,
    /// Where the agreement is only qualitative, how the numbers differ.
    pub caveat: String,
}

fn find<'a>(m: &'a Manifest, name: &str) -> Option<&'a KeyFigures> {
    m.runs
        .iter()
        .find(|r| r.name == name)
        .map(|r| &r.key_figures)
}

/// The paper's findings (Figs. 11–14, Table 1) checked against the runs the studies name.
pub fn findings(m: &Manifest) -> Vec<Finding> {
    let mut out = Vec::new();
    for s in &m.studies {
        let runs: Vec<Option<&KeyFigures>> = s.runs.iter().map(|n| find(m, n)).collect();
        let missing = || Finding {
            study: s.title.clone(),
            paper: String::new(),
            ours: format!("runs {:?} not all in the manifest", s.runs),
            agrees: false,
            caveat: String::new(),
        };
        let f = match (s.kind, runs.as_slice()) {
            (StudyKind::PceVsMc, [Some(a), ..]) => match (a.pce_mc_mean_relative, a.pce_mc_sd_relative) {
                (Some(dm), Some(ds)) => Finding {
                    study: s.title.clone(),
                    paper: "the expansion's mean fits Monte Carlo well (Fig. 11)".into(),
                    ours: format!(
                        "max |Δmean| = {:.3} % of max |mean_MC|, max |ΔSD| = {:.2} % of max SD_MC ({} samples)",
                        100.0 * dm,
                        100.0 * ds,
                        a.montecarlo_samples
                    ),
                    agrees: dm < 0.005 && ds < 0.02,
                    caveat: String::new(),
                },
                _ => missing(),
            },
            (StudyKind::ShoeLaw, [Some(nl), Some(lin), ..]) => Finding {
                study: s.title.clone(),
                paper: "the nonlinear shoe gives larger peaks at the joints than the linear one (Fig. 12)".into(),
                ours: format!(
                    "peak |mean| {:.4} m/s² nonlinear vs {:.4} m/s² linear (ratio {:.2})",
                    nl.peak_abs_mean,
                    lin.peak_abs_mean,
                    nl.peak_abs_mean / lin.peak_abs_mean
                ),
                agrees: nl.peak_abs_mean > lin.peak_abs_mean,
                caveat: String::new(),
            },
            (StudyKind::Cv, [Some(big), Some(small), ..]) => {
                let sd_ratio = big.mean_sd_at_instants / small.mean_sd_at_instants;
                // the CV over the instants both runs keep (a mean near zero
                // at one instant would dominate an average of ratios)
                let both = |i: usize| {
                    cv_counts(&big.instants[i], big.peak_abs_mean)
                        && small.instants.get(i).is_some_and(|r| cv_counts(r, small.peak_abs_mean))
                };
                let kept = (0..big.instants.len()).filter(|&i| both(i)).count();
                let cv_ratio = mean_cv(&big.instants, both) / mean_cv(&small.instants, both);
                let mean_change = big
                    .instants
                    .iter()
                    .zip(&small.instants)
                    .map(|(a, b)| (a.mean - b.mean).abs())
                    .fold(0.0, f64::max)
                    / big.peak_abs_mean.max(f64::MIN_POSITIVE);
                Finding {
                    study: s.title.clone(),
                    paper: "a 10× larger CV leaves the mean nearly unchanged but raises the SD 8.1× and the CV 3× (Fig. 13, Table 1)".into(),
                    ours: format!(
                        "SD ratio {sd_ratio:.2}×, CV ratio {cv_ratio:.2}× (over the {kept} of {} instants where |mean| ≥ {} % of its peak in both runs), largest change of the mean at the ten instants {:.1} % of the peak",
                        big.instants.len(),
                        100.0 * CV_MEAN_FLOOR,
                        100.0 * mean_change
                    ),
                    agrees: sd_ratio > 3.0 && cv_ratio > 1.5 && mean_change < 0.2,
                    caveat: if (sd_ratio / 8.1 - 1.0).abs() > 0.25 || (cv_ratio / 3.0 - 1.0).abs() > 0.25 {
                        "qualitative only: the ratios depend on the paper's unpublished rail profile".to_string()
                    } else {
                        String::new()
                    },
                }
            }
            (StudyKind::Irregularity, [Some(one), Some(half), ..]) => Finding {
                study: s.title.clone(),
                paper: "halving the irregularity makes the amplitude much smaller (Fig. 14)".into(),
                ours: format!(
                    "peak |mean| {:.4} → {:.4} m/s² (ratio {:.3}); peak SD {:.4} → {:.4} m/s²",
                    one.peak_abs_mean,
                    half.peak_abs_mean,
                    half.peak_abs_mean / one.peak_abs_mean,
                    one.peak_sd,
                    half.peak_sd
                ),
                agrees: half.peak_abs_mean < 0.6 * one.peak_abs_mean,
                caveat: String::new(),
            },
            _ => missing(),
        };
        out.push(f);
    }
    out
}

/// One line of an exceedance plot: runs that differ only in `path`.
#[derive(Debug, Clone, PartialEq)]
pub struct ExceedanceSeries {
    /// The other overrides the runs share ("" when none).
    pub label: String,
    /// (value of the path, P(exceed), its 95 % interval), by value.
    pub points: Vec<(f64, f64, [f64; 2])>,
}

/// For every numeric path a campaign sweeps over at least three values,
/// P(exceed) against it, one series per combination of the other
/// overrides — e.g. against `motion.speed` per shoe law and mode.
pub fn exceedance_sweeps(m: &Manifest) -> Vec<(String, Vec<ExceedanceSeries>)> {
    let mut paths: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in &m.runs {
        for (p, v) in &r.overrides {
            if let Some(x) = v.as_f64() {
                paths.entry(p.clone()).or_default().push(x);
            }
        }
    }
    // overrides every run shares say nothing about a series
    let mut strings: BTreeMap<&String, Vec<&Value>> = BTreeMap::new();
    for r in &m.runs {
        for (p, v) in &r.overrides {
            strings.entry(p).or_default().push(v);
        }
    }
    let shared: Vec<String> = strings
        .into_iter()
        .filter(|(_, v)| v.len() == m.runs.len() && v.iter().all(|x| *x == v[0]))
        .map(|(p, _)| p.clone())
        .collect();
    let mut out = Vec::new();
    for (path, mut values) in paths {
        values.sort_by(f64::total_cmp);
        values.dedup();
        if values.len() < 3 {
            continue;
        }
        let mut groups: BTreeMap<String, Vec<(f64, f64, [f64; 2])>> = BTreeMap::new();
        for r in &m.runs {
            let (Some(x), Some(ride)) = (
                r.overrides.get(&path).and_then(Value::as_f64),
                r.key_figures.ride.as_ref(),
            ) else {
                continue;
            };
            let label: Vec<String> = r
                .overrides
                .iter()
                .filter(|(p, _)| **p != path && !shared.contains(p))
                .map(|(p, v)| format!("{p}={}", v.as_str().map_or(v.to_string(), str::to_string)))
                .collect();
            groups
                .entry(label.join(" "))
                .or_default()
                .push((x, ride.p_exceed, ride.p_exceed_ci95));
        }
        let series = groups
            .into_iter()
            .map(|(label, mut points)| {
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                ExceedanceSeries { label, points }
            })
            .collect();
        out.push((path, series));
    }
    out
}

/// `summary.md`: the runs in a table, the studies' findings, the plots.
pub fn summary_markdown(m: &Manifest, plots: &[&str]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Campaign `{}`\n", m.campaign);
    let _ = writeln!(
        s,
        "elevib {}; {}, {} failed.\n",
        m.elevib_version,
        crate::text::plural(m.runs.len(), "run", "runs"),
        m.failures.len()
    );
    let _ = writeln!(
        s,
        "| run | overrides | peak \\|mean\\| (m/s²) | peak SD (m/s²) | mean SD at 10 instants | mean CV (instants kept) | max pk-pk at mean (mg) | max pk-pk P50 [P5, P95] (mg) | P(> limit) [95 %] | drives the scatter | PCE vs MC (mean, SD) | file | sha256 |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &m.runs {
        let k = &r.key_figures;
        let over: Vec<String> = r
            .overrides
            .iter()
            .map(|(p, v)| format!("`{p}={}`", v.as_str().map_or(v.to_string(), str::to_string)))
            .collect();
        let mc = match (k.pce_mc_mean_relative, k.pce_mc_sd_relative) {
            (Some(a), Some(b)) => format!("{:.3} %, {:.2} %", 100.0 * a, 100.0 * b),
            _ => "—".into(),
        };
        let mg = |v: f64| v / crate::config::MILLI_G;
        let (at, spread, exceed, drives) = match &k.ride {
            Some(ride) => (
                format!("{:.2}", mg(ride.max_pkpk_at_mean)),
                format!(
                    "{:.2} [{:.2}, {:.2}]",
                    mg(ride.max_pkpk_p50),
                    mg(ride.max_pkpk_p5),
                    mg(ride.max_pkpk_p95)
                ),
                format!(
                    "{:.2} % [{:.2}, {:.2}] (> {} mg)",
                    100.0 * ride.p_exceed,
                    100.0 * ride.p_exceed_ci95[0],
                    100.0 * ride.p_exceed_ci95[1],
                    crate::text::num(ride.limit_mg)
                ),
                format!("{} ({:.0} %)", ride.dominant, 100.0 * ride.dominant_share),
            ),
            None => ("—".into(), "—".into(), "—".into(), "—".into()),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.4} | {:.4} | {:.4} | {:.3} ({}/{}) | {} | {} | {} | {} | {} | {} | `{}` |",
            r.name,
            if over.is_empty() {
                "—".into()
            } else {
                over.join(" ")
            },
            k.peak_abs_mean,
            k.peak_sd,
            k.mean_sd_at_instants,
            k.mean_cv_at_instants,
            k.instants.len() - k.cv_left_out_t.len(),
            k.instants.len(),
            at,
            spread,
            exceed,
            drives,
            mc,
            r.file,
            &r.sha256[..12.min(r.sha256.len())]
        );
    }
    for f in &m.failures {
        let _ = writeln!(s, "\nFAILED `{}`: {}", f.name, f.error);
    }
    let found = findings(m);
    if !found.is_empty() {
        let _ = writeln!(s, "\n## The paper's findings and ours\n");
        let _ = writeln!(s, "| study | the paper | elevib | agrees |");
        let _ = writeln!(s, "|---|---|---|---|");
        let cell = |t: &str| t.replace('|', "\\|");
        for f in &found {
            let verdict = match (f.agrees, f.caveat.is_empty()) {
                (true, true) => "yes".to_string(),
                (true, false) => format!("yes — {}", f.caveat),
                (false, _) => "no".to_string(),
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                cell(&f.study),
                cell(&f.paper),
                cell(&f.ours),
                cell(&verdict)
            );
        }
    }
    // Table 1 analogue for the CV studies
    for st in m.studies.iter().filter(|s| s.kind == StudyKind::Cv) {
        let _ = writeln!(
            s,
            "\n### {} — mean, SD and CV at the ten instants\n",
            st.title
        );
        let runs: Vec<(&String, &KeyFigures)> = st
            .runs
            .iter()
            .filter_map(|n| find(m, n).map(|k| (n, k)))
            .collect();
        if let Some((_, first)) = runs.first() {
            let header: Vec<String> = first
                .instants
                .iter()
                .map(|r| format!("{:.3}", r.t))
                .collect();
            let _ = writeln!(s, "| run | row | {} |", header.join(" | "));
            let _ = writeln!(s, "|---|---|{}", "---|".repeat(header.len()));
            for (name, k) in &runs {
                for (row, get) in [("mean", 0), ("SD", 1), ("CV", 2)] {
                    let cells: Vec<String> = k
                        .instants
                        .iter()
                        .map(|r| {
                            let cell = format!("{:.4}", [r.mean, r.sd, r.cv][get]);
                            if get == 2 && !cv_counts(r, k.peak_abs_mean) {
                                format!("({cell})")
                            } else {
                                cell
                            }
                        })
                        .collect();
                    let _ = writeln!(s, "| {name} | {row} | {} |", cells.join(" | "));
                }
            }
            let _ = writeln!(
                s,
                "\nA CV in parentheses is left out of the averages: there |mean| < {} % of the \
                 run's peak |mean|, so SD/|mean| is unbounded and measures the mean's zero, not \
                 the scatter.",
                100.0 * CV_MEAN_FLOOR
            );
        }
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for p in plots {
            let _ = writeln!(s, "![{p}]({p})\n");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> Result<Vec<PlannedRun>, CampaignError> {
        CampaignFile::parse(text, "c.json")?.expand(&Scenario::default(), "c.json")
    }

    #[test]
    fn the_cv_average_leaves_out_instants_where_the_mean_is_near_zero() {
        let row = |t: f64, mean: f64, sd: f64| crate::report::InstantRow {
            t,
            at_mean_parameters: mean,
            mean,
            sd,
            cv: crate::report::coefficient_of_variation(sd, mean),
        };
        // the default run's instant at 1.875 s: mean −0.0024, CV 9.1
        let rows = vec![
            row(1.25, -0.036, 0.0076),
            row(1.875, -0.00235, 0.0214),
            row(2.5, 0.047, 0.0254),
        ];
        let peak = 0.5346;
        let kept: Vec<bool> = rows.iter().map(|r| cv_counts(r, peak)).collect();
        assert_eq!(kept, [false, false, false]);
        let peak = 0.1;
        let kept: Vec<bool> = rows.iter().map(|r| cv_counts(r, peak)).collect();
        assert_eq!(kept, [true, false, true]);
        let averaged = mean_cv(&rows, |i| kept[i]);
        let direct = (0.0076 / 0.036 + 0.0254 / 0.047) / 2.0;
        assert!((averaged - direct).abs() < 1e-12, "{averaged} vs {direct}");
        assert_eq!(mean_cv(&rows, |_| false), 0.0);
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
