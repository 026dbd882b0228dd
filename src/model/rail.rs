//! Guide-rail irregularity d(y) (mm) against hoistway height y (m).
//!
//! A profile is a set of samples, linearly interpolated; generated profiles
//! (joint pulses + seeded white noise, docs/model.md §3) and measured surveys are
//! the same type, so a recorded run replays bit for bit from its samples.

use crate::config::RailConfig;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Why a profile cannot serve a run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RailError {
    #[error(
        "a shoe reaches height {height:.4} m but the rail profile covers only \
         [{lo:.4}, {hi:.4}] m; shorten the run or move its start (motion.start, motion.duration)"
    )]
    OutOfRange { height: f64, lo: f64, hi: f64 },
    #[error("rail profile needs at least 2 samples, got {0}")]
    TooFewSamples(usize),
    #[error("rail profile sample {index}: {message}")]
    BadSample { index: usize, message: String },
}

/// Samples `(position_m[i], deviation_mm[i])`, strictly increasing in position.
#[derive(Debug, Clone, PartialEq)]
pub struct RailProfile {
    pub position_m: Vec<f64>,
    pub deviation_mm: Vec<f64>,
    /// Generated profiles: the joint-pulse part of each sample (scaled).
    pub pulse_mm: Option<Vec<f64>>,
    /// Generated profiles: the noise part of each sample (scaled).
    pub noise_mm: Option<Vec<f64>>,
}

impl RailProfile {
    /// A measured profile; checks order and finiteness.
    pub fn survey(position_m: Vec<f64>, deviation_mm: Vec<f64>) -> Result<Self, RailError> {
        if position_m.len() < 2 || position_m.len() != deviation_mm.len() {
            return Err(RailError::TooFewSamples(
                position_m.len().min(deviation_mm.len()),
            ));
        }
        for (i, (&y, &d)) in position_m.iter().zip(&deviation_mm).enumerate() {
            if !y.is_finite() || !d.is_finite() {
                return Err(RailError::BadSample {
                    index: i,
                    message: format!("not finite (position {y}, deviation {d})"),
                });
            }
            if i > 0 && y <= position_m[i - 1] {
                return Err(RailError::BadSample {
                    index: i,
                    message: format!(
                        "position {y} m does not increase (previous {} m)",
                        position_m[i - 1]
                    ),
                });
            }
        }
        Ok(Self {
            position_m,
            deviation_mm,
            pulse_mm: None,
            noise_mm: None,
        })
    }

    /// The generated profile of docs/model.md §3 sampled on the `rail.grid` grid
    /// covering `[lo, hi]` with one grid step of margin each side.
    /// `realization` selects the noise stream: 0 is the run's own rail,
    /// others are independent draws (process-mode Monte Carlo).
    pub(crate) fn generate(rail: &RailConfig, lo: f64, hi: f64, realization: u64) -> Self {
        let grid = grid_indices(rail.grid, lo, hi);
        let count = (grid.end() - grid.start() + 1) as usize;
        let mut rng = noise_rng(rail.seed, realization);
        let mut position_m = Vec::with_capacity(count);
        let mut pulse_mm = Vec::with_capacity(count);
        let mut noise_mm = Vec::with_capacity(count);
        for i in grid {
            let y = i as f64 * rail.grid;
            let z: f64 = StandardNormal.sample(&mut rng);
            position_m.push(y);
            pulse_mm.push(rail.scale * joint_pulse(rail, y));
            noise_mm.push(rail.scale * rail.noise_sd_mm * z);
        }
        let deviation_mm = pulse_mm.iter().zip(&noise_mm).map(|(p, n)| p + n).collect();
        Self {
            position_m,
            deviation_mm,
            pulse_mm: Some(pulse_mm),
            noise_mm: Some(noise_mm),
        }
    }

    /// The covered height range (m).
    pub fn range(&self) -> (f64, f64) {
        (
            self.position_m[0],
            *self.position_m.last().expect("≥ 2 samples"),
        )
    }

