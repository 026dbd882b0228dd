//! How many ride samples a run draws (docs/model.md §12): a fixed number,
//! or batches of `RIDE_BATCH` in a fixed order until P(exceed) and the
//! rated figure's P5, P50 and P95 are as precise as `ride.tolerance_pp`
//! and `ride.tolerance` ask. The rule is evaluated only at batch ends, on
//! the samples drawn so far, so the count depends on the seed alone.

use crate::config::{RIDE_BATCH, RideConfig, RideSamples};
use crate::signal::{nearest_rank, wilson_interval};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// z of a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The half-widths of the P5, P50 and P95 intervals, as fractions of P50.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuantileHalfWidths {
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
}

/// How precise the distribution's headline figures are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Precision {
    /// The larger side of P(exceed)'s 95 % Wilson interval (percentage points).
    pub exceedance_pp: f64,
    /// Distribution-free 95 % intervals of the rated figure's percentiles:
    /// order statistics at ranks n·q ± 1.96·√(n·q·(1 − q)), the larger
    /// side of each from its nearest-rank estimate.
    pub quantiles: QuantileHalfWidths,
}

impl Precision {
    /// The precision of the rated figures `rated` (any order) against the
    /// limit (same unit).
    pub fn of(rated: &[f64], limit: f64) -> Self {
        let n = rated.len();
        let exceeding = rated.iter().filter(|&&v| v > limit).count();
        let p = exceeding as f64 / n.max(1) as f64;
        let [lo, hi] = wilson_interval(exceeding, n);
        let mut sorted = rated.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |q: f64| sorted[nearest_rank(n, q)];
        let p50 = at(0.5);
        let half_width = |q: f64| -> f64 {
            let spread = Z95 * (n as f64 * q * (1.0 - q)).sqrt();
            let rank = |r: f64| (r.round().max(1.0) as usize).min(n) - 1;
            let (low, high) = (
                sorted[rank(n as f64 * q - spread)],
                sorted[rank(n as f64 * q + spread)],
            );
            let estimate = at(q);
            let side = (estimate - low).max(high - estimate);
            if p50.abs() > 0.0 {
                side / p50.abs()
            } else if side > 0.0 {
                f64::INFINITY
            } else {
                0.0
            }
        };
        Self {
            exceedance_pp: 100.0 * (p - lo).max(hi - p),
            quantiles: QuantileHalfWidths {
                p5: half_width(0.05),
                p50: half_width(0.5),
                p95: half_width(0.95),
            },
        }
    }

    /// Whether it meets `ride.tolerance_pp` and `ride.tolerance`.
    pub fn meets(&self, ride: &RideConfig) -> bool {
        let q = &self.quantiles;
        self.exceedance_pp <= ride.tolerance_pp
            && q.p5 <= ride.tolerance
            && q.p50 <= ride.tolerance
            && q.p95 <= ride.tolerance
    }
}

/// How the samples were counted (the report's `ride.distribution.sampling`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sampling {
    /// `auto` or `fixed`.
    pub rule: String,
    /// Batches drawn (1 for a fixed count).
    pub batches: usize,
    /// Whether the precision met the tolerances (for a fixed count, as it
    /// happens; `auto` stops short of them only at `ride.max_samples`).
    pub met: bool,
    pub precision: Precision,
    pub tolerance_pp: f64,
    pub tolerance: f64,
    pub max_samples: usize,
}

impl Sampling {
    /// How precise the distribution is and how its samples were counted:
    /// "P5/P50/P95 ± 0.45/0.44/0.94 %, P(exceed) ± 0.19 pp after 2000
    /// samples (auto to 1 pp / 1 %)".
    pub fn describe(&self, samples: usize) -> String {
        let s = self;
        let q = &s.precision.quantiles;
        let rule = match (s.rule.as_str(), s.met) {
            ("auto", true) => format!(
                "auto to {} pp / {} %",
                crate::text::num(s.tolerance_pp),
                crate::text::num(100.0 * s.tolerance)
            ),
            ("auto", false) => format!(
                "auto, stopped at ride.max_samples short of {} pp / {} %",
                crate::text::num(s.tolerance_pp),
                crate::text::num(100.0 * s.tolerance)
            ),
            _ => "fixed ride.samples".to_string(),
        };
        format!(
            "P5/P50/P95 ± {:.2}/{:.2}/{:.2} %, P(exceed) ± {:.2} pp after {samples} samples ({rule})",
            100.0 * q.p5,
            100.0 * q.p50,
            100.0 * q.p95,
            s.precision.exceedance_pp
        )
    }
}

