//! Ride-quality figures of the stochastic response (docs/model.md §12):
//! the half-cycle peak-to-peak figures at the mean parameters and their
//! distribution over the random parameters — sampled on the expansion (the
//! surrogate: each coefficient trace filtered once, samples as one matrix
//! product per block), or integrated sample by sample where the surrogate
//! does not hold the randomness (process mode, Monte Carlo) — with the
//! probability of exceeding the contract's limit and the per-step P5–P95
//! band of the acceleration. The figures' Sobol indices come from the same
//! samples (figure_sobol.rs).

use super::band::StepRanks;
use super::basis::{Basis, RandomVariable};
pub use super::histogram::{HISTOGRAM_BINS, Histogram};
use super::solve::PceResponse;
use crate::config::{MILLI_G, RideWeighting, Scenario};
use crate::model::batch::LaneGroup;
use crate::random::Purpose;
use crate::signal::{
    Filter, HalfCycleScan, PeakToPeak, Spread, half_cycle_peaks_lanes, peak_to_peak_of_peaks,
    peak_to_peak_with, wilson_interval,
};
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Samples whose traces give the per-step P5–P95 band (a per-step
/// selection over all 10⁴ samples would cost more than the figures).
pub const BAND_SAMPLES: usize = 1000;
/// Surrogate samples evaluated together: matrixmultiply packs a time chunk
/// of the coefficient traces on every product, so 64 samples a product pack
/// it a quarter as often as 16 did (the packing was over a quarter of the
/// products' time).
const BLOCK: usize = 64;
/// Width of the blocks the last, partial `BLOCK` is split into: the width
/// the figures were always evaluated in (see `blocks`).
const TAIL_BLOCK: usize = 16;
/// Time steps per matrix product (a 64-sample chunk is 256 KiB: it stays
/// in the core's L2 while it is scanned).
const TIME_CHUNK: usize = 512;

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
    fn of_peaks(weighted: &[f64], unweighted: &[f64], values: &mut Vec<f64>) -> Option<Self> {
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub warnings: Vec<String>,
}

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
    pub fn at_mean(&self, accel: &[f64]) -> Result<(RideFigures, Option<String>), RideError> {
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
                    short.get_or_insert(format!("{error} (the figures are 0)"));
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

/// The expansion as a sampler: its kept coefficient traces, unweighted and
/// weighted, in the window; and all steps for the band.
pub struct Surrogate<'a> {
    basis: &'a Basis,
    variables: &'a [RandomVariable],
    /// Basis positions sampled, the mean term first.
    kept: Vec<usize>,
    /// K × steps: column n holds the kept coefficients of step n.
    coefficients: DMatrix<f64>,
    /// Window steps × K, column k the coefficient trace k.
    raw: DMatrix<f64>,
    weighted: DMatrix<f64>,
    pub info: SurrogateInfo,
}

impl<'a> Surrogate<'a> {
    pub fn new(
        ctx: &RideContext,
        basis: &'a Basis,
        variables: &'a [RandomVariable],
        pce: &'a PceResponse,
    ) -> Self {
        let (available, traces) = pce.sampled();
        let steps = pce.steps();
        let window = ctx.first..=ctx.last;
        let variance: f64 = window.clone().map(|n| pce.accel.sd[n].powi(2)).sum();
        let rows = super::recorded::select_terms(traces, available, window.clone(), variance);
        let kept: Vec<usize> = rows.iter().map(|&j| available[j]).collect();
        let coefficients = if rows.len() == available.len() {
            DMatrix::from_column_slice(available.len(), steps, traces)
        } else {
            // the chosen rows only: every term's history can be 10⁸ numbers
            let width = available.len();
            DMatrix::from_fn(rows.len(), steps, |i, n| traces[n * width + rows[i]])
        };
        let k = kept.len();
        let width = ctx.last - ctx.first + 1;
        let raw = coefficients.columns(ctx.first, width).transpose();
        let mut weighted = DMatrix::zeros(width, k);
        for j in 0..k {
            let trace: Vec<f64> = coefficients.row(j).iter().copied().collect();
            let filtered = ctx.filter.apply(&trace);
            weighted
                .column_mut(j)
                .copy_from_slice(&filtered[ctx.first..=ctx.last]);
        }
        let held: f64 = (0..k)
            .filter(|&j| kept[j] != 0)
            .map(|j| {
                window
                    .clone()
                    .map(|n| coefficients[(j, n)].powi(2))
                    .sum::<f64>()
            })
            .sum();
        Self {
            basis,
            variables,
            kept,
            coefficients,
            raw,
            weighted,
            info: SurrogateInfo {
                terms: k,
                variance_share: if variance > 0.0 {
                    (held / variance).min(1.0)
                } else {
                    1.0
                },
            },
        }
    }

    /// The kept basis functions at ξ.
    fn psi(&self, xi: &[f64]) -> Vec<f64> {
        self.basis.evaluate_terms(xi, &self.kept)
    }

    /// Standard variables of sample `i` of `purpose`.
    pub fn draw(&self, purpose: Purpose, seed: u64, i: usize) -> Vec<f64> {
        let mut rng = crate::random::stream(purpose, seed, i as u64);
        self.variables
            .iter()
            .map(|v| v.family.sample(&mut rng))
            .collect()
    }

    /// The ride distribution's standard variables of samples `range`
    /// (`ride.seed`'s own streams, one a sample).
    pub(crate) fn ride_points(&self, seed: u64, range: std::ops::Range<usize>) -> Vec<Vec<f64>> {
        range
            .map(|i| self.draw(Purpose::RideParameters, seed, i))
            .collect()
    }

    /// K × n matrix of ψ at the given points.
    fn psi_matrix(&self, points: &[Vec<f64>]) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.kept.len(), points.len());
        for (j, xi) in points.iter().enumerate() {
            m.column_mut(j).copy_from_slice(&self.psi(xi));
        }
        m
    }

    /// Figures of the surrogate at each point, in order. Blocks of a fixed
    /// size make the result independent of the thread count; each block is
    /// produced a time chunk at a time so its traces stay in cache while
    /// they are scanned.
    pub fn figures(&self, points: &[Vec<f64>]) -> Vec<Option<RideFigures>> {
        blocks(points)
            .flat_map_iter(|block| {
                let [raw, weighted] = self.scan(&[&self.raw, &self.weighted], block);
                let mut values = Vec::new();
                raw.iter()
                    .zip(&weighted)
                    .map(|(u, w)| RideFigures::of_peaks(&w.peaks, &u.peaks, &mut values))
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// The half-cycle scans of each signal (window × K coefficient
    /// matrices) at the block's points.
    fn scan<const S: usize>(
        &self,
        signals: &[&DMatrix<f64>; S],
        block: &[Vec<f64>],
    ) -> [Vec<HalfCycleScan>; S] {
        let psi = self.psi_matrix(block);
        let rows = self.raw.nrows();
        let mut scans: [Vec<HalfCycleScan>; S] =
            std::array::from_fn(|_| vec![HalfCycleScan::default(); block.len()]);
        let mut y = DMatrix::zeros(TIME_CHUNK.min(rows), block.len());
        for c0 in (0..rows).step_by(TIME_CHUNK) {
            let len = TIME_CHUNK.min(rows - c0);
            if y.nrows() != len {
                y = DMatrix::zeros(len, block.len());
            }
            for (signal, scans) in signals.iter().zip(scans.iter_mut()) {
                y.gemm(1.0, &signal.rows(c0, len), &psi, 0.0);
                for (j, scan) in scans.iter_mut().enumerate() {
                    scan.feed(y.column(j).as_slice());
                }
            }
        }
        scans
    }

    /// Per-step nearest-rank P5 and P95 of the surrogate at `points`.
    pub fn band(&self, points: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
        let psi = self.psi_matrix(points).transpose();
        let steps = self.coefficients.ncols();
        let chunks: Vec<(Vec<f64>, Vec<f64>)> = (0..steps)
            .into_par_iter()
            .step_by(256)
            .map(|c0| {
                let len = 256.min(steps - c0);
                let y = &psi * self.coefficients.columns(c0, len);
                let mut ranks = StepRanks::default();
                (0..len)
                    .map(|j| {
                        let [a, b] = ranks.next(y.column(j).as_slice());
                        (a, b)
                    })
                    .unzip()
            })
            .collect();
        let (mut p5, mut p95) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
        for (lo, hi) in chunks {
            p5.extend(lo);
            p95.extend(hi);
        }
        (p5, p95)
    }
}

/// The points in blocks of `BLOCK`, then what is left in blocks of
/// `TAIL_BLOCK`. nalgebra's product rounds a sample's trace the same way in
/// any block wider than five samples (matrixmultiply's fused kernel) and
/// another way in a narrower one (its own loop, unfused). Splitting the
/// rest 16 wide, as every block was before, leaves the narrow tail where it
/// was, so every trace keeps its bits.
fn blocks(points: &[Vec<f64>]) -> impl IndexedParallelIterator<Item = &[Vec<f64>]> {
    let full = points.len() / BLOCK * BLOCK;
    points[..full]
        .par_chunks(BLOCK)
        .chain(points[full..].par_chunks(TAIL_BLOCK))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values of mixed sign spanning six decades, so that a product's
    /// terms round differently fused and unfused.
    fn values(len: usize, seed: u64) -> Vec<f64> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let unit = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
                unit * 10f64.powi((i % 7) as i32 - 3)
            })
            .collect()
    }

    #[test]
    fn a_wide_block_rounds_each_sample_as_a_sixteen_wide_one() {
        let (rows, k) = (TIME_CHUNK, 16);
        let signal = DMatrix::from_vec(rows, k, values(rows * k, 1));
        let psi = DMatrix::from_vec(k, BLOCK, values(k * BLOCK, 2));
        let wide = &signal * &psi;
        for c0 in (0..BLOCK).step_by(TAIL_BLOCK) {
            let narrow = &signal * psi.columns(c0, TAIL_BLOCK);
            let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let part = wide
                .columns(c0, TAIL_BLOCK)
                .iter()
                .copied()
                .collect::<Vec<_>>();
            assert_eq!(bits(narrow.as_slice()), bits(&part), "samples {c0}..");
        }
        // The guard that makes the equality above mean something: where
        // matrixmultiply fuses its multiply-adds (AVX-512, or FMA with
        // AVX2), a block of five samples or fewer is rounded another way.
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f")
            || (std::is_x86_feature_detected!("fma") && std::is_x86_feature_detected!("avx2"))
        {
            let five = &signal * psi.columns(0, 5);
            assert_ne!(five, wide.columns(0, 5));
        }
    }

    /// The width every run's figures were evaluated in before wide blocks:
    /// the narrow blocks must stay where it left them.
    const FORMER_BLOCK: usize = 16;

    #[test]
    fn only_the_last_partial_block_is_split_as_sixteen_wide_blocks() {
        for n in [0, 3, 16, 19, 64, 100, 147, 1666, 10_000] {
            let points: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64]).collect();
            let got: Vec<&[Vec<f64>]> = blocks(&points).collect();
            let flat: Vec<f64> = got.iter().flat_map(|b| b.iter().map(|p| p[0])).collect();
            assert_eq!(flat, (0..n).map(|i| i as f64).collect::<Vec<_>>(), "n {n}");
            let narrow = |blocks: Vec<&[Vec<f64>]>| -> Vec<(f64, usize)> {
                blocks
                    .into_iter()
                    .filter(|b| b.len() <= 5)
                    .map(|b| (b[0][0], b.len()))
                    .collect()
            };
            assert_eq!(
                narrow(got.clone()),
                narrow(points.chunks(FORMER_BLOCK).collect())
            );
            assert!(
                got.iter()
                    .all(|b| b.len() == BLOCK || b.len() <= TAIL_BLOCK)
            );
        }
    }
}