    /// Interval index `i` and weight `λ` with `y = (1−λ) y_i + λ y_{i+1}`.
    pub(crate) fn locate(&self, y: f64) -> Result<(usize, f64), RailError> {
        let (lo, hi) = self.range();
        if !(y >= lo && y <= hi) {
            return Err(RailError::OutOfRange { height: y, lo, hi });
        }
        let n = self.position_m.len();
        let i = self.position_m.partition_point(|&p| p <= y).clamp(1, n - 1) - 1;
        let (y0, y1) = (self.position_m[i], self.position_m[i + 1]);
        Ok((i, (y - y0) / (y1 - y0)))
    }

    /// Linear interpolation of the samples at height `y` (mm).
    pub(crate) fn deviation_at(&self, y: f64) -> Result<f64, RailError> {
        let (i, lambda) = self.locate(y)?;
        let (d0, d1) = (self.deviation_mm[i], self.deviation_mm[i + 1]);
        Ok(d0 + lambda * (d1 - d0))
    }

    /// Largest |deviation| of the samples (mm).
    pub fn max_abs_mm(&self) -> f64 {
        self.deviation_mm.iter().fold(0.0, |m, d| m.max(d.abs()))
    }

    /// Error unless every height in `[lo, hi]` is covered.
    pub(crate) fn check_covers(&self, lo: f64, hi: f64) -> Result<(), RailError> {
        let (a, b) = self.range();
        if lo < a {
            return Err(RailError::OutOfRange {
                height: lo,
                lo: a,
                hi: b,
            });
        }
        if hi > b {
            return Err(RailError::OutOfRange {
                height: hi,
                lo: a,
                hi: b,
            });
        }
        Ok(())
    }

    /// The same profile restricted to `[lo, hi]`: the samples bracketing
    /// the range and one more each side, the margin a generated profile has —
    /// so cropping a generated profile to its own range changes nothing.
    pub fn cropped(&self, lo: f64, hi: f64) -> Self {
        let n = self.position_m.len();
        let below = self
            .position_m
            .partition_point(|&p| p <= lo)
            .saturating_sub(1);
        let above = self.position_m.partition_point(|&p| p < hi).min(n - 1);
        let (first, last) = (below.saturating_sub(1), (above + 2).min(n));
        let pick = |v: &Vec<f64>| v[first..last].to_vec();
        Self {
            position_m: pick(&self.position_m),
            deviation_mm: pick(&self.deviation_mm),
            pulse_mm: self.pulse_mm.as_ref().map(pick),
            noise_mm: self.noise_mm.as_ref().map(pick),
        }
    }
}

/// Grid point indices i (position i·grid) covering [lo, hi] with a step of margin.
pub fn grid_indices(grid: f64, lo: f64, hi: f64) -> std::ops::RangeInclusive<i64> {
    ((lo / grid).floor() as i64 - 1)..=((hi / grid).ceil() as i64 + 1)
}

/// The generator of the rail noise: realization 0 is the run's own rail
/// (`seed_from_u64(rail.seed)`), realization 1 + i process-mode Monte Carlo
/// sample i's (a stream of its own purpose, see [`crate::random`]).
pub(crate) fn noise_rng(seed: u64, realization: u64) -> ChaCha8Rng {
    match realization {
        0 => crate::random::run_rail_noise(seed),
        r => crate::random::stream(crate::random::Purpose::SampleRailNoise, seed, r - 1),
    }
}

/// Joint pulse (mm, unscaled) at height y: a raised cosine of width w at
/// every joint `first_joint + n·length`, n ≥ 0, sign alternating.
pub(crate) fn joint_pulse(rail: &RailConfig, y: f64) -> f64 {
    let n = ((y - rail.first_joint) / rail.length).round();
    if n < 0.0 {
        return 0.0;
    }
    let yn = rail.first_joint + n * rail.length;
    let w = rail.pulse.width;
    if (y - yn).abs() >= w / 2.0 {
        return 0.0;
    }
    let sign = if rail.pulse.alternate && (n as i64) % 2 == 1 {
        -1.0
    } else {
        1.0
    };
    sign * rail.pulse.amplitude_mm * 0.5 * (1.0 + (2.0 * std::f64::consts::PI * (y - yn) / w).cos())
}

