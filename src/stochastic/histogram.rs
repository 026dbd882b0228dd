//! Equal-bin histograms of ride figures (the report's and the plots').

use serde::{Deserialize, Serialize};

/// Counts of values in equal bins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    /// Bin edges (m/s²), one more than the counts.
    pub edges: Vec<f64>,
    pub counts: Vec<usize>,
}

/// Bins of a ride-figure histogram.
pub const HISTOGRAM_BINS: usize = 40;

impl Histogram {
    /// `bins` equal bins from the smallest to the largest value.
    pub fn of(values: &[f64], bins: usize) -> Self {
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            return Histogram {
                edges: vec![0.0, 0.0],
                counts: vec![0],
            };
        }
        let width = (hi - lo) / bins as f64;
        let edges = (0..=bins).map(|k| lo + width * k as f64).collect();
        let mut counts = vec![0; bins];
        for &v in values {
            let k = if width > 0.0 {
                (((v - lo) / width) as usize).min(bins - 1)
            } else {
                0
            };
            counts[k] += 1;
        }
        Histogram { edges, counts }
    }
}
