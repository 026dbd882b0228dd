//! A measured ride held against a predicted one (docs/measured.md): the
//! record's lateral axis aligned to the run by the lag that maximises its
//! normalised cross-correlation with the predicted mean, its ride figures
//! ranked in the predicted distribution, and the share of the window it
//! spends inside the per-step P5–P95 band.

use super::rating::{figures, window_indices};
use super::{MeasuredRide, MeterAxis};
use crate::config::RideWeighting;
use crate::signal::Spread;
use crate::stochastic::ride::{RideFigures, RideQuality};
use crate::text::num;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What a run predicts, step by step and as a distribution of figures.
#[derive(Debug, Clone, Copy)]
pub struct Prediction<'a> {
    /// Run time of every step (s), uniform from 0.
    pub t: &'a [f64],
    pub dt: f64,
    pub mean: &'a [f64],
    pub sd: &'a [f64],
    pub p5: &'a [f64],
    pub p95: &'a [f64],
    /// First and last step of the ride window.
    pub window: (usize, usize),
    pub weighting: RideWeighting,
    /// The distribution's samples (`None`: too few half-cycles, figures 0).
    pub samples: &'a [Option<RideFigures>],
    /// The distribution's spread of the rated max and A95 pk-pk.
    pub max_spread: Spread,
    pub a95_spread: Spread,
}

/// How the record's clock is put on the run's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Alignment {
    /// Search |τ| ≤ max_lag (s) on the run's steps.
    Search { max_lag: f64 },
    /// τ given (s).
    Fixed(f64),
}

/// A pair of the two rated figures (max and A95 pk-pk).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FigurePair<T> {
    pub max_pkpk: T,
    pub a95_pkpk: T,
}

/// The report's `measured`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredComparison {
    pub axis: MeterAxis,
    /// τ: the record's clock at the run's t = 0 (s).
    pub lag_s: f64,
    /// Whether τ was given (`--lag`) rather than found.
    pub lag_fixed: bool,
    /// Normalised cross-correlation with the predicted mean at τ.
    pub correlation: f64,
    /// The ride window on the record's clock (s).
    pub record_window: [f64; 2],
    pub rate_hz: f64,
    /// The measured figures (m/s²), Wd at the record's own step.
    pub figures: RideFigures,
    /// The rated figures' fraction of predicted samples at or below them.
    pub rank: FigurePair<f64>,
    /// Whether the rated figures lie within the prediction's P5–P95.
    pub inside_p5_p95: FigurePair<bool>,
    /// Fraction of the window's steps where the trace is inside the band.
    pub band_fraction: f64,
    /// RMS over the window of (measured − mean) / SD (steps with SD 0 left out).
    pub rms_z: f64,
    /// The trace at every run step the record covers (m/s²; `None` outside it).
    #[serde(skip)]
    pub aligned: Vec<Option<f64>>,
}

impl MeasuredComparison {
    /// The rated measured max and A95 pk-pk (the ones the limit applies to).
    pub fn rated(&self, weighting: RideWeighting) -> FigurePair<f64> {
        rated(weighting, &self.figures)
    }
}

fn rated(weighting: RideWeighting, f: &RideFigures) -> FigurePair<f64> {
    FigurePair {
        max_pkpk: RideQuality::rated(weighting, f),
        a95_pkpk: match weighting {
            RideWeighting::Wd => f.a95_pkpk,
            RideWeighting::None => f.a95_pkpk_unweighted,
        },
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ComparisonError {
    #[error(
        "the ride has no {axis} axis (it has {present}): set measured.axis to the meter axis \
         that is the car's lateral acceleration"
    )]
    NoAxis { axis: &'static str, present: String },
    #[error(
        "the record covers {record} s on its clock; the run's ride window {window} s fits \
         inside it at no lag {within}: {fix}"
    )]
    NotCovered {
        /// `[a, b]`.
        record: String,
        window: String,
        within: String,
        fix: &'static str,
    },
    #[error(
        "the measured {axis} axis holds fewer than two complete half-cycles in the window [{t0}, \
         {t1}] s of its clock"
    )]
    TooFewHalfCycles {
        axis: &'static str,
        t0: String,
        t1: String,
    },
}

