//! Rating a record by the ride figures of docs/model.md §12: the window
//! (given, the constant-speed region found from the vertical axis, or the
//! whole record), Wd discretised at the record's own step and run over the
//! whole record from rest, and each horizontal axis's weighted and
//! unweighted max and A95 peak-to-peak; the vertical axis unweighted.

use super::{MeasuredRide, MeterAxis};
use crate::signal::{Filter, PeakToPeak, peak_to_peak};
use crate::stochastic::ride::RideFigures;
use crate::text::num;
use serde::Serialize;

/// Width of the centred moving average the vertical acceleration is
/// smoothed with before its ramps are looked for (s): wide enough to take
/// a meter's noise down sevenfold at 512 samples/s, narrow beside a ramp.
pub(crate) const SMOOTHING_S: f64 = 0.1;
/// Smallest smoothed vertical acceleration taken as a ramp (m/s²): lifts
/// accelerate at 0.3–1.5 m/s²; below 0.1 it is vibration or drift.
pub(crate) const SMALLEST_RAMP: f64 = 0.1;
/// Rates below which a rating warns that Wd's 100 Hz band limit lies above
/// a third of the Nyquist frequency: from 300 samples/s up, the distortion
/// is confined to above 50 Hz, where Wd has fallen below 0.04.
pub(crate) const WD_FAITHFUL_RATE_HZ: f64 = 300.0;

/// How the window was chosen.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum WindowRule {
    /// `--window [t0, t1]` (or a run file's own `ride.window`).
    Given,
    /// The constant-speed region between the ramps found in z.
    Cruise {
        /// Ends of the starting and stopping ramps found (s; absent when
        /// the record holds only one of them).
        ramp_end: Option<f64>,
        ramp_start: Option<f64>,
    },
    /// The whole record (no z, or no ramp in it).
    Whole { reason: String },
}

impl WindowRule {
    pub fn describe(&self) -> String {
        match self {
            WindowRule::Given => "as given".into(),
            WindowRule::Cruise {
                ramp_end,
                ramp_start,
            } => {
                let end = ramp_end.map(|t| format!("the starting ramp ends at {} s", short(t)));
                let start =
                    ramp_start.map(|t| format!("the stopping ramp starts at {} s", short(t)));
                format!(
                    "constant speed found from z: {}",
                    end.into_iter().chain(start).collect::<Vec<_>>().join(", ")
                )
            }
            WindowRule::Whole { reason } => format!("the whole record: {reason}"),
        }
    }
}

fn short(t: f64) -> String {
    format!("{t:.3}")
}

/// One axis's figures (m/s²). The vertical axis is unweighted: its
/// weighted fields repeat the unweighted ones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisRating {
    pub axis: MeterAxis,
    pub weighted: bool,
    pub figures: RideFigures,
    /// Peak-to-peak values in the window (weighted, for a horizontal axis).
    pub values: usize,
}

/// A record's rating.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rating {
    pub window: [f64; 2],
    pub window_rule: WindowRule,
    pub rate_hz: f64,
    pub axes: Vec<AxisRating>,
    pub warnings: Vec<RatingWarning>,
}

/// What a rating warns of.
#[derive(Debug, Clone, PartialEq)]
pub enum RatingWarning {
    /// A window found (not given) holds too few half-cycles of one
    /// signal; its figures are 0.
    TooFewHalfCycles(RatingError),
    /// The meter samples too slowly for Wd to be faithful to 100 Hz.
    SlowMeter { rate_hz: f64 },
}

impl std::fmt::Display for RatingWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RatingWarning::TooFewHalfCycles(few) => write!(f, "{few} (its figures are 0)"),
            RatingWarning::SlowMeter { rate_hz } => write!(
                f,
                "at {} samples/s, Wd's 100 Hz band limit lies above a third of the Nyquist \
                 frequency ({} Hz): the weighting is distorted above about {} Hz; a meter at 300 \
                 samples/s or more rates faithfully",
                num(rate_hz.round()),
                num((rate_hz / 2.0).round()),
                num((rate_hz / 6.0).floor())
            ),
        }
    }
}

crate::text::serialize_as_text!(RatingWarning);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RatingError {
    #[error(
        "the window [{t0}, {t1}] s lies outside the record, which covers [{a}, {b}] s; give a \
         --window inside it"
    )]
    Outside {
        t0: String,
        t1: String,
        a: String,
        b: String,
    },
    #[error(
        "axis {axis}: the window [{t0}, {t1}] s holds fewer than two complete half-cycles of the \
         {signal} acceleration; widen --window"
    )]
    TooFewHalfCycles {
        axis: &'static str,
        signal: &'static str,
        t0: String,
        t1: String,
    },
}

/// Indices of the samples inside `[t0, t1]` (with slack of 1e-9 step).
pub fn window_indices(t: &[f64], window: [f64; 2], step: f64) -> Option<(usize, usize)> {
    let slack = 1e-9 * step;
    let first = t.partition_point(|&x| x < window[0] - slack);
    let end = t.partition_point(|&x| x <= window[1] + slack);
    (end > first).then(|| (first, end - 1))
}

