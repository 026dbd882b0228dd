//! Ride-quality signal processing, independent of elevators: the Wd
//! frequency weighting as a digital filter, half-cycle peak-to-peak values
//! with their max and A95, nearest-rank percentiles and the Wilson interval
//! of a proportion (docs/model.md §12).
//!
//! Length: each SIMD form sits beside the one-signal form it must equal bit for bit, and the tests that hold them together.

/// A second-order section `(b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
}

/// An analog second-order section `(n2 s² + n1 s + n0) / (d2 s² + d1 s + d0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogSection {
    pub num: [f64; 3],
    pub den: [f64; 3],
    /// Frequency (Hz) where the bilinear transform is pre-warped to be exact.
    pub warp_hz: f64,
}

impl AnalogSection {
    /// |H(j·2πf)|.
    pub fn gain(&self, f: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f;
        let eval = |c: &[f64; 3]| {
            let re = c[2] - c[0] * w * w;
            let im = c[1] * w;
            (re * re + im * im).sqrt()
        };
        eval(&self.num) / eval(&self.den)
    }

    /// The bilinear transform at step `dt`, pre-warped at `warp_hz`:
    /// `s = K (1 − z⁻¹)/(1 + z⁻¹)` with `K = ω₀ / tan(ω₀ dt / 2)`.
    pub fn discretise(&self, dt: f64) -> Biquad {
        let w0 = 2.0 * std::f64::consts::PI * self.warp_hz;
        let k = w0 / (w0 * dt / 2.0).tan();
        let k2 = k * k;
        let [n2, n1, n0] = self.num;
        let [d2, d1, d0] = self.den;
        let a0 = d2 * k2 + d1 * k + d0;
        Biquad {
            b: [
                (n2 * k2 + n1 * k + n0) / a0,
                2.0 * (n0 - n2 * k2) / a0,
                (n2 * k2 - n1 * k + n0) / a0,
            ],
            a: [2.0 * (d0 - d2 * k2) / a0, (d2 * k2 - d1 * k + d0) / a0],
        }
    }
}

/// The Wd weighting of ISO 2631-1 / ISO 8041 (horizontal whole-body
/// acceleration): band limits 0.4 and 100 Hz, a-v transition at 2 Hz.
pub fn wd_sections() -> [AnalogSection; 3] {
    let omega = |f: f64| 2.0 * std::f64::consts::PI * f;
    let q1 = std::f64::consts::FRAC_1_SQRT_2;
    let (w1, w2, w3, w4, q4) = (omega(0.4), omega(100.0), omega(2.0), omega(2.0), 0.63);
    [
        // high-pass s² / (s² + ω1 s/Q1 + ω1²)
        AnalogSection {
            num: [1.0, 0.0, 0.0],
            den: [1.0, w1 / q1, w1 * w1],
            warp_hz: 0.4,
        },
        // low-pass ω2² / (s² + ω2 s/Q2 + ω2²)
        AnalogSection {
            num: [0.0, 0.0, w2 * w2],
            den: [1.0, w2 / q1, w2 * w2],
            warp_hz: 100.0,
        },
        // a-v transition (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²)
        AnalogSection {
            num: [0.0, 1.0 / w3, 1.0],
            den: [1.0 / (w4 * w4), 1.0 / (q4 * w4), 1.0],
            warp_hz: 2.0,
        },
    ]
}

/// |Wd(j·2πf)| of the analog weighting.
pub fn wd_analog_gain(f: f64) -> f64 {
    wd_sections().iter().map(|s| s.gain(f)).product()
}

/// A cascade of second-order sections, run from rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    pub sections: Vec<Biquad>,
}

impl Filter {
    /// The Wd weighting discretised at step `dt`.
    pub fn wd(dt: f64) -> Self {
        Self {
            sections: wd_sections().iter().map(|s| s.discretise(dt)).collect(),
        }
    }

    /// The gain |H(e^{j2πf·dt})| of the digital filter.
    pub fn gain(&self, f: f64, dt: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f * dt;
        let (c1, s1, c2, s2) = (w.cos(), -w.sin(), (2.0 * w).cos(), -(2.0 * w).sin());
        self.sections
            .iter()
            .map(|q| {
                let nr = q.b[0] + q.b[1] * c1 + q.b[2] * c2;
                let ni = q.b[1] * s1 + q.b[2] * s2;
                let dr = 1.0 + q.a[0] * c1 + q.a[1] * c2;
                let di = q.a[0] * s1 + q.a[1] * s2;
                ((nr * nr + ni * ni) / (dr * dr + di * di)).sqrt()
            })
            .product()
    }