/// Compare a record's axis with a prediction.
pub fn compare(
    prediction: &Prediction,
    ride: &MeasuredRide,
    axis: MeterAxis,
    alignment: Alignment,
) -> Result<MeasuredComparison, ComparisonError> {
    let x = ride.axis(axis).ok_or_else(|| ComparisonError::NoAxis {
        axis: axis.name(),
        present: ride
            .axes
            .iter()
            .map(|(a, _)| a.name())
            .collect::<Vec<_>>()
            .join(", "),
    })?;
    let p = prediction;
    let (w0, w1) = (p.t[p.window.0], p.t[p.window.1]);
    let (lag, lag_fixed) = lag_of(p, &ride.t, x, alignment)?;
    let aligned: Vec<Option<f64>> =
        p.t.iter()
            .map(|&t| interpolate(&ride.t, x, t + lag))
            .collect();
    // the lag keeps the window inside the record (to rounding: clamped)
    let (a, b) = (ride.t[0], ride.t[ride.t.len() - 1]);
    let window: Vec<f64> = (p.window.0..=p.window.1)
        .map(|n| interpolate(&ride.t, x, (p.t[n] + lag).clamp(a, b)).unwrap_or(0.0))
        .collect();
    let mean = &p.mean[p.window.0..=p.window.1];
    let correlation = correlation(&window, mean);
    let step = ride.step();
    let record_window = [w0 + lag, w1 + lag];
    let few = || ComparisonError::TooFewHalfCycles {
        axis: axis.name(),
        t0: num(record_window[0]),
        t1: num(record_window[1]),
    };
    let range = window_indices(&ride.t, record_window, step).ok_or_else(few)?;
    let measured = figures(x, step, range).ok_or_else(few)?;
    let value = rated(p.weighting, &measured);
    let rank = FigurePair {
        max_pkpk: rank_of(p.samples, value.max_pkpk, |f| {
            rated(p.weighting, f).max_pkpk
        }),
        a95_pkpk: rank_of(p.samples, value.a95_pkpk, |f| {
            rated(p.weighting, f).a95_pkpk
        }),
    };
    let within = |v: f64, s: &Spread| s.p5 <= v && v <= s.p95;
    let (band_fraction, rms_z) = against_band(p, &window);
    Ok(MeasuredComparison {
        axis,
        lag_s: lag,
        lag_fixed,
        correlation,
        record_window,
        rate_hz: 1.0 / step,
        figures: measured,
        rank,
        inside_p5_p95: FigurePair {
            max_pkpk: within(value.max_pkpk, &p.max_spread),
            a95_pkpk: within(value.a95_pkpk, &p.a95_spread),
        },
        band_fraction,
        rms_z,
        aligned,
    })
}

/// The lag (found or given) and whether it was given; the window must lie
/// inside the record at it.
fn lag_of(
    p: &Prediction,
    t: &[f64],
    x: &[f64],
    alignment: Alignment,
) -> Result<(f64, bool), ComparisonError> {
    let (w0, w1) = (p.t[p.window.0], p.t[p.window.1]);
    let (a, b) = (t[0], t[t.len() - 1]);
    let not_covered = |within: String, fix| ComparisonError::NotCovered {
        record: format!("[{}, {}]", num(a), num(b)),
        window: format!("[{}, {}]", num(w0), num(w1)),
        within,
        fix,
    };
    match alignment {
        Alignment::Fixed(tau) => {
            if !tau.is_finite() || w0 + tau < a || w1 + tau > b {
                return Err(not_covered(
                    format!("= {} s", num(tau)),
                    "give a --lag at which the record covers the window",
                ));
            }
            Ok((tau, true))
        }
        Alignment::Search { max_lag } => best_lag(p, t, x, max_lag)
            .map(|tau| (tau, false))
            .ok_or_else(|| {
                not_covered(
                    format!("within ±{} s", num(max_lag)),
                    "raise measured.max_lag, give --lag, or narrow ride.window",
                )
            }),
    }
}

/// The fraction of the window's steps inside the per-step P5–P95 band,
/// and the RMS of (measured − mean)/SD over the steps with SD > 0.
fn against_band(p: &Prediction, window: &[f64]) -> (f64, f64) {
    let (mut inside, mut z2, mut zn) = (0usize, 0.0, 0usize);
    for (k, n) in (p.window.0..=p.window.1).enumerate() {
        let m = window[k];
        if p.p5[n] <= m && m <= p.p95[n] {
            inside += 1;
        }
        if p.sd[n] > 0.0 {
            let z = (m - p.mean[n]) / p.sd[n];
            z2 += z * z;
            zn += 1;
        }
    }
    let rms = if zn > 0 { (z2 / zn as f64).sqrt() } else { 0.0 };
    (inside as f64 / window.len() as f64, rms)
}

/// Fraction of samples whose figure is at or below `value` (a sample
/// without figures counts as 0, as in the distribution).
pub(crate) fn rank_of(
    samples: &[Option<RideFigures>],
    value: f64,
    pick: impl Fn(&RideFigures) -> f64,
) -> f64 {
    let below = samples
        .iter()
        .filter(|s| pick(&s.unwrap_or_default()) <= value)
        .count();
    below as f64 / samples.len().max(1) as f64
}

/// The record at time `t`, linearly interpolated; `None` outside it.
pub fn interpolate(t: &[f64], x: &[f64], at: f64) -> Option<f64> {
    let (a, b) = (t[0], t[t.len() - 1]);
    if !(a..=b).contains(&at) {
        return None;
    }
    let k = t.partition_point(|&v| v <= at).clamp(1, t.len() - 1);
    let (t0, t1) = (t[k - 1], t[k]);
    let f = if t1 > t0 { (at - t0) / (t1 - t0) } else { 0.0 };
    Some(x[k - 1] + f * (x[k] - x[k - 1]))
}

