//! `measured.*`: how a measured ride is held against the prediction — which
//! meter axis is the model's lateral acceleration and how far its clock may
//! be off the run's (docs/model.md §15).

use serde::{Deserialize, Serialize};

/// A horizontal meter axis: x front to back, y side to side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MeasuredAxis {
    X,
    #[default]
    Y,
}

impl MeasuredAxis {
    pub fn name(self) -> &'static str {
        match self {
            MeasuredAxis::X => "x",
            MeasuredAxis::Y => "y",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeasuredConfig {
    /// The meter axis that is the model's lateral acceleration.
    pub axis: MeasuredAxis,
    /// Largest |lag| (s) the alignment searches.
    pub max_lag: f64,
}

impl Default for MeasuredConfig {
    fn default() -> Self {
        Self {
            axis: MeasuredAxis::Y,
            max_lag: 5.0,
        }
    }
}

/// `calibration.*`: how `calibrate` fits the random parameters to a
/// measured ride (docs/calibration.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    /// Every `stride`-th sample of the record enters the likelihood.
    pub stride: usize,
    /// The meter noise's SD (mg); `None`: unknown, marginalised.
    pub noise_mg: Option<f64>,
    pub seed: u64,
    /// Draws kept per chain (after as many of warm-up).
    pub draws: usize,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            stride: 1,
            noise_mg: None,
            seed: 5,
            draws: 5000,
        }
    }
}
