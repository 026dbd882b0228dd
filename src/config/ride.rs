//! `ride.*`: how a run's ride quality is judged — the evaluation window,
//! the frequency weighting, the contract's limit and the sampling of the
//! figures' distribution (docs/model.md §12).

use super::{ConfigError, MotionProfileKind, Scenario, range};
use crate::text::num;
use serde::{Deserialize, Serialize};
use std::fmt;

/// One milli-g in m/s².
pub const MILLI_G: f64 = 9.806_65e-3;

/// Fewest samples accepted for a ride-figure distribution (its P5 and P95
/// rest on at least five values each).
pub const MIN_RIDE_SAMPLES: usize = 100;
/// Most samples accepted (the surrogate streams them; this bounds the time).
pub const MAX_RIDE_SAMPLES: usize = 1_000_000;

/// The part of the run the ride figures are taken over.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum RideWindow {
    /// The constant-speed phase (the whole run at constant speed).
    #[default]
    Cruise,
    /// `[t0, t1]` in s.
    Span([f64; 2]),
}

impl Serialize for RideWindow {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RideWindow::Cruise => s.serialize_str("cruise"),
            RideWindow::Span(span) => span.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for RideWindow {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        const EXPECTED: &str = "\"cruise\" or [t0, t1] in s, e.g. [1.0, 5.0]";
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = RideWindow;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(EXPECTED)
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RideWindow, E> {
                if v == "cruise" {
                    return Ok(RideWindow::Cruise);
                }
                // `--set ride.window=[1,5]` arrives as text
                serde_json::from_str::<[f64; 2]>(v)
                    .map(RideWindow::Span)
                    .map_err(|_| {
                        E::custom(format!(
                            "expected {EXPECTED}, got '{}'",
                            crate::text::clip(v)
                        ))
                    })
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<RideWindow, A::Error> {
                let mut span = [0.0; 2];
                for (i, slot) in span.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                    return Err(serde::de::Error::invalid_length(3, &self));
                }
                Ok(RideWindow::Span(span))
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The frequency weighting the limit applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RideWeighting {
    /// ISO 2631-1 Wd (horizontal).
    #[default]
    Wd,
    /// The acceleration as computed.
    None,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RideConfig {
    pub window: RideWindow,
    pub weighting: RideWeighting,
    /// The contract's limit on the (weighted) max peak-to-peak (mg).
    pub limit_mg: f64,
    /// Samples of the ride figures' distribution.
    pub samples: usize,
    pub seed: u64,
}

impl Default for RideConfig {
    fn default() -> Self {
        Self {
            window: RideWindow::Cruise,
            weighting: RideWeighting::Wd,
            limit_mg: 15.0,
            samples: 10_000,
            seed: 3,
        }
    }
}

impl Scenario {
    /// The ride window `[t0, t1]` (s) this scenario resolves to.
    pub fn ride_window(&self) -> [f64; 2] {
        let m = &self.motion;
        match self.ride.window {
            RideWindow::Span(span) => span,
            RideWindow::Cruise => match m.profile {
                MotionProfileKind::Constant => [0.0, m.duration],
                MotionProfileKind::Trapezoid => {
                    let ramp = crate::model::motion::ramp_time(m.speed, m.acceleration, m.jerk);
                    [ramp, m.duration - ramp]
                }
            },
        }
    }

    pub(super) fn validate_ride(&self) -> Result<(), ConfigError> {
        let ride = &self.ride;
        if !(ride.limit_mg.is_finite() && ride.limit_mg > 0.0) {
            return Err(range(
                "ride.limit_mg",
                ride.limit_mg,
                "must be a finite number > 0 (mg peak-to-peak, e.g. 15)",
            ));
        }
        if !(MIN_RIDE_SAMPLES..=MAX_RIDE_SAMPLES).contains(&ride.samples) {
            return Err(range(
                "ride.samples",
                ride.samples as f64,
                &format!(
                    "must be between {MIN_RIDE_SAMPLES} and {MAX_RIDE_SAMPLES} \
                     (P5 and P95 need at least five samples beyond them)"
                ),
            ));
        }
        let duration = self.motion.duration;
        let [t0, t1] = self.ride_window();
        let shown = || format!("[{}, {}]", num(t0), num(t1));
        let fail = |requirement: String| ConfigError::Range {
            path: "ride.window".into(),
            value: shown(),
            requirement,
        };
        if !(t0.is_finite() && t1.is_finite()) {
            return Err(fail("both ends must be finite times in s".into()));
        }
        if self.ride.window == RideWindow::Cruise && t1 - t0 < 2.0 * self.solver.dt {
            return Err(fail(
                "the trapezoid has no cruise phase to judge; give ride.window=[t0, t1] in s".into(),
            ));
        }
        if t0 < 0.0 || t1 > duration * (1.0 + 1e-12) {
            return Err(fail(format!(
                "must lie inside the run, [0, {}] s (motion.duration)",
                num(duration)
            )));
        }
        if t1 - t0 < 2.0 * self.solver.dt {
            return Err(fail(format!(
                "must span t0 < t1 with at least two time steps ({} s each)",
                num(self.solver.dt)
            )));
        }
        Ok(())
    }
}
