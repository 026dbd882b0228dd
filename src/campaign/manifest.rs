//! The manifest of a campaign's archive: each run's file, hash, scenario
//! hash and key figures, the failures, the studies; merged across shards.

use super::plan::{Shard, Study};
use crate::report::Report;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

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
pub(crate) const CV_MEAN_FLOOR: f64 = 0.1;

/// Whether instant `row` counts in a CV average of a run with this peak.
pub(super) fn cv_counts(row: &crate::report::InstantRow, peak_abs_mean: f64) -> bool {
    row.mean.abs() >= CV_MEAN_FLOOR * peak_abs_mean
}

/// Mean CV over the instants `keep` selects (0 when none does).
pub(super) fn mean_cv(instants: &[crate::report::InstantRow], keep: impl Fn(usize) -> bool) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
