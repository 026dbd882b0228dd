//! The per-step nearest-rank P5–P95 band of sampled traces (docs/model.md
//! §12): exact order statistics of one step's values after another.
//!
//! From one step to the next the samples' values move little, so the value
//! at a rank stays near the last step's. `StepRanks` keeps, for each of
//! the two ranks, a bracket of values around the last step's answer. One
//! pass counts the values below and inside each bracket; when both ranks
//! fall inside, a second collects those values and the rank is selected
//! among them only. When a rank falls outside its bracket, the step is
//! selected afresh and the bracket widens. The answer is the same element
//! either way: keys are ordered as `f64::total_cmp` orders the values, two
//! values with the same key have the same bits, and any bracket gives the
//! rank's element when it holds the rank.

use rayon::prelude::*;

use crate::signal::{nearest_rank, percentiles_5_95};

/// Values a bracket aims to hold: few enough to select among quickly, and
/// enough that a step's drift rarely leaves the rank outside.
const AIM: std::ops::RangeInclusive<usize> = 32..=128;

/// Sieves after a rank's first miss, each over a bracket extended on its
/// side, before the step is selected afresh: a sieve costs a tenth of a
/// selection among 1 000 values, and a tenth of the band's steps missed.
const RETRIES: usize = 2;

/// Steps a parallel task takes in order (each task starts afresh).
const STEPS_PER_TASK: usize = 256;

/// Flips the magnitude bits of negative values: `f64::total_cmp`'s order
/// as a signed integer, and its own inverse.
fn flip(bits: i64) -> i64 {
    bits ^ (((bits >> 63) as u64) >> 1) as i64
}

fn key(x: f64) -> i64 {
    flip(x.to_bits() as i64)
}

fn value(key: i64) -> f64 {
    f64::from_bits(flip(key) as u64)
}

/// One rank's bracket: the keys of `centre ± width` (both ends included)
/// and, after a pass, the count below it, a bit for each value inside
/// (`mask`, 64 values a word) and, when the rank is held, the keys inside.
#[derive(Default)]
struct Bracket {
    centre: f64,
    width: f64,
    low: i64,
    high: i64,
    below: usize,
    mask: Vec<u64>,
    inside: Vec<i64>,
}

impl Bracket {
    fn aim(&mut self, centre: f64) {
        self.centre = centre;
        self.low = key(centre - self.width);
        self.high = key(centre + self.width);
    }

    /// Whether `rank` is inside, given this step's counts below `low` and
    /// inside; records the first.
    fn holds(&mut self, rank: usize, below: usize, inside: usize) -> bool {
        self.below = below;
        below <= rank && rank < below + inside
    }

    /// Extends the bracket on the side of `rank` (outside it after the
    /// last pass) by twice its width, and widens it for the steps after;
    /// false for a bracket of no width, which only a fresh selection aims.
    fn extend(&mut self, rank: usize) -> bool {
        let step = 3.0 * self.width;
        if !(step > 0.0 && step.is_finite()) {
            return false;
        }
        if rank < self.below {
            self.low = key(self.centre - step);
        } else {
            self.high = key(self.centre + step);
        }
        self.width *= 1.5;
        true
    }

    /// The keys of `values` the mask marks, in their order.
    fn gather(&mut self, values: &[f64]) {
        self.inside.clear();
        for (word, chunk) in self.mask.iter().zip(values.chunks(64)) {
            let mut bits = *word;
            while bits != 0 {
                self.inside.push(key(chunk[bits.trailing_zeros() as usize]));
                bits &= bits - 1;
            }
        }
    }

    /// The key of `rank` among the gathered keys; the width then moves
    /// toward holding `AIM` values.
    fn take(&mut self, rank: usize) -> i64 {
        let filled = self.inside.len();
        let answer = *self.inside.select_nth_unstable(rank - self.below).1;
        if filled > *AIM.end() {
            self.width *= 0.5;
        } else if filled < *AIM.start() {
            self.width *= 1.5;
        }
        answer
    }
}

/// One pass over a step's values for both brackets: the count of keys
/// below each bracket and inside it, and each bracket's mask of the values
/// inside. The bits of 64 values are gathered into a word without
/// branching (a tenth of the keys fall inside, too many for the branch
/// predictor), so the values inside are then found from the words' set
/// bits alone: a third of the time of counting in four passes and storing
/// every key at the next slot of each bracket.
#[multiversion::multiversion(targets = "simd")]
fn sieve(values: &[f64], a: &mut Bracket, b: &mut Bracket) -> [usize; 4] {
    let ((al, ah), (bl, bh)) = ((a.low, a.high), (b.low, b.high));
    a.mask.clear();
    b.mask.clear();
    let mut counts = [0u32; 4];
    for chunk in values.chunks(64) {
        let (mut below_a, mut in_a, mut below_b, mut in_b) = (0u64, 0u64, 0u64, 0u64);
        for (i, &x) in chunk.iter().enumerate() {
            let k = key(x);
            below_a |= u64::from(k < al) << i;
            in_a |= u64::from(k >= al && k <= ah) << i;
            below_b |= u64::from(k < bl) << i;
            in_b |= u64::from(k >= bl && k <= bh) << i;
        }
        for (count, word) in counts.iter_mut().zip([below_a, in_a, below_b, in_b]) {
            *count += word.count_ones();
        }
        a.mask.push(in_a);
        b.mask.push(in_b);
    }
    counts.map(|c| c as usize)
}

