//! Runs as MCAP files: the channels (topics, JSON Schemas, message types),
//! the writer and the reader.
//!
//! Messages are JSON (`json` message encoding, `jsonschema` schema encoding)
//! in Foxglove's conventions: fixed shapes, no nulls, no arrays of arrays,
//! `number` for signed values. `log_time = publish_time` = simulated time in
//! ns from the start of the run. Topic names and fields are a public
//! interface, documented in `schemas/README.md`.

pub mod calibration;
pub mod convert;
pub mod integrity;
mod lengths;
pub mod measured;
pub mod packed;
pub mod reader;
pub mod recording;
pub(crate) mod sink;
pub mod survey;
pub(crate) mod unpacking;
pub mod verdict;
pub mod writer;

use serde::{Deserialize, Serialize};

/// A channel: topic, schema name and the schema text (embedded from schemas/).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema: &'static str,
}

pub const RUN_CONFIG: Topic = Topic {
    topic: "/run/config",
    schema_name: "elevib.RunConfig",
    schema: include_str!("../../schemas/run-config.schema.json"),
};
pub const RAIL_PROFILE: Topic = Topic {
    topic: "/rail/profile",
    schema_name: "elevib.RailProfile",
    schema: include_str!("../../schemas/rail-profile.schema.json"),
};
pub const SHOE_FORCES: Topic = Topic {
    topic: "/shoe/forces",
    schema_name: "elevib.ShoeForces",
    schema: include_str!("../../schemas/shoe-forces.schema.json"),
};
pub(crate) const PCE_COEFFICIENTS: Topic = Topic {
    topic: "/pce/coefficients",
    schema_name: "elevib.PceCoefficients",
    schema: include_str!("../../schemas/pce-coefficients.schema.json"),
};
pub const RESPONSE_ACCELERATION: Topic = Topic {
    topic: "/response/acceleration",
    schema_name: "elevib.ResponseAcceleration",
    schema: include_str!("../../schemas/response-acceleration.schema.json"),
};
pub const MONTECARLO_ACCELERATION: Topic = Topic {
    topic: "/montecarlo/acceleration",
    schema_name: "elevib.MonteCarloAcceleration",
    schema: include_str!("../../schemas/montecarlo-acceleration.schema.json"),
};
pub const RESPONSE_SUMMARY: Topic = Topic {
    topic: "/response/summary",
    schema_name: "elevib.ResponseSummary",
    schema: include_str!("../../schemas/response-summary.schema.json"),
};

pub const SENSITIVITY_SOBOL: Topic = Topic {
    topic: "/sensitivity/sobol",
    schema_name: "elevib.SensitivitySobol",
    schema: include_str!("../../schemas/sensitivity-sobol.schema.json"),
};
pub(crate) const RIDE_QUALITY: Topic = Topic {
    topic: "/ride/quality",
    schema_name: "elevib.RideQuality",
    schema: include_str!("../../schemas/ride-quality.schema.json"),
};

/// Every channel elevib writes, in the order they are registered.
pub const TOPICS: [Topic; 9] = [
    RUN_CONFIG,
    RAIL_PROFILE,
    SHOE_FORCES,
    PCE_COEFFICIENTS,
    RESPONSE_ACCELERATION,
    MONTECARLO_ACCELERATION,
    SENSITIVITY_SOBOL,
    RESPONSE_SUMMARY,
    RIDE_QUALITY,
];

/// The channels with a message every recorded step: packed by
/// `--encoding packed`.
pub(crate) const PER_STEP: [Topic; 5] = [
    SHOE_FORCES,
    PCE_COEFFICIENTS,
    RESPONSE_ACCELERATION,
    MONTECARLO_ACCELERATION,
    SENSITIVITY_SOBOL,
];

/// Name of the metadata record and of the scenario attachment.
pub(crate) const METADATA_NAME: &str = "elevib";
pub const SCENARIO_ATTACHMENT: &str = "scenario.json";

