//! Ride-quality figures of the stochastic response (docs/model.md §12):
//! the half-cycle peak-to-peak figures at the mean parameters and their
//! distribution over the random parameters — sampled on the expansion (the
//! surrogate, surrogate.rs: each coefficient trace filtered once, samples as
//! one matrix product per block), or integrated sample by sample where the surrogate
//! does not hold the randomness (process mode, Monte Carlo) — with the
//! probability of exceeding the contract's limit and the per-step P5–P95
//! band of the acceleration. The figures' Sobol indices come from the same
//! samples (figure_sobol.rs).

pub use super::histogram::{HISTOGRAM_BINS, Histogram};
use crate::config::{MILLI_G, RideWeighting, Scenario};
use crate::model::batch::LaneGroup;
use crate::signal::{
    Filter, PeakToPeak, Spread, half_cycle_peaks_lanes, peak_to_peak_of_peaks, peak_to_peak_with,
    wilson_interval,
};
use serde::{Deserialize, Serialize};

/// Samples whose traces give the per-step P5–P95 band (a per-step
/// selection over all 10⁴ samples would cost more than the figures).
pub const BAND_SAMPLES: usize = 1000;
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RideError {
    #[error(
        "ride.window [{t0}, {t1}] s holds {found} of the {signal} \
         acceleration at the mean parameters; a peak-to-peak value needs two: widen ride.window"
    )]
    NoHalfCycles {
        t0: String,
        t1: String,
        /// "1 complete half-cycle", "0 complete half-cycles".
        found: String,
        signal: &'static str,
    },
}

/// The four figures of one acceleration history (m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RideFigures {
    /// Max peak-to-peak of the weighted acceleration (= unweighted with
    /// `ride.weighting = none`).
    pub max_pkpk: f64,
    pub a95_pkpk: f64,
    pub max_pkpk_unweighted: f64,
    pub a95_pkpk_unweighted: f64,
}

impl RideFigures {
    /// The figures of a history from the peak-to-peak figures of its
    /// weighted and unweighted signals.
    pub fn of(weighted: &PeakToPeak, unweighted: &PeakToPeak) -> Self {
        Self {
            max_pkpk: weighted.max,
            a95_pkpk: weighted.a95,
            max_pkpk_unweighted: unweighted.max,
            a95_pkpk_unweighted: unweighted.a95,
        }
    }

    /// The figures from the half-cycle peaks of the weighted and unweighted
    /// signals (`values` is scratch), or `None` with fewer than two
    /// complete half-cycles in either.
    pub(super) fn of_peaks(
        weighted: &[f64],
        unweighted: &[f64],
        values: &mut Vec<f64>,
    ) -> Option<Self> {
        let w = peak_to_peak_of_peaks(weighted, values)?;
        let u = peak_to_peak_of_peaks(unweighted, values)?;
        Some(Self::of(&w, &u))
    }
}

/// Where a distribution of ride figures came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RideSource {
    /// Samples of the expansion.
    Surrogate,
    /// Process mode: car parameters and rail noise drawn together, each
    /// sample integrated.
    JointSampling,
    /// The run's Monte Carlo samples.
    Montecarlo,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RideDistribution {
    pub source: RideSource,
    pub samples: usize,
    /// Samples with fewer than two complete half-cycles (figures 0).
    pub samples_without_peaks: usize,
    pub max_pkpk: Spread,
    pub a95_pkpk: Spread,
    pub max_pkpk_unweighted: Spread,
    pub a95_pkpk_unweighted: Spread,
    /// Histogram of the rated max pk-pk (the one the limit applies to).
    pub histogram: Histogram,
    /// How the samples were counted (the surrogate's and the joint
    /// samples'; a Monte Carlo run has its own count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling: Option<super::sampling::Sampling>,
}

/// P(rated max pk-pk > limit) with its 95 % Wilson interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Exceedance {
    pub probability: f64,
    pub ci95: [f64; 2],
    pub exceeding: usize,
}

/// A distribution with its exceedance (the Monte Carlo check).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampledRide {
    #[serde(flatten)]
    pub distribution: RideDistribution,
    pub exceedance: Exceedance,
}

/// Terms of the expansion the surrogate samples (all but the highest
/// degrees of bases above 64 terms) and the variance share they hold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurrogateInfo {
    pub terms: usize,
    pub variance_share: f64,
}