/// Nearest-rank P5 and P95 of a sequence of steps' values.
#[derive(Default)]
pub(crate) struct StepRanks {
    p5: Bracket,
    p95: Bracket,
    /// The length of the step the brackets were aimed for.
    len: Option<usize>,
    scratch: Vec<f64>,
    /// Steps answered from the brackets (the rest were selected afresh).
    bracketed: usize,
    /// Of those, steps answered after extending a bracket.
    extended: usize,
}

impl StepRanks {
    /// `[P5, P95]` of `values` (nearest rank in `f64::total_cmp` order);
    /// both NaN for no values.
    pub fn next(&mut self, values: &[f64]) -> [f64; 2] {
        let n = values.len();
        if n == 0 {
            return [f64::NAN; 2];
        }
        let (lo, hi) = (nearest_rank(n, 0.05), nearest_rank(n, 0.95));
        let mut held = [false; 2];
        if self.len == Some(n) {
            let (a, b) = (&mut self.p5, &mut self.p95);
            for retry in 0..=RETRIES {
                let c = sieve(values, a, b);
                held = [a.holds(lo, c[0], c[1]), b.holds(hi, c[2], c[3])];
                if held == [true, true] {
                    self.extended += usize::from(retry > 0);
                    break;
                }
                // a rank that drifted out of its bracket: extend the
                // bracket on the rank's side and sieve again
                let mut missed = [(&mut *a, held[0], lo), (&mut *b, held[1], hi)].into_iter();
                if retry == RETRIES || !missed.all(|(br, h, rank)| h || br.extend(rank)) {
                    break;
                }
            }
        }
        let [p5, p95] = match held {
            [true, true] => {
                let (a, b) = (&mut self.p5, &mut self.p95);
                a.gather(values);
                b.gather(values);
                self.bracketed += 1;
                [value(a.take(lo)), value(b.take(hi))]
            }
            _ => {
                self.scratch.clear();
                self.scratch.extend_from_slice(values);
                let fresh = percentiles_5_95(&mut self.scratch);
                // a bracket that missed (or was never aimed) widens: to at
                // least twice its answer's move and a twentieth of the
                // P5–P95 spread
                let floor = (fresh[1] - fresh[0]) / 20.0;
                let brackets = [&mut self.p5, &mut self.p95];
                for ((b, held), answer) in brackets.into_iter().zip(held).zip(fresh) {
                    if !held {
                        let moved = 2.0 * (answer - b.centre).abs();
                        b.width = (b.width * 2.0).max(floor).max(moved);
                    }
                }
                self.len = Some(n);
                fresh
            }
        };
        self.p5.aim(p5);
        self.p95.aim(p95);
        [p5, p95]
    }
}

