//! Which random variable drives the scatter (docs/model.md §13): Sobol
//! indices of the acceleration per step from the orthonormal coefficients,
//! their window averages, the rail noise's share in process mode, and the
//! regression indices of the ride figures (figure_sobol.rs).

use super::basis::Family;
pub use super::figure_sobol::FigureSensitivity;
use super::figure_sobol::regression_sensitivities;
use super::recorded::CoefficientHistory;
use super::ride::RideFigures;
use crate::config::RideWeighting;
use serde::{Deserialize, Serialize};

/// Name used for the rail noise where it competes with the parameters.
pub(crate) const RAIL_NOISE: &str = "rail noise";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowAverage {
    /// `Σ_t V_i(t) / Σ_t V(t)` over the window, per variable.
    pub first_order: Vec<f64>,
    pub total: Vec<f64>,
    /// Process mode: `Σ_t SD_exc² / Σ_t SD²`.
    pub excitation_share: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RideSensitivity {
    /// The rated max pk-pk (weighted, or unweighted with `ride.weighting = none`).
    pub max_pkpk: FigureSensitivity,
    /// The rated A95 pk-pk.
    pub a95_pkpk: FigureSensitivity,
}

impl RideSensitivity {
    /// Indices of the rated figures from their samples at `points`
    /// (standard variables of `families`); a sample without peaks counts
    /// as 0, as in the distribution.
    pub fn of(
        families: &[Family],
        points: &[Vec<f64>],
        figures: &[Option<RideFigures>],
        weighting: RideWeighting,
    ) -> Self {
        type Pick = fn(&RideFigures) -> f64;
        let rated = |pick: Pick| -> Vec<f64> {
            figures
                .iter()
                .map(|f| f.as_ref().map_or(0.0, pick))
                .collect()
        };
        let (max, a95): (Pick, Pick) = match weighting {
            RideWeighting::Wd => (|f| f.max_pkpk, |f| f.a95_pkpk),
            RideWeighting::None => (|f| f.max_pkpk_unweighted, |f| f.a95_pkpk_unweighted),
        };
        let [max_pkpk, a95_pkpk]: [FigureSensitivity; 2] =
            regression_sensitivities(families, points, &[&rated(max), &rated(a95)])
                .try_into()
                .expect("two figures");
        Self { max_pkpk, a95_pkpk }
    }
}

/// The variable behind most of the variance over the window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dominant {
    pub name: String,
    /// Its share of the total variance over the window: the window-averaged
    /// total index (times the parameters' share in process mode), or the
    /// rail noise's share.
    pub share: f64,
}

/// The report's `sensitivity`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    pub variables: Vec<String>,
    /// `[variable][step]`, of the variance over the car parameters.
    pub first_order: Vec<Vec<f64>>,
    pub total: Vec<Vec<f64>>,
    pub window_average: WindowAverage,
    pub ride: RideSensitivity,
    /// Process mode: `SD_exc² / SD²` per step.
    pub excitation_share: Option<Vec<f64>>,
    pub dominant: Dominant,
}

/// `num / den`, 0 where the variance is 0 (t = 0).
fn ratio(num: f64, den: f64) -> f64 {
    if den > 0.0 { num / den } else { 0.0 }
}

impl Sensitivity {
    /// Indices of `accel` (the expansion of the acceleration; its
    /// `first_energy`/`total_energy` hold the per-variable sums), averaged
    /// over steps `first..=last`. `sd_exc` is the rail noise's SD per step.
    pub fn of(
        names: Vec<String>,
        accel: &CoefficientHistory,
        window: (usize, usize),
        sd_exc: Option<&[f64]>,
        ride: RideSensitivity,
    ) -> Self {
        let r = names.len();
        let steps = accel.sd.len();
        let per_step = |energy: &[f64]| -> Vec<Vec<f64>> {
            (0..r)
                .map(|i| {
                    (0..steps)
                        .map(|n| ratio(energy[n * r + i], accel.sd[n] * accel.sd[n]))
                        .collect()
                })
                .collect()
        };
        let (first, last) = window;
        let variance: f64 = (first..=last).map(|n| accel.sd[n] * accel.sd[n]).sum();
        let averaged = |energy: &[f64]| -> Vec<f64> {
            (0..r)
                .map(|i| ratio((first..=last).map(|n| energy[n * r + i]).sum(), variance))
                .collect()
        };
        let first_order = per_step(&accel.first_energy);
        let total = per_step(&accel.total_energy);
        let window_first = averaged(&accel.first_energy);
        let window_total = averaged(&accel.total_energy);
        let excitation_share = sd_exc.map(|e| {
            (0..steps)
                .map(|n| {
                    let exc = e[n] * e[n];
                    ratio(exc, exc + accel.sd[n] * accel.sd[n])
                })
                .collect::<Vec<f64>>()
        });
        let window_excitation = sd_exc.map(|e| {
            let exc: f64 = (first..=last).map(|n| e[n] * e[n]).sum();
            ratio(exc, exc + variance)
        });
        let parameters_share = 1.0 - window_excitation.unwrap_or(0.0);
        let mut dominant = Dominant {
            name: "none".into(),
            share: 0.0,
        };
        for (name, t) in names.iter().zip(&window_total) {
            if t * parameters_share > dominant.share {
                dominant = Dominant {
                    name: name.clone(),
                    share: t * parameters_share,
                };
            }
        }
        if let Some(e) = window_excitation.filter(|e| *e > dominant.share) {
            dominant = Dominant {
                name: RAIL_NOISE.into(),
                share: e,
            };
        }
        Sensitivity {
            variables: names,
            first_order,
            total,
            window_average: WindowAverage {
                first_order: window_first,
                total: window_total,
                excitation_share: window_excitation,
            },
            ride,
            excitation_share,
            dominant,
        }
    }
}