/// Draw samples by the scenario's rule. `batch(range)` gives the samples
/// of those indices in order; `rated` the rated figure of one (0 for one
/// without peaks, as the distribution counts it); `limit` is the limit in
/// the figure's unit.
pub fn draw<T, E>(
    ride: &RideConfig,
    limit: f64,
    mut batch: impl FnMut(Range<usize>) -> Result<Vec<T>, E>,
    rated: impl Fn(&T) -> f64,
) -> Result<(Vec<T>, Sampling), E> {
    let mut sampling = Sampling {
        rule: match ride.samples {
            RideSamples::Auto => "auto",
            RideSamples::Fixed(_) => "fixed",
        }
        .into(),
        batches: 0,
        met: false,
        precision: Precision::of(&[0.0], limit),
        tolerance_pp: ride.tolerance_pp,
        tolerance: ride.tolerance,
        max_samples: ride.max_samples,
    };
    let mut samples = Vec::new();
    let mut values = Vec::new();
    let (step, most) = match ride.samples {
        RideSamples::Fixed(n) => (n, n),
        RideSamples::Auto => (RIDE_BATCH, ride.max_samples),
    };
    while samples.len() < most {
        let start = samples.len();
        let got = batch(start..(start + step).min(most))?;
        values.extend(got.iter().map(&rated));
        samples.extend(got);
        sampling.batches += 1;
        sampling.precision = Precision::of(&values, limit);
        sampling.met = sampling.precision.meets(ride);
        if sampling.met {
            break;
        }
    }
    Ok((samples, sampling))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On 10⁴ uniform values in [1, 2) the percentiles' intervals are
    /// what the binomial ranks give: P50's side ≈ 1.96·√(n/4)/n of the
    /// range (0.0098) over P50 = 1.5, i.e. 0.65 %; and all above a limit
    /// of 0 gives P(exceed) = 1 with Wilson's 3.84/(n + 3.84) below it.
    #[test]
    fn precision_of_uniform_values() {
        let n = 10_000;
        let values: Vec<f64> = (0..n).map(|i| 1.0 + (i as f64 + 0.5) / n as f64).collect();
        let p = Precision::of(&values, 0.0);
        assert!((p.quantiles.p50 - 0.0098 / 1.5).abs() < 2e-4, "{p:?}");
        let side95 = Z95 * (n as f64 * 0.05 * 0.95).sqrt() / n as f64 / 1.5;
        assert!((p.quantiles.p95 - side95).abs() < 2e-4, "{p:?}");
        let wilson = 100.0 * Z95 * Z95 / (n as f64 + Z95 * Z95);
        assert!((p.exceedance_pp - wilson).abs() < 1e-3, "{p:?}");
    }

    /// Auto stops at the first batch end whose samples meet the rule,
    /// fixed draws exactly its count in one batch.
    #[test]
    fn draw_stops_at_the_first_batch_that_meets_the_rule() {
        let value = |i: usize| 10.0 + ((i * 7919) % 1000) as f64 / 1000.0;
        let mut ride = RideConfig {
            tolerance: 0.002,
            ..Default::default()
        };
        let (samples, s) = draw(
            &ride,
            0.0,
            |r| Ok::<_, ()>(r.map(value).collect::<Vec<_>>()),
            |v| *v,
        )
        .unwrap();
        let first_met = (1..=100)
            .find(|&b| {
                let v: Vec<f64> = (0..b * RIDE_BATCH).map(value).collect();
                Precision::of(&v, 0.0).meets(&ride)
            })
            .unwrap();
        assert!(first_met > 1);
        assert_eq!(samples.len(), first_met * RIDE_BATCH);
        assert_eq!(
            (s.batches, s.met, s.rule.as_str()),
            (first_met, true, "auto")
        );
        ride.samples = RideSamples::Fixed(1234);
        let (samples, s) =
            draw(&ride, 0.0, |r| Ok::<_, ()>(r.map(value).collect()), |v| *v).unwrap();
        assert_eq!(
            (samples.len(), s.batches, s.rule.as_str()),
            (1234, 1, "fixed")
        );
    }
}