    /// The filtered signal, zero initial state (transposed direct form II).
    /// All sections advance in one pass: their recurrences are independent
    /// chains the processor overlaps, where one pass per section would wait
    /// on each chain in turn.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut state = vec![(0.0f64, 0.0f64); self.sections.len()];
        x.iter()
            .map(|&input| {
                let mut v = input;
                for (q, (z1, z2)) in self.sections.iter().zip(state.iter_mut()) {
                    let out = q.b[0] * v + *z1;
                    *z1 = q.b[1] * v - q.a[0] * out + *z2;
                    *z2 = q.b[2] * v - q.a[1] * out;
                    v = out;
                }
                v
            })
            .collect()
    }
}

/// Signals held side by side in lane layout (`model::batch` steps its cars
/// in lanes of this width; [`half_cycle_peaks_lanes`] scans them).
pub const FILTER_LANES: usize = 8;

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
pub fn half_cycle_peaks_into(x: &[f64], peaks: &mut Vec<f64>) {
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
pub struct HalfCycleScan {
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
    /// Start again (keeps the allocation).
    pub fn reset(&mut self) {
        self.peaks.clear();
        self.sign = 0.0;
        self.complete = false;
        self.peak = 0.0;
    }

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
pub fn half_cycle_peaks_lanes(by_step: &[[f64; FILTER_LANES]]) -> [Vec<f64>; FILTER_LANES] {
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
pub fn peak_to_peak_of_peaks(peaks: &[f64], values: &mut Vec<f64>) -> Option<PeakToPeak> {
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
pub fn peak_to_peak_with(
    x: &[f64],
    peaks: &mut Vec<f64>,
    values: &mut Vec<f64>,
) -> Option<PeakToPeak> {
    half_cycle_peaks_into(x, peaks);
    peak_to_peak_of_peaks(peaks, values)
}

/// Peak-to-peak figures of `x` (see [`peak_to_peak_with`]).
pub fn peak_to_peak(x: &[f64]) -> Option<PeakToPeak> {
    peak_to_peak_with(x, &mut Vec::new(), &mut Vec::new())
}

/// 0-based index of the nearest-rank q-quantile of n sorted values:
/// the smallest value at least a fraction q of the values do not exceed.
pub fn nearest_rank(n: usize, q: f64) -> usize {
    // The 1e-9 keeps 0.95·20 = 19 from rounding up to 20.
    let rank = (q * n as f64 - 1e-9).ceil().max(1.0) as usize;
    rank.min(n) - 1
}

/// Mean, SD and nearest-rank percentiles of a sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Spread {
    pub mean: f64,
    /// Sample SD (n − 1 in the denominator; 0 for one value).
    pub sd: f64,
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
}

impl Spread {
    /// The spread of `values` (not empty); sorts them in place.
    pub fn of(values: &mut [f64]) -> Self {
        let n = values.len();
        assert!(n > 0, "a spread needs at least one value");
        let mean = values.iter().sum::<f64>() / n as f64;
        let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        let sd = if n > 1 {
            (ss / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        values.sort_unstable_by(f64::total_cmp);
        let at = |q: f64| values[nearest_rank(n, q)];
        Spread {
            mean,
            sd,
            p5: at(0.05),
            p50: at(0.50),
            p95: at(0.95),
        }
    }
}

/// The 95 % Wilson score interval of a proportion `hits / n`.
pub fn wilson_interval(hits: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054;
    let n = n as f64;
    let p = hits as f64 / n;
    let z2n = z * z / n;
    let centre = (p + z2n / 2.0) / (1.0 + z2n);
    let half = z * (p * (1.0 - p) / n + z2n / (4.0 * n)).sqrt() / (1.0 + z2n);
    // At 0 or n hits one end is exactly 0 or 1 (rounding would leave 1e-18).
    let lo = if hits == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if hits as f64 == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    [lo, hi]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// MODEL's tabulated |Wd| values: the analog design reproduces them.
    #[test]
    fn analog_wd_matches_the_tabulated_gains() {
        // (f, |Wd|, the table's last digit)
        let table = [
            (0.5, 0.853, 1e-3),
            (1.0, 1.011, 1e-3),
            (2.0, 0.890, 1e-3),
            (4.0, 0.512, 1e-3),
            (8.0, 0.253, 1e-3),
            (16.0, 0.125, 1e-3),
            (31.5, 0.0632, 1e-4),
        ];
        for (f, g, digit) in table {
            // within half a unit of the table's last digit, i.e. it rounds to it
            let gain = wd_analog_gain(f);
            assert!((gain - g).abs() <= 0.5 * digit, "|Wd({f})| = {gain} vs {g}");
        }
    }

    /// The digital filter at dt = 1 ms within 1 % of the analog gain from
    /// 0.5 to 20 Hz (bilinear warping grows with f·dt).
    #[test]
    fn digital_wd_follows_the_analog_gain() {
        let dt = 1e-3;
        let filter = Filter::wd(dt);
        let mut f = 0.5;
        while f <= 20.0 {
            let (d, a) = (filter.gain(f, dt), wd_analog_gain(f));
            assert!((d - a).abs() / a < 0.01, "f = {f}: {d} vs {a}");
            f *= 1.1;
        }
        // and the tabulated values at 31.5 Hz within 2 %
        let rel = (filter.gain(31.5, dt) - 0.0632).abs() / 0.0632;
        assert!(rel < 0.02, "31.5 Hz: {}", filter.gain(31.5, dt));
    }

    /// A sine through the filter, after its transient, has
    /// pk-pk = 2·A·|H(f)|; A95 of a stationary sine equals its max.
    #[test]
    fn sine_peak_to_peak_is_twice_the_weighted_amplitude() {
        let dt = 1e-3;
        let filter = Filter::wd(dt);
        for f in [1.0, 3.0, 7.5] {
            let amplitude = 0.2;
            let x: Vec<f64> = (0..40_000)
                .map(|i| amplitude * (2.0 * std::f64::consts::PI * f * i as f64 * dt + 0.3).sin())
                .collect();
            let y = filter.apply(&x);
            // after 20 s the 0.4 Hz high-pass transient has decayed
            let tail = &y[20_000..];
            let pp = peak_to_peak(tail).unwrap();
            let expected = 2.0 * amplitude * filter.gain(f, dt);
            // sampling a peak at 1 kHz misses it by at most 1 − cos(π f dt)
            let sampling = 1.0 - (std::f64::consts::PI * f * dt).cos();
            assert!(
                (pp.max - expected).abs() / expected < sampling + 1e-6,
                "{f} Hz: {} vs {expected}",
                pp.max
            );
            assert!(pp.a95 <= pp.max);
            assert!((pp.a95 - pp.max).abs() / pp.max < sampling + 1e-6);
            // the unweighted sine the same way
            let raw = peak_to_peak(&x[20_000..]).unwrap();
            assert!((raw.max - 2.0 * amplitude).abs() / (2.0 * amplitude) < sampling + 1e-12);
        }
    }

    /// Brute force: list the sign-change positions first, then the
    /// complete half-cycles between consecutive changes.
    fn brute_force(x: &[f64]) -> Option<(f64, f64)> {
        let mut changes = Vec::new();
        let mut last_sign = 0.0;
        for (i, &v) in x.iter().enumerate() {
            if v != 0.0 {
                let s = v.signum();
                if last_sign != 0.0 && s != last_sign {
                    changes.push(i);
                }
                last_sign = s;
            }
        }
        let peaks: Vec<f64> = changes
            .windows(2)
            .map(|w| x[w[0]..w[1]].iter().fold(0.0f64, |m, v| m.max(v.abs())))
            .collect();
        let mut values: Vec<f64> = peaks.windows(2).map(|w| w[0] + w[1]).collect();
        if values.is_empty() {
            return None;
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let a95 = if n < 20 {
            values[n - 1]
        } else {
            values[(0.95 * n as f64 - 1e-9).ceil() as usize - 1]
        };
        Some((values[n - 1], a95))
    }

    #[test]
    fn peak_to_peak_agrees_with_a_brute_force_scan() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..400 {
            let n = 5 + case * 7;
            // half the cases with exact zeros, half without (the fast path)
            let zeros = case % 2 == 0;
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let v: f64 = rng.random_range(-1.0..1.0);
                    // exact zeros and slow waves mixed in
                    if zeros && i % 11 == 0 {
                        0.0
                    } else {
                        v + (i as f64 * 0.05).sin()
                    }
                })
                .collect();
            let fast = peak_to_peak(&x).map(|p| (p.max, p.a95));
            assert_eq!(fast, brute_force(&x), "case {case}");
        }
    }

    #[test]
    fn a_signal_fed_in_pieces_scans_as_a_whole() {
        let x: Vec<f64> = (0..5000)
            .map(|i| ((i as f64) * 0.013).sin() + if i % 97 == 0 { -0.9 } else { 0.0 })
            .collect();
        let mut whole = Vec::new();
        half_cycle_peaks_into(&x, &mut whole);
        for piece in [1, 7, 16, 100, 512] {
            let mut scan = HalfCycleScan::default();
            x.chunks(piece).for_each(|c| scan.feed(c));
            assert_eq!(scan.peaks, whole, "pieces of {piece}");
        }
        assert!(whole.len() > 10);
    }

    #[test]
    fn lane_scan_is_bit_identical_to_the_scan_of_each_signal() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let n = 3000;
        // lane 0 all zeros, lane 1 one sign, lane 2 leading zeros, the rest
        // noise on slow waves of different frequencies with exact zeros
        let signals: Vec<Vec<f64>> = (0..FILTER_LANES)
            .map(|s| {
                (0..n)
                    .map(|i| match s {
                        0 => 0.0,
                        1 => 1.0 + rng.random_range(0.0..1.0),
                        2 if i < 50 => 0.0,
                        _ if i % (13 + s) == 0 => 0.0,
                        _ => {
                            let noise: f64 = rng.random_range(-0.3..0.3);
                            noise + (i as f64 * 0.01 * s as f64).sin()
                        }
                    })
                    .collect()
            })
            .collect();
        let by_step: Vec<[f64; FILTER_LANES]> = (0..n)
            .map(|i| std::array::from_fn(|s| signals[s][i]))
            .collect();
        let lanes = half_cycle_peaks_lanes(&by_step);
        for (s, x) in signals.iter().enumerate() {
            let mut one = Vec::new();
            half_cycle_peaks_into(x, &mut one);
            let bits = |p: &[f64]| p.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&lanes[s]), bits(&one), "lane {s}");
            // the noisy lanes close many half-cycles, the first two none
            assert_eq!(one.is_empty(), s < 2, "lane {s}");
        }
    }

    #[test]
    fn zeros_join_the_preceding_half_cycle() {
        // + + 0 + − − 0 + + − : changes at 4, 7, 9 → two complete half-cycles
        let x = [1.0, 2.0, 0.0, 1.0, -3.0, -1.0, 0.0, 2.0, 1.0, -1.0];
        let mut peaks = Vec::new();
        half_cycle_peaks_into(&x, &mut peaks);
        assert_eq!(peaks, vec![3.0, 2.0]);
        let pp = peak_to_peak(&x).unwrap();
        assert_eq!((pp.max, pp.a95, pp.values), (5.0, 5.0, 1));
        assert_eq!(peak_to_peak(&[1.0, -1.0, 1.0]), None);
    }

    #[test]
    fn a95_is_the_nearest_rank_with_twenty_or_more_values() {
        assert_eq!(nearest_rank(19, 0.95), 18);
        assert_eq!(nearest_rank(20, 0.95), 18);
        assert_eq!(nearest_rank(100, 0.95), 94);
        assert_eq!(nearest_rank(100, 0.05), 4);
        assert_eq!(nearest_rank(1, 0.05), 0);
    }

    #[test]
    fn wilson_interval_matches_its_closed_form() {
        // 10 of 100: the textbook interval [0.0552, 0.1744]
        let [lo, hi] = wilson_interval(10, 100);
        assert!((lo - 0.05522).abs() < 1e-4 && (hi - 0.17437).abs() < 1e-4);
        let [lo, hi] = wilson_interval(0, 50);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.07135).abs() < 1e-4);
    }
}
