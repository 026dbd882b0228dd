//! Half-cycle peak-to-peak values of a signal and their max and A95
//! (docs/model.md §12): the scan of one signal fed in pieces, and its SIMD
//! form over eight lanes, which must equal it bit for bit.

use super::stats::nearest_rank;
use super::weighting::FILTER_LANES;

/// The peak-to-peak figures of one signal over a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakToPeak {
    /// Largest peak-to-peak value.
    pub max: f64,
    /// The value 95 % of the peak-to-peak values do not exceed (nearest rank).
    pub a95: f64,
    /// Number of peak-to-peak values (complete half-cycles − 1).
    pub values: usize,
}

/// Peaks (largest |x|) of the complete half-cycles of `x`: the signal is
/// split at its sign changes, a sample exactly 0 joins the half-cycle before
/// it, and the pieces before the first and after the last sign change are
/// not complete. `peaks` is cleared and refilled (no allocation once warm).
pub(crate) fn half_cycle_peaks_into(x: &[f64], peaks: &mut Vec<f64>) {
    let mut scan = HalfCycleScan::default();
    std::mem::swap(&mut scan.peaks, peaks);
    scan.peaks.clear();
    scan.feed(x);
    std::mem::swap(&mut scan.peaks, peaks);
}

/// Samples per block of the scan.
const LANES: usize = 16;

/// The half-cycle scan of a signal fed in pieces (a surrogate sample is
/// produced a time chunk at a time, so it never leaves the cache).
#[derive(Debug, Clone, Default)]
pub(crate) struct HalfCycleScan {
    /// Peaks of the complete half-cycles so far.
    pub peaks: Vec<f64>,
    /// Sign of the current half-cycle (0 before the first non-zero sample).
    sign: f64,
    /// Whether the current half-cycle began at a sign change.
    complete: bool,
    /// Largest |x| of the current half-cycle.
    peak: f64,
}

impl HalfCycleScan {
    /// Scan the next piece of the signal.
    pub fn feed(&mut self, x: &[f64]) {
        feed_scan(self, x);
    }

    /// One sample, by the rule itself.
    fn step(&mut self, v: f64) {
        let s = if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            self.sign
        };
        if s != self.sign && self.sign != 0.0 {
            if self.complete {
                self.peaks.push(self.peak);
            }
            self.complete = true;
            self.peak = 0.0;
        }
        self.sign = s;
        self.peak = self.peak.max(v.abs());
    }
}

// Compiled for each SIMD level and picked at run time: the surrogate scans
// 10⁴–10⁵ traces a run. A run of blocks whose samples all share the current
// half-cycle's sign (the common case: sign changes are rare) only raises
// lane-wise maxima, kept in registers and folded into the peak when the run
// ends (a maximum is exact, so the grouping does not change it); a block
// with a change or an exact zero is walked as below.
#[multiversion::multiversion(targets = "simd")]
fn feed_scan(scan: &mut HalfCycleScan, x: &[f64]) {
    let mut blocks = x.chunks_exact(LANES);
    loop {
        let sign = scan.sign;
        let mut run = [0.0f64; LANES];
        let mut stopped = None;
        for block in blocks.by_ref() {
            let block: &[f64; LANES] = block.try_into().expect("chunks_exact");
            // sign · v > 0 exactly when v is non-zero and of the half-cycle's
            // sign (never before the first non-zero sample: sign is 0)
            let mut keeps = true;
            for &v in block {
                keeps &= sign * v > 0.0;
            }
            if !keeps {
                stopped = Some(block);
                break;
            }
            for (m, &v) in run.iter_mut().zip(block) {
                *m = larger(*m, v.abs());
            }
        }
        scan.peak = scan.peak.max(block_max(&run));
        match stopped {
            Some(block) => scan_changing_block(scan, block),
            None => break,
        }
    }
    for &v in blocks.remainder() {
        scan.step(v);
    }
}

/// The larger of a running peak `m` (never NaN) and `v`: `f64::max` there,
/// as one machine max (`f64::max`'s NaN handling costs two more
/// dependent instructions in a chain of maxima).
#[inline(always)]
fn larger(m: f64, v: f64) -> f64 {
    if v > m { v } else { m }
}

/// One block in which the half-cycle's sign changes or a sample is an
/// exact zero (or the first non-zero sample arrives).
#[inline(always)]
fn scan_changing_block(scan: &mut HalfCycleScan, block: &[f64; LANES]) {
    let zero = block.contains(&0.0);
    if scan.sign != 0.0 && !zero {
        // sign changes where a sample's sign bit differs from the one
        // before it (the first compares with the current half-cycle)
        let mut flips = 0u32;
        let mut before = scan.sign.to_bits();
        for (j, &v) in block.iter().enumerate() {
            flips |= (((v.to_bits() ^ before) >> 63) as u32) << j;
            before = v.to_bits();
        }
        let magnitude = block.map(f64::abs);
        let mut start = 0;
        while flips != 0 {
            let j = flips.trailing_zeros() as usize;
            let m = larger(scan.peak, max_within(&magnitude, start..j));
            if scan.complete {
                scan.peaks.push(m);
            }
            scan.complete = true;
            scan.peak = 0.0;
            start = j;
            flips &= flips - 1;
        }
        scan.peak = larger(scan.peak, max_within(&magnitude, start..LANES));
        scan.sign = if block[LANES - 1] > 0.0 { 1.0 } else { -1.0 };
    } else {
        for &v in block {
            scan.step(v);
        }
    }
}