/// `/run/config`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfigMsg {
    pub elevib_version: String,
    pub scenario_json: String,
    pub scenario_sha256: String,
    pub stats_mode: String,
    pub shoe_model: String,
    pub k_lin_n_per_m: f64,
    pub z_fit_mm: f64,
    pub rail_source: RailSource,
    pub rail_seed: u64,
    pub montecarlo_seed: u64,
    pub montecarlo_samples: u64,
    pub random_variables: Vec<crate::report::VariableSummary>,
    pub basis_kind: String,
    pub basis_order: u64,
    pub basis_terms: u64,
    pub basis_variables: u64,
    pub basis_indices: Vec<u64>,
    pub pce_recorded_terms: Vec<u64>,
    pub natural_frequencies_hz: Vec<f64>,
    pub dt: f64,
    pub steps: u64,
    pub record_every: u64,
}

/// Where a run's rail profile came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", from = "String")]
pub enum RailSource {
    /// Joint pulses and noise from the scenario's `rail.*`.
    #[default]
    Generated,
    /// A measured survey (imported, or the rail of an analysed file).
    Survey,
}

/// Files name the source in text; anything but `generated` (an imported
/// survey may say nothing) is a survey.
impl From<String> for RailSource {
    fn from(text: String) -> Self {
        if text == "generated" {
            RailSource::Generated
        } else {
            RailSource::Survey
        }
    }
}

/// `/rail/profile`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RailProfileMsg {
    pub source: RailSource,
    pub position_m: Vec<f64>,
    pub deviation_mm: Vec<f64>,
    pub pulse_mm: Vec<f64>,
    pub noise_mm: Vec<f64>,
    pub joints_m: Vec<f64>,
}

/// `/shoe/forces`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShoeForcesMsg {
    pub t: f64,
    pub y_upper_m: f64,
    pub y_lower_m: f64,
    pub d_upper_mm: f64,
    pub d_lower_mm: f64,
    pub f_upper_n: f64,
    pub f_lower_n: f64,
    pub f_upper_nonlinear_n: f64,
    pub f_upper_linear_n: f64,
    pub f_lower_nonlinear_n: f64,
    pub f_lower_linear_n: f64,
    pub fx_n: f64,
    pub m_theta_nm: f64,
}

/// `/pce/coefficients`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PceCoefficientsMsg {
    pub t: f64,
    pub accel: Vec<f64>,
    pub x: Vec<f64>,
    pub theta: Vec<f64>,
    pub accel_rest_energy: f64,
    pub x_rest_energy: f64,
    pub theta_rest_energy: f64,
}

/// `/response/acceleration`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerationMsg {
    pub t: f64,
    pub mean: f64,
    pub sd: f64,
    pub sd_param: f64,
    pub sd_exc: f64,
    pub mean_plus_sd: f64,
    pub mean_minus_sd: f64,
    pub at_mean_parameters: f64,
    pub mean_xdd: f64,
    pub mean_thetadd: f64,
    /// Nearest-rank P5 and P95 over the random parameters (absent from
    /// files written before the ride figures).
    #[serde(default)]
    pub p5: f64,
    #[serde(default)]
    pub p95: f64,
}

/// `/sensitivity/sobol`: the Sobol indices of the acceleration at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SobolMsg {
    pub t: f64,
    pub variables: Vec<String>,
    pub first_order: Vec<f64>,
    pub total: Vec<f64>,
    /// Process mode: the rail noise's share of the variance (0 otherwise).
    pub excitation_share: f64,
    /// The same indices by variable name, for plots that pick a variable
    /// by name (absent from older files).
    #[serde(default)]
    pub indices: Vec<SobolIndexMsg>,
}

/// One variable's indices at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SobolIndexMsg {
    pub variable: String,
    pub first_order: f64,
    pub total: f64,
}

/// `/montecarlo/acceleration`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloMsg {
    pub t: f64,
    pub samples: u64,
    pub mean: f64,
    pub sd: f64,
    pub se_mean: f64,
    pub se_sd: f64,
}