/// Figures of one signal over a window, Wd run over the whole signal from
/// rest at step `step`; `None` with fewer than two complete half-cycles of
/// either signal.
pub fn figures(x: &[f64], step: f64, range: (usize, usize)) -> Option<RideFigures> {
    let weighted = Filter::wd(step).apply(x);
    let w = peak_to_peak(&weighted[range.0..=range.1])?;
    let u = peak_to_peak(&x[range.0..=range.1])?;
    Some(RideFigures::of(&w, &u))
}

/// Rate a record over `window` (or the cruise found from z, or all of it).
/// `step` is the sampling step the weighting is discretised at (the
/// record's median step unless the caller knows it exactly). A signal
/// with fewer than two complete half-cycles in the window is an error when
/// `strict` (the user gave the window), else figures 0 and a warning (as a
/// run's own ride block has them).
pub fn rate(
    ride: &MeasuredRide,
    window: Option<[f64; 2]>,
    step: f64,
    strict: bool,
) -> Result<Rating, RatingError> {
    let (first_t, last_t) = (ride.t[0], *ride.t.last().expect("a record has samples"));
    let (window, window_rule) = choose_window(ride, window, step);
    let outside = || RatingError::Outside {
        t0: num(window[0]),
        t1: num(window[1]),
        a: num(first_t),
        b: num(last_t),
    };
    let range = window_indices(&ride.t, window, step).ok_or_else(outside)?;
    let mut axes = Vec::new();
    let mut warnings = Vec::new();
    let weighting = Filter::wd(step);
    for (axis, x) in &ride.axes {
        let few = |signal| RatingError::TooFewHalfCycles {
            axis: axis.name(),
            signal,
            t0: num(window[0]),
            t1: num(window[1]),
        };
        let mut figure = |x: &[f64], signal: &'static str| match peak_to_peak(&x[range.0..=range.1])
        {
            Some(p) => Ok(p),
            None if strict => Err(few(signal)),
            None => {
                warnings.push(RatingWarning::TooFewHalfCycles(few(signal)));
                Ok(PeakToPeak {
                    max: 0.0,
                    a95: 0.0,
                    values: 0,
                })
            }
        };
        let unweighted = figure(x, "unweighted")?;
        let rating = if axis.is_horizontal() {
            let weighted = figure(&weighting.apply(x), "Wd-weighted")?;
            AxisRating {
                axis: *axis,
                weighted: true,
                figures: RideFigures::of(&weighted, &unweighted),
                values: weighted.values,
            }
        } else {
            AxisRating {
                axis: *axis,
                weighted: false,
                figures: RideFigures::of(&unweighted, &unweighted),
                values: unweighted.values,
            }
        };
        axes.push(rating);
    }
    let rate_hz = 1.0 / step;
    if rate_hz < WD_FAITHFUL_RATE_HZ && ride.axes.iter().any(|(a, _)| a.is_horizontal()) {
        warnings.push(RatingWarning::SlowMeter { rate_hz });
    }
    Ok(Rating {
        window,
        window_rule,
        rate_hz,
        axes,
        warnings,
    })
}

/// The window given, or the cruise found from z, or the whole record.
fn choose_window(
    ride: &MeasuredRide,
    window: Option<[f64; 2]>,
    step: f64,
) -> ([f64; 2], WindowRule) {
    match window {
        Some(w) => (w, WindowRule::Given),
        None => match ride.axis(MeterAxis::Z) {
            Some(z) => cruise(&ride.t, z, step),
            None => (
                [ride.t[0], ride.t[ride.t.len() - 1]],
                WindowRule::Whole {
                    reason: "no z axis to find the constant-speed region from".into(),
                },
            ),
        },
    }
}

/// The constant-speed region of a trip from its vertical acceleration
/// (docs/measured.md): z less its median (the level at rest and at
/// constant speed, most of a trip), smoothed over `SMOOTHING_S`; the
/// ramps are the stretches beyond half the largest |smoothed z| when that
/// is at least `SMALLEST_RAMP`; a ramp ends (starts) where the straight
/// line through its edge's 80 % and 20 % crossings reaches zero.
pub fn cruise(t: &[f64], z: &[f64], step: f64) -> ([f64; 2], WindowRule) {
    let whole = |reason: &str| {
        (
            [t[0], t[t.len() - 1]],
            WindowRule::Whole {
                reason: reason.into(),
            },
        )
    };
    let mut sorted = z.to_vec();
    let mid = sorted.len() / 2;
    let (_, level, _) = sorted.select_nth_unstable_by(mid, f64::total_cmp);
    let level = *level;
    let half = ((SMOOTHING_S / step / 2.0).round() as usize).clamp(1, t.len());
    let s = moving_average(&z.iter().map(|v| v - level).collect::<Vec<_>>(), half);
    let peak = s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak < SMALLEST_RAMP {
        return whole("z shows no ramp, so constant speed throughout");
    }
    let runs = runs_beyond(&s, 0.5 * peak);
    let (first, last) = (runs[0], runs[runs.len() - 1]);
    let centre = t.len() / 2;
    let ramp_end = (runs.len() > 1 || first.1 < centre).then(|| falling_edge_end(t, &s, first));
    let ramp_start = (runs.len() > 1 || first.0 >= centre).then(|| rising_edge_start(t, &s, last));
    let a = ramp_end.unwrap_or(t[0]).max(t[0]);
    let b = ramp_start.unwrap_or(t[t.len() - 1]).min(t[t.len() - 1]);
    if b - a < 2.0 * step {
        return whole("the ramps found in z leave no constant-speed region");
    }
    (
        [a, b],
        WindowRule::Cruise {
            ramp_end,
            ramp_start,
        },
    )
}