/// Everything the run says about its ride (the report's `ride`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RideQuality {
    pub weighting: RideWeighting,
    /// `[t0, t1]` (s).
    pub window: [f64; 2],
    pub limit_mg: f64,
    pub at_mean_parameters: RideFigures,
    pub distribution: RideDistribution,
    pub exceedance: Exceedance,
    pub montecarlo: Option<SampledRide>,
    pub surrogate: SurrogateInfo,
    /// Samples behind `response.p5` / `response.p95`.
    pub band_samples: usize,
    pub warnings: Vec<RideWarning>,
}

/// What the ride verdict warns of.
#[derive(Debug, Clone, PartialEq)]
pub enum RideWarning {
    /// The default window holds too few half-cycles for a figure (a
    /// window the user gave is an error instead); the figures are 0.
    ShortWindow(RideError),
    /// Wd's 100 Hz band limit lies above a third of the Nyquist frequency
    /// of `solver.dt`.
    WeightingNearNyquist { dt: f64 },
    /// The surrogate samples `terms` of the expansion's `basis_terms`,
    /// holding `share` of the variance in the window.
    SurrogateShare {
        terms: usize,
        basis_terms: usize,
        share: f64,
    },
}

impl std::fmt::Display for RideWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RideWarning::ShortWindow(error) => write!(f, "{error} (the figures are 0)"),
            RideWarning::WeightingNearNyquist { dt } => {
                let nyquist = 0.5 / dt;
                write!(
                    f,
                    "Wd's 100 Hz band limit lies above a third of the Nyquist frequency ({} Hz at \
                     solver.dt = {} s): the weighting is distorted above about {} Hz; lower solver.dt",
                    crate::text::num(nyquist),
                    crate::text::num(*dt),
                    crate::text::num((nyquist / 3.0).floor())
                )
            }
            RideWarning::SurrogateShare {
                terms,
                basis_terms,
                share,
            } => write!(
                f,
                "the surrogate samples {terms} of the expansion's {basis_terms} terms, which hold \
                 {:.2} % of the variance in the window",
                100.0 * share
            ),
        }
    }
}

crate::text::serialize_as_text!(RideWarning);

impl RideQuality {
    /// The figure a limit applies to, of a set of figures.
    pub fn rated(weighting: RideWeighting, f: &RideFigures) -> f64 {
        match weighting {
            RideWeighting::Wd => f.max_pkpk,
            RideWeighting::None => f.max_pkpk_unweighted,
        }
    }
}

/// The weighting filter and the window of a scenario.
#[derive(Debug, Clone)]
pub struct RideContext {
    pub filter: Filter,
    /// First and last step of the window (inclusive).
    pub first: usize,
    pub last: usize,
    pub window: [f64; 2],
    pub weighting: RideWeighting,
    /// The limit in m/s².
    pub limit: f64,
    /// Whether the user gave the window (`ride.window = [t0, t1]`).
    pub explicit_window: bool,
}

impl RideContext {
    pub fn of(s: &Scenario) -> Self {
        let dt = s.solver.dt;
        let window = s.ride_window();
        let steps = s.steps();
        // the steps inside [t0, t1], with rounding slack of 1e-9 of a step
        let first = ((window[0] / dt) - 1e-9).ceil().max(0.0) as usize;
        let last = (((window[1] / dt) + 1e-9).floor() as usize).min(steps);
        Self {
            // the weighted figures are reported whatever `weighting` says;
            // it only chooses the one the limit applies to
            filter: Filter::wd(dt),
            first,
            last: last.max(first),
            window,
            weighting: s.ride.weighting,
            limit: s.ride.limit_mg * MILLI_G,
            explicit_window: matches!(s.ride.window, crate::config::RideWindow::Span(_)),
        }
    }

