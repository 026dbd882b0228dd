//! The one-sided amplitude spectrum of a sampled signal by a direct DFT on
//! the signal's own frequency grid (1/T), for plots: a few hundred bins of a
//! few thousand samples, where an FFT's padding would move the bins.

/// `(f_k, |X_k|·2/n)` for k = 1 … ⌊top_hz·T⌋, T = n·dt: a sinusoid of
/// amplitude A at a bin's frequency shows as A there.
pub fn amplitude_spectrum(x: &[f64], dt: f64, top_hz: f64) -> Vec<(f64, f64)> {
    let n = x.len();
    let span = n as f64 * dt;
    let bins = (top_hz * span) as usize;
    (1..=bins)
        .map(|k| {
            let w = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            let (re, im) = x.iter().enumerate().fold((0.0, 0.0), |(a, b), (i, &x)| {
                let p = w * i as f64;
                (a + x * p.cos(), b - x * p.sin())
            });
            (k as f64 / span, 2.0 * (re * re + im * im).sqrt() / n as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed form: over whole periods, A·sin(2πf t + φ) + c at a bin's
    /// frequency f has amplitude A in that bin and none in the others (the
    /// constant c is bin 0, not shown); to rounding, 1e-12 of A.
    #[test]
    fn a_sinusoid_on_the_grid_shows_its_amplitude_in_its_bin_only() {
        let (dt, n) = (0.01, 1000); // T = 10 s, bins every 0.1 Hz
        let (a, f, phase) = (0.7, 2.3, 0.4);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                a * (2.0 * std::f64::consts::PI * f * t + phase).sin() + 0.25
            })
            .collect();
        let s = amplitude_spectrum(&x, dt, 5.0);
        assert_eq!(s.len(), 50);
        for &(freq, amp) in &s {
            let want = if (freq - f).abs() < 1e-9 { a } else { 0.0 };
            assert!((amp - want).abs() < 1e-12, "{freq} Hz: {amp} vs {want}");
        }
        assert!((s[0].0 - 0.1).abs() < 1e-15 && (s[49].0 - 5.0).abs() < 1e-12);
    }
}
