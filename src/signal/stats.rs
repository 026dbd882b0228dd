//! The sample statistics the ride figures, the band, the sampling rule and
//! the calibration share: nearest-rank percentiles (one rank, or P5 and P95
//! by selection), mean/SD/percentile spreads and the Wilson interval of a
//! proportion.

/// 0-based index of the nearest-rank q-quantile of n sorted values:
/// the smallest value at least a fraction q of the values do not exceed.
pub(crate) fn nearest_rank(n: usize, q: f64) -> usize {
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
pub(crate) fn wilson_interval(hits: usize, n: usize) -> [f64; 2] {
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

/// Nearest-rank P5 and P95 of `values` (reordered): a fresh selection,
/// where a bracket missed, and the reference the brackets are held to.
pub(crate) fn percentiles_5_95(values: &mut [f64]) -> [f64; 2] {
    let n = values.len();
    let hi = nearest_rank(n, 0.95);
    let lo = nearest_rank(n, 0.05);
    let (below, p95, _) = values.select_nth_unstable_by(hi, f64::total_cmp);
    let p95 = *p95;
    let p5 = if lo < hi {
        *below.select_nth_unstable_by(lo, f64::total_cmp).1
    } else {
        p95
    };
    [p5, p95]
}