/// Heights of the joints within [lo, hi] (for plots and summaries).
pub(crate) fn joint_heights(rail: &RailConfig, lo: f64, hi: f64) -> Vec<f64> {
    let first = ((lo - rail.first_joint) / rail.length).ceil().max(0.0) as i64;
    (first..)
        .map(|n| rail.first_joint + n as f64 * rail.length)
        .take_while(|&y| y <= hi)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_alternate_and_peak_at_joints() {
        let rail = RailConfig::default();
        assert_eq!(joint_pulse(&rail, 5.0), 1.0);
        assert_eq!(joint_pulse(&rail, 10.0), -1.0);
        assert_eq!(joint_pulse(&rail, 15.0), 1.0);
        assert_eq!(joint_pulse(&rail, 0.0), 0.0, "no joint below first_joint");
        assert_eq!(joint_pulse(&rail, 7.5), 0.0);
        // raised cosine: half height at a quarter width from the joint
        assert!((joint_pulse(&rail, 5.125) - 0.5).abs() < 1e-12);
        assert_eq!(joint_pulse(&rail, 5.25), 0.0);
    }

    #[test]
    fn generated_grid_covers_the_range_with_margin() {
        let rail = RailConfig::default();
        let p = RailProfile::generate(&rail, -1.4, 51.6, 0);
        let (lo, hi) = p.range();
        assert!(lo <= -1.5 + 1e-12 && hi >= 51.7 - 1e-12, "{lo} {hi}");
        for w in p.position_m.windows(2) {
            assert!((w[1] - w[0] - 0.1).abs() < 1e-9);
        }
    }

    #[test]
    fn noise_has_the_configured_spread_and_is_seeded() {
        let rail = RailConfig::default();
        let a = RailProfile::generate(&rail, 0.0, 2000.0, 0);
        let b = RailProfile::generate(&rail, 0.0, 2000.0, 0);
        let c = RailProfile::generate(&rail, 0.0, 2000.0, 1);
        assert_eq!(a, b);
        assert_ne!(a.noise_mm, c.noise_mm);
        let noise = a.noise_mm.as_ref().unwrap();
        let n = noise.len() as f64;
        let mean = noise.iter().sum::<f64>() / n;
        let sd = (noise.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        // 20 000 draws: SE of the SD ≈ 0.05/√40000 = 2.5e-4; allow 4 SE.
        assert!((sd - 0.05).abs() < 1e-3, "sd {sd}");
        assert!(mean.abs() < 4.0 * 0.05 / n.sqrt(), "mean {mean}");
    }

    #[test]
    fn scale_multiplies_pulses_and_noise() {
        let rail = RailConfig::default();
        let half = RailConfig {
            scale: 0.5,
            ..RailConfig::default()
        };
        let a = RailProfile::generate(&rail, 0.0, 20.0, 0);
        let b = RailProfile::generate(&half, 0.0, 20.0, 0);
        for (x, y) in a.deviation_mm.iter().zip(&b.deviation_mm) {
            assert!((0.5 * x - y).abs() < 1e-15);
        }
    }

    #[test]
    fn survey_interpolates_and_rejects_out_of_range() {
        let s = RailProfile::survey(vec![0.0, 1.0, 3.0], vec![0.0, 2.0, -2.0]).unwrap();
        assert_eq!(s.deviation_at(0.5).unwrap(), 1.0);
        assert_eq!(s.deviation_at(2.0).unwrap(), 0.0);
        assert_eq!(s.deviation_at(3.0).unwrap(), -2.0);
        assert!(matches!(
            s.deviation_at(3.5),
            Err(RailError::OutOfRange { .. })
        ));
        assert!(s.deviation_at(f64::NAN).is_err());
        assert!(RailProfile::survey(vec![0.0, 0.0], vec![1.0, 1.0]).is_err());
        assert!(RailProfile::survey(vec![0.0], vec![1.0]).is_err());
    }

    #[test]
    fn cropping_keeps_what_the_range_needs() {
        let rail = RailConfig::default();
        let p = RailProfile::generate(&rail, 0.0, 100.0, 0);
        let c = p.cropped(10.05, 20.0);
        c.check_covers(10.05, 20.0).unwrap();
        // a generated profile is already cropped to its own range
        let g = RailProfile::generate(&rail, -1.4, 51.6, 0);
        assert_eq!(g.cropped(-1.4, 51.6), g);
        assert!(c.position_m.len() < p.position_m.len());
        for y in [10.05, 12.34, 19.99] {
            assert_eq!(c.deviation_at(y).unwrap(), p.deviation_at(y).unwrap());
        }
    }
}