/// Per-step P5 and P95 of stored sample traces (process mode's band), in
/// tasks of consecutive steps.
pub(crate) fn band_of_traces(traces: &[Vec<f32>]) -> (Vec<f64>, Vec<f64>) {
    let steps = traces.first().map_or(0, Vec::len);
    let tasks: Vec<Vec<[f64; 2]>> = (0..steps)
        .into_par_iter()
        .step_by(STEPS_PER_TASK)
        .map(|first| {
            let mut ranks = StepRanks::default();
            let mut column = Vec::with_capacity(traces.len());
            (first..steps.min(first + STEPS_PER_TASK))
                .map(|n| {
                    column.clear();
                    column.extend(traces.iter().map(|t| f64::from(t[n])));
                    ranks.next(&column)
                })
                .collect()
        })
        .collect();
    tasks.into_iter().flatten().map(|[a, b]| (a, b)).unzip()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn reference(values: &[f64]) -> [f64; 2] {
        percentiles_5_95(&mut values.to_vec())
    }

    fn same_bits(a: [f64; 2], b: [f64; 2]) -> bool {
        a[0].to_bits() == b[0].to_bits() && a[1].to_bits() == b[1].to_bits()
    }

    #[test]
    fn keys_order_as_total_cmp_and_give_back_the_value() {
        let xs = [
            f64::NEG_INFINITY,
            -1.5,
            -f64::MIN_POSITIVE / 4.0,
            -0.0,
            0.0,
            f64::MIN_POSITIVE / 4.0,
            2.0,
            f64::INFINITY,
            f64::NAN,
            -f64::NAN,
        ];
        for a in xs {
            assert_eq!(value(key(a)).to_bits(), a.to_bits());
            for b in xs {
                assert_eq!(key(a).cmp(&key(b)), a.total_cmp(&b), "{a} {b}");
            }
        }
    }

    /// Drifting samples with jumps (the bracket missed), ties, signed zeros
    /// and subnormals, at lengths where the ranks coincide: every step's
    /// answer has the bits of a fresh selection's.
    #[test]
    fn every_step_equals_a_fresh_selection() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for n in [1, 2, 19, 20, 21, 100, 1000] {
            let mut x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut ranks = StepRanks::default();
            for step in 0..400 {
                for v in x.iter_mut() {
                    *v += 0.01 * rng.random_range(-1.0..1.0);
                }
                let mut values = x.clone();
                match step % 50 {
                    10 => values
                        .iter_mut()
                        .for_each(|v| *v = (*v * 4.0).round() / 4.0),
                    20 => values.iter_mut().for_each(|v| *v *= -1e-310),
                    25 => values.iter_mut().for_each(|v| *v += 0.03),
                    30 => values.iter_mut().step_by(2).for_each(|v| *v = -0.0),
                    40 => values.iter_mut().for_each(|v| *v += 3.0),
                    _ => {}
                }
                let got = ranks.next(&values);
                assert!(same_bits(got, reference(&values)), "n {n} step {step}");
            }
            if n >= 100 {
                // the jumps and the steps after them are selected afresh,
                // the small shifts answered from extended brackets
                assert!(ranks.bracketed > 300, "n {n}: {}", ranks.bracketed);
                assert!(ranks.extended > 0, "n {n}: {}", ranks.extended);
            }
        }
    }

    /// A run starts at rest: every sample 0, then values that grow from
    /// nothing, each at its own rate (the brackets' width starts at 0).
    #[test]
    fn traces_that_start_at_rest_give_every_steps_selection() {
        let rates: Vec<f64> = (0..1000).map(|i| f64::from(i % 37) - 18.0).collect();
        let mut ranks = StepRanks::default();
        for step in 0..300 {
            let t = (f64::from(step) - 5.0).max(0.0) * 1e-3;
            let values: Vec<f64> = rates.iter().map(|r| r * t * t * (1.0 + r * t)).collect();
            assert!(
                same_bits(ranks.next(&values), reference(&values)),
                "step {step}"
            );
        }
        assert!(ranks.bracketed > 250, "{}", ranks.bracketed);
    }

    /// Brackets whose ends are values of the step (ties included), over
    /// 150 values (two full mask words and a part): the rank is held
    /// exactly when its element lies between the ends, the mask marks
    /// exactly the values inside, and the rank's key is that element.
    #[test]
    fn a_bracket_holds_a_rank_exactly_when_its_element_is_inside() {
        let values: Vec<f64> = (0..150)
            .map(|i| f64::from((i * 37) % 23) * 0.5 - 2.0)
            .collect();
        let mut sorted: Vec<i64> = values.iter().map(|&x| key(x)).collect();
        sorted.sort_unstable();
        let ends: Vec<i64> = (-6..=26).map(|v| key(f64::from(v) * 0.5 - 2.0)).collect();
        for &low in &ends {
            for &high in ends.iter().filter(|&&h| h >= low) {
                let mut b = Bracket {
                    low,
                    high,
                    ..Bracket::default()
                };
                let mut everything = Bracket {
                    low: i64::MIN,
                    high: i64::MAX,
                    ..Bracket::default()
                };
                let c = sieve(&values, &mut b, &mut everything);
                let inside: Vec<i64> = values
                    .iter()
                    .map(|&x| key(x))
                    .filter(|k| (low..=high).contains(k))
                    .collect();
                assert_eq!(c[0], values.iter().filter(|&&x| key(x) < low).count());
                assert_eq!(c[1], inside.len());
                assert_eq!(c[2..], [0, values.len()]);
                b.gather(&values);
                assert_eq!(b.inside, inside, "{low} {high}");
                everything.gather(&values);
                assert_eq!(everything.inside.len(), values.len());
                for (rank, &element) in sorted.iter().enumerate() {
                    let held = b.holds(rank, c[0], c[1]);
                    assert_eq!(held, (low..=high).contains(&element), "{low} {high} {rank}");
                    if held {
                        let mut taken = Bracket {
                            inside: b.inside.clone(),
                            below: b.below,
                            ..Bracket::default()
                        };
                        assert_eq!(taken.take(rank), element);
                    }
                }
            }
        }
    }

    #[test]
    fn a_step_of_another_length_starts_afresh() {
        let mut ranks = StepRanks::default();
        let a: Vec<f64> = (0..200).map(f64::from).collect();
        let b: Vec<f64> = (0..50).map(|i| f64::from(i) * 0.5).collect();
        assert_eq!(ranks.next(&a), reference(&a));
        assert_eq!(ranks.next(&b), reference(&b));
        assert_eq!(ranks.next(&a), reference(&a));
        assert!(ranks.next(&[]).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn the_band_of_traces_is_every_steps_selection() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let traces: Vec<Vec<f32>> = (0..300)
            .map(|_| {
                let phase: f32 = rng.random_range(0.0..6.0);
                (0..700).map(|n| (n as f32 * 0.01 + phase).sin()).collect()
            })
            .collect();
        let (p5, p95) = band_of_traces(&traces);
        for n in 0..700 {
            let column: Vec<f64> = traces.iter().map(|t| f64::from(t[n])).collect();
            assert!(same_bits([p5[n], p95[n]], reference(&column)), "step {n}");
        }
    }
}
