//! The Wd frequency weighting of ISO 2631-1 (docs/model.md §12): its analog
//! sections, their bilinear transforms, and the filter that runs one signal
//! or eight side by side.

/// A second-order section `(b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
}

/// An analog second-order section `(n2 s² + n1 s + n0) / (d2 s² + d1 s + d0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AnalogSection {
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
    pub(crate) fn discretise(&self, dt: f64) -> Biquad {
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
pub(crate) fn wd_sections() -> [AnalogSection; 3] {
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
pub(crate) const FILTER_LANES: usize = 8;