/// Centred moving average over 2·half + 1 samples (fewer at the ends).
fn moving_average(x: &[f64], half: usize) -> Vec<f64> {
    let mut prefix = Vec::with_capacity(x.len() + 1);
    prefix.push(0.0);
    for v in x {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + v);
    }
    (0..x.len())
        .map(|i| {
            let (a, b) = (
                i.saturating_sub(half),
                i.saturating_add(half + 1).min(x.len()),
            );
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// Maximal runs `(first, last)` of samples with |s| > threshold.
fn runs_beyond(s: &[f64], threshold: f64) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, v) in s.iter().enumerate() {
        match (v.abs() > threshold, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                runs.push((a, i - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        runs.push((a, s.len() - 1));
    }
    runs
}

/// Where |s| first falls to `level` after index `from` (forwards) or before
/// it (backwards), interpolated in time.
fn crossing(t: &[f64], s: &[f64], from: usize, level: f64, forwards: bool) -> f64 {
    let indices: Box<dyn Iterator<Item = usize>> = if forwards {
        Box::new(from..s.len() - 1)
    } else {
        Box::new((1..=from).rev())
    };
    for i in indices {
        let j = if forwards { i + 1 } else { i - 1 };
        let (a, b) = (s[i].abs(), s[j].abs());
        if a > level && b <= level {
            return t[i] + (t[j] - t[i]) * (a - level) / (a - b);
        }
    }
    if forwards { t[s.len() - 1] } else { t[0] }
}

/// The end of a ramp whose stretch beyond half its plateau is `run`.
fn falling_edge_end(t: &[f64], s: &[f64], run: (usize, usize)) -> f64 {
    let plateau = s[run.0..=run.1].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let last_high = (run.0..=run.1)
        .rev()
        .find(|&i| s[i].abs() > 0.8 * plateau)
        .unwrap_or(run.1);
    let t80 = crossing(t, s, last_high, 0.8 * plateau, true);
    let t20 = crossing(t, s, run.1, 0.2 * plateau, true);
    t20 + (t20 - t80) / 3.0
}

/// The start of a ramp whose stretch beyond half its plateau is `run`.
fn rising_edge_start(t: &[f64], s: &[f64], run: (usize, usize)) -> f64 {
    let plateau = s[run.0..=run.1].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let first_high = (run.0..=run.1)
        .find(|&i| s[i].abs() > 0.8 * plateau)
        .unwrap_or(run.0);
    let t80 = crossing(t, s, first_high, 0.8 * plateau, false);
    let t20 = crossing(t, s, run.0, 0.2 * plateau, false);
    t20 - (t80 - t20) / 3.0
}

/// The sample indices of the two peaks whose sum is the max peak-to-peak
/// of `x` (the half-cycle rules of docs/model.md §12: a sample exactly 0
/// joins the half-cycle before it; only complete half-cycles count), or
/// `None` with fewer than two complete half-cycles. The first such pair
/// when several are equal.
pub fn max_pkpk_pair(x: &[f64]) -> Option<(usize, usize)> {
    let mut sign = 0i8;
    // start index of each half-cycle after a sign change
    let mut starts = Vec::new();
    for (i, &v) in x.iter().enumerate() {
        let s = if v > 0.0 {
            1
        } else if v < 0.0 {
            -1
        } else {
            sign
        };
        if sign != 0 && s != sign {
            starts.push(i);
        }
        if s != 0 {
            sign = s;
        }
    }
    let peaks: Vec<usize> = starts
        .windows(2)
        .map(|w| {
            (w[0]..w[1])
                .max_by(|&a, &b| x[a].abs().total_cmp(&x[b].abs()).then(b.cmp(&a)))
                .expect("a half-cycle has samples")
        })
        .collect();
    peaks
        .windows(2)
        .map(|w| (w[0], w[1]))
        .fold(None, |best: Option<(usize, usize)>, (a, b)| match best {
            Some((p, q)) if x[p].abs() + x[q].abs() >= x[a].abs() + x[b].abs() => Some((p, q)),
            _ => Some((a, b)),
        })
}