/// `/response/summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SummaryMsg {
    pub instants: Vec<crate::report::InstantRow>,
    pub max_abs_mean: f64,
    pub max_sd: f64,
    pub rms_mean: f64,
    pub max_abs_at_mean_parameters: f64,
    pub rms_at_mean_parameters: f64,
    pub montecarlo_samples: u64,
    pub max_mean_deviation: f64,
    pub max_sd_deviation: f64,
    pub mean_relative: f64,
    pub sd_relative: f64,
    pub noise_chaos_capture: f64,
    pub expansion: ExpansionMsg,
    pub solver: crate::stochastic::solve::SolverReport,
    /// The run's figures in words (absent from older files).
    #[serde(default)]
    pub verdict: Vec<String>,
}

/// The expansion's order, method and truncation estimate on the MCAP
/// (the report's `expansion` with `warning` "" instead of null: a run file
/// holds no nulls).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpansionMsg {
    pub method: String,
    pub order: usize,
    /// A whole number as text ("3"), or "auto"; older files hold a number
    /// (a viewer's schema reader takes one type per field).
    pub order_requested: serde_json::Value,
    pub tolerance: f64,
    pub truncation_estimate: f64,
    pub truncation_estimate_t: f64,
    pub estimator: String,
    pub orders_tried: Vec<OrderTriedMsg>,
    pub quadrature_points: usize,
    pub warning: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderTriedMsg {
    pub order: usize,
    pub change: f64,
}

impl From<&crate::stochastic::expansion::ExpansionInfo> for ExpansionMsg {
    fn from(e: &crate::stochastic::expansion::ExpansionInfo) -> Self {
        ExpansionMsg {
            method: crate::config::value_name(&e.method),
            order: e.order,
            order_requested: serde_json::Value::String(match e.order_requested {
                crate::config::PceOrder::Fixed(p) => p.to_string(),
                crate::config::PceOrder::Auto => "auto".to_string(),
            }),
            tolerance: e.tolerance,
            truncation_estimate: e.truncation_estimate,
            truncation_estimate_t: e.truncation_estimate_t,
            estimator: crate::config::value_name(&e.estimator),
            orders_tried: e
                .orders_tried
                .iter()
                .map(|o| OrderTriedMsg {
                    order: o.order,
                    change: o.change,
                })
                .collect(),
            quadrature_points: e.quadrature_points,
            warning: e
                .warning
                .as_ref()
                .map(|w| w.to_string())
                .unwrap_or_default(),
        }
    }
}

/// Simulated time (s) as MCAP log time (ns).
pub fn nanos(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// Hex SHA-256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

// Measured rides (`record::measured` writes and reads their files; a run
// held against one adds the aligned trace and the comparison).

pub(crate) const MEASURED_ACCELERATION: Topic = Topic {
    topic: "/measured/acceleration",
    schema_name: "elevib.MeasuredAcceleration",
    schema: include_str!("../../schemas/measured-acceleration.schema.json"),
};
pub(crate) const MEASURED_SOURCE: Topic = Topic {
    topic: "/measured/source",
    schema_name: "elevib.MeasuredSource",
    schema: include_str!("../../schemas/measured-source.schema.json"),
};
pub(crate) const COMPARISON_SUMMARY: Topic = Topic {
    topic: "/comparison/summary",
    schema_name: "elevib.ComparisonSummary",
    schema: include_str!("../../schemas/comparison-summary.schema.json"),
};

/// `/measured/acceleration`: the axes present, in m/s².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredAccelerationMsg {
    pub t: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
}

impl MeasuredAccelerationMsg {
    pub(crate) fn set(&mut self, axis: crate::measured::MeterAxis, value: f64) {
        match axis {
            crate::measured::MeterAxis::X => self.x = Some(value),
            crate::measured::MeterAxis::Y => self.y = Some(value),
            crate::measured::MeterAxis::Z => self.z = Some(value),
        }
    }

    pub(crate) fn get(&self, axis: crate::measured::MeterAxis) -> Option<f64> {
        match axis {
            crate::measured::MeterAxis::X => self.x,
            crate::measured::MeterAxis::Y => self.y,
            crate::measured::MeterAxis::Z => self.z,
        }
    }
}