    fn slice<'a, T>(&self, x: &'a [T]) -> &'a [T] {
        &x[self.first..=self.last]
    }

    /// Figures of one full unweighted history (filtered here from t = 0).
    pub fn figures(&self, accel: &[f64], scratch: &mut Scratch) -> Option<RideFigures> {
        let weighted = self.filter.apply(accel);
        self.figures_of(self.slice(accel), self.slice(&weighted), scratch)
    }

    /// Figures of every car of lane-layout groups whose filtered histories
    /// are the Wd-weighted ones (`model::batch::observation_groups` with
    /// this context's filter), in car order: bit-identical to
    /// [`RideContext::figures`] of each acceleration.
    pub fn figures_groups(&self, groups: &[LaneGroup]) -> Vec<Option<RideFigures>> {
        let mut values = Vec::new();
        let mut out = Vec::with_capacity(groups.iter().map(|g| g.cars).sum());
        for g in groups {
            let weighted = half_cycle_peaks_lanes(self.slice(&g.filtered));
            let raw = half_cycle_peaks_lanes(self.slice(&g.accel));
            out.extend(
                (0..g.cars).map(|s| RideFigures::of_peaks(&weighted[s], &raw[s], &mut values)),
            );
        }
        out
    }

    /// Figures of window slices already weighted.
    fn figures_of(&self, raw: &[f64], weighted: &[f64], s: &mut Scratch) -> Option<RideFigures> {
        let w = peak_to_peak_with(weighted, &mut s.peaks, &mut s.values)?;
        let u = peak_to_peak_with(raw, &mut s.peaks, &mut s.values)?;
        Some(RideFigures::of(&w, &u))
    }

    /// Figures at the mean parameters. When the window holds too few
    /// half-cycles of a signal that is not identically zero there, an error
    /// for a window the user gave, a warning (and zero figures) for the
    /// default one, so a short run still runs.
    pub fn at_mean(&self, accel: &[f64]) -> Result<(RideFigures, Option<RideWarning>), RideError> {
        let weighted = self.filter.apply(accel);
        let mut short = None;
        let mut s = Scratch::default();
        let mut figures = [PeakToPeak {
            max: 0.0,
            a95: 0.0,
            values: 0,
        }; 2];
        for (k, (signal, x)) in [
            ("Wd-weighted", self.slice(&weighted)),
            ("unweighted", self.slice(accel)),
        ]
        .into_iter()
        .enumerate()
        {
            match peak_to_peak_with(x, &mut s.peaks, &mut s.values) {
                Some(pp) => figures[k] = pp,
                // a signal identically 0 has figures 0 and nothing to say
                None if x.iter().all(|v| *v == 0.0) => {}
                None => {
                    let error = RideError::NoHalfCycles {
                        t0: crate::text::num(self.window[0]),
                        t1: crate::text::num(self.window[1]),
                        found: crate::text::plural(
                            s.peaks.len(),
                            "complete half-cycle",
                            "complete half-cycles",
                        ),
                        signal,
                    };
                    if self.explicit_window {
                        return Err(error);
                    }
                    short.get_or_insert(RideWarning::ShortWindow(error));
                }
            }
        }
        let [w, u] = figures;
        Ok((RideFigures::of(&w, &u), short))
    }

    /// The distribution and exceedance of per-sample figures.
    pub(crate) fn summarise(
        &self,
        source: RideSource,
        samples: &[Option<RideFigures>],
    ) -> SampledRide {
        let without = samples.iter().filter(|f| f.is_none()).count();
        let figures: Vec<RideFigures> = samples.iter().map(|f| f.unwrap_or_default()).collect();
        let spread = |pick: fn(&RideFigures) -> f64| {
            let mut v: Vec<f64> = figures.iter().map(pick).collect();
            Spread::of(&mut v)
        };
        let rated: Vec<f64> = figures
            .iter()
            .map(|f| RideQuality::rated(self.weighting, f))
            .collect();
        let exceeding = rated.iter().filter(|&&v| v > self.limit).count();
        SampledRide {
            distribution: RideDistribution {
                source,
                samples: samples.len(),
                samples_without_peaks: without,
                max_pkpk: spread(|f| f.max_pkpk),
                a95_pkpk: spread(|f| f.a95_pkpk),
                max_pkpk_unweighted: spread(|f| f.max_pkpk_unweighted),
                a95_pkpk_unweighted: spread(|f| f.a95_pkpk_unweighted),
                histogram: Histogram::of(&rated, HISTOGRAM_BINS),
                sampling: None,
            },
            exceedance: Exceedance {
                probability: exceeding as f64 / samples.len().max(1) as f64,
                ci95: wilson_interval(exceeding, samples.len()),
                exceeding,
            },
        }
    }
}

/// Reusable buffers of the peak-to-peak scan.
#[derive(Debug, Default)]
pub struct Scratch {
    peaks: Vec<f64>,
    values: Vec<f64>,
}