/// Peaks of the complete half-cycles of [`FILTER_LANES`] signals held in
/// lane layout (`by_step[n][s]` is signal s at step n), one list per
/// signal: each bit-identical to [`half_cycle_peaks_into`] of that signal.
/// Steps where every signal keeps its half-cycle's sign only raise
/// lane-wise maxima; any other step applies the rule lane by lane.
pub(crate) fn half_cycle_peaks_lanes(by_step: &[[f64; FILTER_LANES]]) -> [Vec<f64>; FILTER_LANES] {
    let mut scans: [HalfCycleScan; FILTER_LANES] = Default::default();
    scan_lanes(&mut scans, by_step);
    scans.map(|s| s.peaks)
}

// Lanes are indexed by position on purpose: the same index across arrays
// is what the compiler vectorises.
#[allow(clippy::needless_range_loop)]
#[multiversion::multiversion(targets = "simd")]
fn scan_lanes(scans: &mut [HalfCycleScan; FILTER_LANES], by_step: &[[f64; FILTER_LANES]]) {
    const L: usize = FILTER_LANES;
    let mut sign: [f64; L] = std::array::from_fn(|s| scans[s].sign);
    let mut peak: [f64; L] = std::array::from_fn(|s| scans[s].peak);
    let mut rest = by_step;
    while !rest.is_empty() {
        // the steps where every lane keeps its half-cycle's sign only raise
        // the peaks: a run of them works on a copy the compiler keeps in a
        // register (the peaks' own array is in memory for the lane-by-lane
        // rule below, and a round trip through it every step is slow)
        let mut run_peak = peak;
        let mut kept = 0;
        for v in rest {
            // sign · v > 0 exactly when v is non-zero and of the half-cycle's sign
            let mut keeps = true;
            for s in 0..L {
                keeps &= sign[s] * v[s] > 0.0;
            }
            if !keeps {
                break;
            }
            for s in 0..L {
                run_peak[s] = larger(run_peak[s], v[s].abs());
            }
            kept += 1;
        }
        peak = run_peak;
        rest = &rest[kept..];
        if let Some((v, after)) = rest.split_first() {
            for s in 0..L {
                let scan = &mut scans[s];
                (scan.sign, scan.peak) = (sign[s], peak[s]);
                scan.step(v[s]);
                (sign[s], peak[s]) = (scan.sign, scan.peak);
            }
            rest = after;
        }
    }
    for s in 0..L {
        (scans[s].sign, scans[s].peak) = (sign[s], peak[s]);
    }
}

/// The largest of `magnitudes[lanes]` (0 for no lanes), as a tree over
/// the whole block with the other lanes at 0: a maximum of values ≥ 0 is
/// the same whatever the grouping, and the tree has no chain of dependent
/// maxima the length of the segment.
#[inline(always)]
fn max_within(magnitudes: &[f64; LANES], lanes: std::ops::Range<usize>) -> f64 {
    let masked: [f64; LANES] = std::array::from_fn(|i| {
        if lanes.contains(&i) {
            magnitudes[i]
        } else {
            0.0
        }
    });
    block_max(&masked)
}

/// Largest value of a block of magnitudes (never NaN) by a halving tree
/// (vectorises, unlike a fold).
#[inline(always)]
fn block_max(b: &[f64; LANES]) -> f64 {
    let mut hi = *b;
    let mut width = LANES;
    while width > 1 {
        width /= 2;
        for j in 0..width {
            hi[j] = larger(hi[j], hi[j + width]);
        }
    }
    hi[0]
}

/// Peak-to-peak figures from the peaks of consecutive complete half-cycles.
pub(crate) fn peak_to_peak_of_peaks(peaks: &[f64], values: &mut Vec<f64>) -> Option<PeakToPeak> {
    values.clear();
    values.extend(peaks.windows(2).map(|w| w[0] + w[1]));
    if values.is_empty() {
        return None;
    }
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let rank = nearest_rank(values.len(), 0.95);
    let (_, a95, _) = values.select_nth_unstable_by(rank, f64::total_cmp);
    Some(PeakToPeak {
        max,
        a95: *a95,
        values: values.len(),
    })
}

/// Peak-to-peak figures of `x`, or `None` with fewer than two complete
/// half-cycles. `peaks` and `values` are scratch buffers.
pub(crate) fn peak_to_peak_with(
    x: &[f64],
    peaks: &mut Vec<f64>,
    values: &mut Vec<f64>,
) -> Option<PeakToPeak> {
    half_cycle_peaks_into(x, peaks);
    peak_to_peak_of_peaks(peaks, values)
}

/// Peak-to-peak figures of `x` (see `peak_to_peak_with`).
pub fn peak_to_peak(x: &[f64]) -> Option<PeakToPeak> {
    peak_to_peak_with(x, &mut Vec::new(), &mut Vec::new())
}