/// `/measured/source`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredSourceMsg {
    pub file_name: String,
    pub sha256: String,
    pub time_column: String,
    pub axes: Vec<String>,
    pub columns: Vec<String>,
    pub units: String,
    pub time_units: String,
    pub rate_hz: f64,
    pub samples: u64,
    pub start_s: f64,
    pub duration_s: f64,
}

impl MeasuredSourceMsg {
    pub fn of(
        imported: &crate::measured::import::ImportedRide,
        file_name: &str,
        sha256: &str,
    ) -> Self {
        let ride = &imported.ride;
        Self {
            file_name: file_name.to_string(),
            sha256: sha256.to_string(),
            time_column: imported.time_column.clone(),
            axes: imported
                .axis_columns
                .iter()
                .map(|(a, _)| a.name().to_string())
                .collect(),
            columns: imported
                .axis_columns
                .iter()
                .map(|(_, c)| c.clone())
                .collect(),
            units: imported.units.name().to_string(),
            time_units: imported.time_units.name().to_string(),
            rate_hz: ride.rate_hz(),
            samples: ride.t.len() as u64,
            start_s: ride.t[0],
            duration_s: ride.duration(),
        }
    }
}

/// `/comparison/summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ComparisonSummaryMsg {
    pub axis: String,
    pub lag_s: f64,
    pub lag_fixed: bool,
    pub correlation: f64,
    pub record_window: Vec<f64>,
    pub rate_hz: f64,
    pub max_pkpk: f64,
    pub a95_pkpk: f64,
    pub max_pkpk_unweighted: f64,
    pub a95_pkpk_unweighted: f64,
    pub rank_max_pkpk: f64,
    pub rank_a95_pkpk: f64,
    pub inside_max_pkpk: bool,
    pub inside_a95_pkpk: bool,
    pub band_fraction: f64,
    pub rms_z: f64,
    pub verdict: Vec<String>,
}

impl ComparisonSummaryMsg {
    pub fn of(c: &crate::measured::comparison::MeasuredComparison, verdict: Vec<String>) -> Self {
        Self {
            axis: c.axis.name().to_string(),
            lag_s: c.lag_s,
            lag_fixed: c.lag_fixed,
            correlation: c.correlation,
            record_window: c.record_window.to_vec(),
            rate_hz: c.rate_hz,
            max_pkpk: c.figures.max_pkpk,
            a95_pkpk: c.figures.a95_pkpk,
            max_pkpk_unweighted: c.figures.max_pkpk_unweighted,
            a95_pkpk_unweighted: c.figures.a95_pkpk_unweighted,
            rank_max_pkpk: c.rank.max_pkpk,
            rank_a95_pkpk: c.rank.a95_pkpk,
            inside_max_pkpk: c.inside_p5_p95.max_pkpk,
            inside_a95_pkpk: c.inside_p5_p95.a95_pkpk,
            band_fraction: c.band_fraction,
            rms_z: c.rms_z,
            verdict,
        }
    }
}

/// The messages of an imported record, one a sample.
pub fn samples(ride: &crate::measured::MeasuredRide) -> Vec<MeasuredAccelerationMsg> {
    (0..ride.t.len())
        .map(|i| {
            let mut m = MeasuredAccelerationMsg {
                t: ride.t[i],
                x: None,
                y: None,
                z: None,
            };
            for (axis, v) in &ride.axes {
                m.set(*axis, v[i]);
            }
            m
        })
        .collect()
}

/// The aligned trace of a comparison at run time `t` of step n, if the
/// record covers it.
pub(crate) fn aligned_sample(
    c: &crate::measured::comparison::MeasuredComparison,
    t: f64,
    n: usize,
) -> Option<MeasuredAccelerationMsg> {
    let mut m = MeasuredAccelerationMsg {
        t,
        x: None,
        y: None,
        z: None,
    };
    m.set(c.axis, c.aligned.get(n).copied().flatten()?);
    Some(m)
}
