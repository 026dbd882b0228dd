//! Measured rides (docs/measured.md): a ride-quality meter's record — time
//! and the car-floor acceleration along up to three axes — read from its
//! CSV export ([`import`]), rated by the ride figures of docs/model.md §12
//! over a window found from the record or given ([`rating`]), and held
//! against a predicted ride: aligned in time, ranked in the predicted
//! distribution, compared step by step with the band ([`comparison`]).

pub mod comparison;
pub mod import;
pub mod rating;
pub mod synthetic;

use serde::{Deserialize, Serialize};

/// A meter axis: x front to back, y side to side, z vertical.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeterAxis {
    X,
    Y,
    Z,
}

impl MeterAxis {
    pub(crate) const ALL: [MeterAxis; 3] = [MeterAxis::X, MeterAxis::Y, MeterAxis::Z];

    pub fn name(self) -> &'static str {
        match self {
            MeterAxis::X => "x",
            MeterAxis::Y => "y",
            MeterAxis::Z => "z",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    /// x and y are horizontal (Wd-weighted); z is vertical.
    pub fn is_horizontal(self) -> bool {
        self != MeterAxis::Z
    }
}

impl From<crate::config::MeasuredAxis> for MeterAxis {
    fn from(a: crate::config::MeasuredAxis) -> Self {
        match a {
            crate::config::MeasuredAxis::X => MeterAxis::X,
            crate::config::MeasuredAxis::Y => MeterAxis::Y,
        }
    }
}

/// A meter's record: time on the meter's clock and the acceleration of
/// each axis present, in m/s².
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredRide {
    /// Time (s), strictly increasing, nearly uniform.
    pub t: Vec<f64>,
    /// The axes present, in axis order, each as long as `t`.
    pub axes: Vec<(MeterAxis, Vec<f64>)>,
}

impl MeasuredRide {
    /// The acceleration of an axis, if the record has it.
    pub fn axis(&self, axis: MeterAxis) -> Option<&[f64]> {
        self.axes
            .iter()
            .find(|(a, _)| *a == axis)
            .map(|(_, v)| v.as_slice())
    }

    /// The sampling step: the median of the record's steps (s).
    pub fn step(&self) -> f64 {
        median_step(&self.t)
    }

    /// Samples per second (1 / the median step).
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.step()
    }

    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

/// The median of the steps of an increasing sequence (0 for fewer than two
/// values).
pub(crate) fn median_step(t: &[f64]) -> f64 {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return 0.0;
    }
    let mid = steps.len() / 2;
    let (_, m, _) = steps.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}
