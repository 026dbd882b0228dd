use super::half_cycle::*;
use super::stats::*;
use super::weighting::*;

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