/// Normalised cross-correlation of two equally long signals (0 when either
/// is constant).
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb).sqrt()
    } else {
        0.0
    }
}

/// The lag on the run's steps (|τ| ≤ max_lag, the window inside the record)
/// with the largest correlation; the record is resampled once at the
/// run's step, so each lag is a shift. Ties go to the smallest |τ|.
fn best_lag(p: &Prediction, t: &[f64], x: &[f64], max_lag: f64) -> Option<f64> {
    let dt = p.dt;
    let (a, b) = (t[0], t[t.len() - 1]);
    let (w0, w1) = (p.t[p.window.0], p.t[p.window.1]);
    let reach = (max_lag / dt + 1e-9).floor() as i64;
    // shifts j: the window [w0, w1] + j·dt inside [a, b]
    let lo = (((a - w0) / dt) - 1e-9).ceil() as i64;
    let hi = (((b - w1) / dt) + 1e-9).floor() as i64;
    let (lo, hi) = (lo.max(-reach), hi.min(reach));
    if lo > hi {
        return None;
    }
    // the record at times (window.0 + j + i)·dt for j in lo..=hi
    let first = p.window.0 as i64 + lo;
    let len = (p.window.1 - p.window.0) as i64 + (hi - lo) + 1;
    let grid: Vec<f64> = (0..len)
        .map(|i| interpolate(t, x, ((first + i) as f64 * dt).clamp(a, b)).unwrap_or(0.0))
        .collect();
    let mean = &p.mean[p.window.0..=p.window.1];
    let width = mean.len();
    let scored: Vec<(i64, f64)> = (lo..=hi)
        .into_par_iter()
        .map(|j| {
            let start = (j - lo) as usize;
            (j, correlation(&grid[start..start + width], mean))
        })
        .collect();
    let best = scored
        .into_iter()
        .fold(None, |best: Option<(i64, f64)>, (j, c)| match best {
            Some((bj, bc)) if bc > c || (bc == c && bj.abs() <= j.abs()) => Some((bj, bc)),
            _ => Some((j, c)),
        })?;
    Some(best.0 as f64 * dt)
}

/// "P71"; below or above every sample said so.
pub(crate) fn percentile_words(rank: f64) -> String {
    if rank <= 0.0 {
        "below every predicted sample (P0)".into()
    } else if rank >= 1.0 {
        "above every predicted sample (P100)".into()
    } else {
        // whole percentiles, and a decimal in the tails where they would say P0 or P100
        let p = 100.0 * rank;
        if (1.0..99.0).contains(&p) {
            format!("at P{:.0}", p.floor())
        } else {
            format!("at P{:.1}", (p * 10.0).floor() / 10.0)
        }
    }
}

impl MeasuredComparison {
    /// The comparison in words, a line each: the alignment, the rated max
    /// and A95 pk-pk against the distribution, the trace against the band.
    pub fn describe(&self, weighting: RideWeighting, max: &Spread, a95: &Spread) -> Vec<String> {
        let mg = |v: f64| format!("{:.1} mg", v / crate::config::MILLI_G);
        let value = self.rated(weighting);
        let name = match weighting {
            RideWeighting::Wd => "Wd",
            RideWeighting::None => "unweighted",
        };
        let inside = |yes: bool| if yes { "inside" } else { "OUTSIDE" };
        let how = if self.lag_fixed {
            "as given".to_string()
        } else {
            format!(
                "found by cross-correlation with the predicted mean, r = {:.3}",
                self.correlation
            )
        };
        vec![
            format!(
                "measured {} axis at {} samples/s, aligned at lag {:.3} s ({how}; a car whose l1 \
                 or l2 differ from their means meets the joints earlier or later, which the \
                 alignment cannot tell from meter lag)",
                self.axis.name(),
                num(self.rate_hz.round()),
                self.lag_s
            ),
            format!(
                "the measured ride, {} ({name} max pk-pk), lies {} of the prediction: {} its \
                 P5–P95 {}–{}",
                mg(value.max_pkpk),
                percentile_words(self.rank.max_pkpk),
                inside(self.inside_p5_p95.max_pkpk),
                mg(max.p5),
                mg(max.p95)
            ),
            format!(
                "its A95 pk-pk, {}, lies {}: {} P5–P95 {}–{}",
                mg(value.a95_pkpk),
                percentile_words(self.rank.a95_pkpk),
                inside(self.inside_p5_p95.a95_pkpk),
                mg(a95.p5),
                mg(a95.p95)
            ),
            format!(
                "the measured trace lies inside the per-step P5–P95 band at {:.1} % of the window's \
                 steps; RMS of (measured − mean)/SD {:.2}",
                100.0 * self.band_fraction,
                self.rms_z
            ),
        ]
    }
}
