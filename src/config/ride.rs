//! `ride.*`: how a run's ride quality is judged — the evaluation window,
//! the frequency weighting, the contract's limit and the sampling of the
//! figures' distribution (docs/model.md §12).

use serde::{Deserialize, Serialize};
use std::fmt;

/// One milli-g in m/s².
pub const MILLI_G: f64 = 9.806_65e-3;

/// Fewest samples accepted for a ride-figure distribution (its P5 and P95
/// rest on at least five values each).
pub const MIN_RIDE_SAMPLES: usize = 100;
/// Most samples accepted (the surrogate streams them; this bounds the time).
pub const MAX_RIDE_SAMPLES: usize = 1_000_000;

/// Samples of a batch of the sequential rule (docs/model.md §12), and the
/// fewest it draws.
pub const RIDE_BATCH: usize = 1000;

/// How many samples the ride figures' distribution draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RideSamples {
    /// Batches of `RIDE_BATCH` until P(exceed) and the rated figure's
    /// P5/P50/P95 reach `ride.tolerance_pp` and `ride.tolerance`.
    #[default]
    Auto,
    Fixed(usize),
}

impl RideSamples {
    /// The most samples a run may draw.
    pub(crate) fn at_most(self, max_samples: usize) -> usize {
        match self {
            RideSamples::Auto => max_samples,
            RideSamples::Fixed(n) => n,
        }
    }
}

impl Serialize for RideSamples {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RideSamples::Fixed(n) => s.serialize_u64(*n as u64),
            RideSamples::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for RideSamples {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bad = || serde::de::Error::custom("expected a whole number ≥ 100 or \"auto\"");
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::Number(n) => n
                .as_u64()
                .and_then(|p| usize::try_from(p).ok())
                .map(RideSamples::Fixed)
                .ok_or_else(bad),
            // `--set ride.samples=2000` after `auto` arrives as text
            serde_json::Value::String(t) if t == "auto" => Ok(RideSamples::Auto),
            serde_json::Value::String(t) => {
                t.trim().parse().map(RideSamples::Fixed).map_err(|_| bad())
            }
            _ => Err(bad()),
        }
    }
}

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
    /// Samples of the ride figures' distribution: `auto` or a number.
    pub samples: RideSamples,
    pub seed: u64,
    /// `auto`: the largest half-width of P(exceed)'s Wilson interval
    /// (percentage points).
    pub tolerance_pp: f64,
    /// `auto`: the largest half-width of the P5, P50 and P95 intervals of
    /// the rated figure, as a fraction of its P50.
    pub tolerance: f64,
    /// `auto`: the most samples drawn.
    pub max_samples: usize,
}

impl Default for RideConfig {
    fn default() -> Self {
        Self {
            window: RideWindow::Cruise,
            weighting: RideWeighting::Wd,
            limit_mg: 15.0,
            samples: RideSamples::Auto,
            seed: 3,
            tolerance_pp: 1.0,
            tolerance: 0.01,
            max_samples: 100_000,
        }
    }
}
