//! Monte Carlo over the random car parameters (docs/model.md §8), the ground
//! truth the expansion is checked against.
//!
//! Sample i draws its ξ from ChaCha8 seeded with `montecarlo.seed`, stream i,
//! so a sample's numbers do not depend on which thread runs it. Samples are
//! accumulated in fixed chunks whose partial statistics are merged in chunk
//! order: the result is bit-identical for any thread count.

use super::basis::RandomVariable;
use crate::config::PARAMETERS;
use crate::model::ModelError;
use crate::model::batch::{LANES, Lane, LaneGroup};
use crate::random::Purpose;
use rayon::prelude::*;

/// Samples per chunk: the unit of parallel work and of progress reports.
pub(crate) const CHUNK: usize = 32;
/// Chunks computed at once before they are merged (bounds the memory of a
/// large Monte Carlo run to this many per-step accumulators).
pub(crate) const CHUNKS_IN_FLIGHT: usize = 64;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MonteCarloError {
    #[error(
        "Monte Carlo sample {sample}: {name} = {value} is not positive; lower random.{name}.cv"
    )]
    NonPhysical {
        sample: usize,
        name: &'static str,
        value: f64,
    },
    #[error("Monte Carlo sample {sample}: {message}")]
    Model { sample: usize, message: String },
}

/// Pointwise statistics of a sampled time history.
#[derive(Debug, Clone, PartialEq)]
pub struct McResult {
    pub samples: usize,
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    /// Standard error of the mean, sd/√N.
    pub se_mean: Vec<f64>,
    /// Standard error of the SD, sd/√(2(N−1)) (normal approximation).
    pub se_sd: Vec<f64>,
}

/// Running mean and sum of squared deviations (Welford; merged by Chan et al.).
#[derive(Debug, Clone)]
pub struct Accumulator {
    n: usize,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Accumulator {
    pub fn new(len: usize) -> Self {
        Self {
            n: 0,
            mean: vec![0.0; len],
            m2: vec![0.0; len],
        }
    }

    /// Back to no samples, as `new` leaves it.
    fn reset(&mut self) {
        self.n = 0;
        self.mean.fill(0.0);
        self.m2.fill(0.0);
    }

    pub fn push(&mut self, x: &[f64]) {
        self.n += 1;
        let inv_n = 1.0 / self.n as f64;
        for ((m, s), &v) in self.mean.iter_mut().zip(&mut self.m2).zip(x) {
            let d = v - *m;
            *m += d * inv_n;
            *s += d * (v - *m);
        }
    }

    /// [`Accumulator::push`] of the first `cars` lanes of a lane-layout
    /// history, lane by lane: the same operations in the same order, so
    /// the statistics are bit-identical to pushing each car's history.
    pub(crate) fn push_lanes(&mut self, by_step: &[Lane], cars: usize) {
        push_lanes(self, by_step, cars);
    }

    pub fn merge(&mut self, other: &Accumulator) {
        if other.n == 0 {
            return;
        }
        let (na, nb) = (self.n as f64, other.n as f64);
        let n = na + nb;
        for i in 0..self.mean.len() {
            let d = other.mean[i] - self.mean[i];
            self.mean[i] += d * nb / n;
            self.m2[i] += other.m2[i] + d * d * na * nb / n;
        }
        self.n += other.n;
    }

    pub fn finish(self) -> McResult {
        let n = self.n as f64;
        let sd: Vec<f64> = self
            .m2
            .iter()
            .map(|s| {
                if self.n > 1 {
                    (s / (n - 1.0)).sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        McResult {
            samples: self.n,
            se_mean: sd.iter().map(|s| s / n.sqrt()).collect(),
            se_sd: sd
                .iter()
                .map(|s| {
                    if self.n > 1 {
                        s / (2.0 * (n - 1.0)).sqrt()
                    } else {
                        0.0
                    }
                })
                .collect(),
            mean: self.mean,
            sd,
        }
    }
}

// Compiled per SIMD level: sixteen steps at a time, each car's values of
// them gathered side by side, so the per-step recurrences of consecutive
// steps (independent of each other) run as vectors. Each step's chain over
// the cars is a subtract, a multiply and an add long; two vectors of steps
// keep two chains in flight (52 → 23 ms for 10⁴ samples; four vectors are
// slower again). Lanes and steps are indexed by position on purpose: the
// same index across arrays is what the compiler vectorises.
#[allow(clippy::needless_range_loop)]
#[multiversion::multiversion(targets = "simd")]
fn push_lanes(acc: &mut Accumulator, by_step: &[Lane], cars: usize) {
    const W: usize = 2 * LANES;
    let len = acc.mean.len().min(by_step.len());
    let blocks = len / W;
    for b in 0..blocks {
        let at = b * W..(b + 1) * W;
        let steps: &[Lane; W] = by_step[at.clone()].try_into().expect("a whole block");
        let mean: &mut [f64; W] = (&mut acc.mean[at.clone()])
            .try_into()
            .expect("a whole block");
        let m2: &mut [f64; W] = (&mut acc.m2[at]).try_into().expect("a whole block");
        // the block's statistics in registers, its values turned car by car
        // (a car's sixteen steps side by side) before the recurrences
        let (mut m, mut q) = (*mean, *m2);
        let by_car: [[f64; W]; LANES] =
            std::array::from_fn(|s| std::array::from_fn(|j| steps[j][s]));
        for (s, v) in by_car.iter().enumerate().take(cars) {
            let inv_n = 1.0 / (acc.n + s + 1) as f64;
            for j in 0..W {
                let d = v[j] - m[j];
                m[j] += d * inv_n;
                q[j] += d * (v[j] - m[j]);
            }
        }
        (*mean, *m2) = (m, q);
    }
    for n in blocks * W..len {
        for s in 0..cars {
            let inv_n = 1.0 / (acc.n + s + 1) as f64;
            let v = by_step[n][s];
            let d = v - acc.mean[n];
            acc.mean[n] += d * inv_n;
            acc.m2[n] += d * (v - acc.mean[n]);
        }
    }
    acc.n += cars;
}

/// What a chunk's responses hand the statistics: every sample's history, in
/// sample order.
pub trait ChunkHistories {
    /// Samples in the chunk.
    fn samples(&self) -> usize;
    /// Push every sample's history into `acc`, in sample order.
    fn accumulate(&self, acc: &mut Accumulator);
}

impl ChunkHistories for Vec<Vec<f64>> {
    fn samples(&self) -> usize {
        self.len()
    }

    fn accumulate(&self, acc: &mut Accumulator) {
        self.iter().for_each(|h| acc.push(h));
    }
}

impl ChunkHistories for Vec<LaneGroup> {
    fn samples(&self) -> usize {
        self.iter().map(|g| g.cars).sum()
    }

    fn accumulate(&self, acc: &mut Accumulator) {
        self.iter().for_each(|g| acc.push_lanes(&g.accel, g.cars));
    }
}

/// Draw Monte Carlo sample i's parameters (means where they are not random).
pub fn sample_parameters(
    means: [f64; PARAMETERS],
    vars: &[RandomVariable],
    seed: u64,
    sample: usize,
) -> Result<[f64; PARAMETERS], MonteCarloError> {
    sample_parameters_of(Purpose::MonteCarloParameters, means, vars, seed, sample)
}

/// Draw sample i's parameters from the streams of `purpose`.
pub(crate) fn sample_parameters_of(
    purpose: Purpose,
    means: [f64; PARAMETERS],
    vars: &[RandomVariable],
    seed: u64,
    sample: usize,
) -> Result<[f64; PARAMETERS], MonteCarloError> {
    let mut rng = crate::random::stream(purpose, seed, sample as u64);
    let mut p = means;
    for v in vars {
        let value = v.value(v.family.sample(&mut rng));
        if value <= 0.0 {
            return Err(MonteCarloError::NonPhysical {
                sample,
                name: v.name(),
                value,
            });
        }
        p[v.parameter.index()] = value;
    }
    Ok(p)
}

/// Run `samples` samples: `response(i, car)` returns sample i's time history
/// (length `len`). `progress(done)` is called after every chunk.
pub fn run(
    samples: usize,
    len: usize,
    seed: u64,
    means: [f64; PARAMETERS],
    vars: &[RandomVariable],
    responses: impl Fn(&[Sample]) -> Result<Vec<Vec<f64>>, (usize, ModelError)> + Sync,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<McResult, MonteCarloError> {
    let draw = Draw {
        purpose: Purpose::MonteCarloParameters,
        seed,
        means,
    };
    let ignore = |chunk: &[Sample], _: &Vec<Vec<f64>>| vec![(); chunk.len()];
    run_observed(0..samples, len, &draw, vars, responses, ignore, progress).map(|(mc, _)| mc)
}

/// Where a sampling run draws its parameters from.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Draw {
    pub purpose: Purpose,
    pub seed: u64,
    pub means: [f64; PARAMETERS],
}

/// One sample: its index and its parameters.
pub(crate) type Sample = (usize, [f64; PARAMETERS]);

/// [`run`], also returning what `observe` makes of every sample, in sample
/// order (the ride figures of each sample, say). `responses` and `observe`
/// get the samples of a chunk at once (so they can work on them together):
/// `responses` returns their histories in order (as vectors, or in lane
/// layout), or the position of the one that failed; `observe(samples,
/// histories)` one value per sample.
pub(crate) fn run_observed<O: Send, H: ChunkHistories>(
    samples: std::ops::Range<usize>,
    len: usize,
    draw: &Draw,
    vars: &[RandomVariable],
    responses: impl Fn(&[Sample]) -> Result<H, (usize, ModelError)> + Sync,
    observe: impl Fn(&[Sample], &H) -> Vec<O> + Sync,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(McResult, Vec<O>), MonteCarloError> {
    // chunks of CHUNK from the range's start
    let (first, samples_end) = (samples.start, samples.end);
    let samples = samples_end.saturating_sub(first);
    let chunks = samples.div_ceil(CHUNK);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let mut total = Accumulator::new(len);
    let mut observed = Vec::with_capacity(samples);
    // Chunks run in parallel a batch at a time and merge in chunk order:
    // memory stays at CHUNKS_IN_FLIGHT accumulators and the result is the
    // same whatever the thread count. The accumulators are reused from
    // batch to batch: freed, their 6 MB went back to the system and was
    // faulted in again page by page for the next batch.
    let mut in_flight: Vec<(Accumulator, Vec<O>)> = Vec::new();
    for batch in (0..chunks).step_by(CHUNKS_IN_FLIGHT) {
        let ids = batch..(batch + CHUNKS_IN_FLIGHT).min(chunks);
        let count = ids.len();
        in_flight.resize_with(count.max(in_flight.len()), || {
            (Accumulator::new(len), Vec::with_capacity(CHUNK))
        });
        in_flight[..count]
            .par_iter_mut()
            .zip(ids.into_par_iter())
            .map(|((acc, seen), c)| {
                acc.reset();
                seen.clear();
                let chunk: Vec<Sample> = (first + c * CHUNK
                    ..(first + (c + 1) * CHUNK).min(samples_end))
                    .map(|i| {
                        sample_parameters_of(draw.purpose, draw.means, vars, draw.seed, i)
                            .map(|p| (i, p))
                    })
                    .collect::<Result<_, _>>()?;
                // a lane group at a time, so its histories (800 kB for the
                // default run) are still in the core's cache when the
                // statistics and `observe` read them; samples are pushed in
                // the same order as a whole chunk at once would be
                for part in chunk.chunks(LANES) {
                    let histories = responses(part).map_err(|(k, e)| MonteCarloError::Model {
                        sample: part[k].0,
                        message: e.to_string(),
                    })?;
                    debug_assert_eq!(histories.samples(), part.len());
                    histories.accumulate(acc);
                    seen.extend(observe(part, &histories));
                }
                let n = done.fetch_add(acc.n, std::sync::atomic::Ordering::Relaxed) + acc.n;
                progress(n);
                Ok(())
            })
            .collect::<Result<(), MonteCarloError>>()?;
        for (acc, seen) in &mut in_flight[..count] {
            total.merge(acc);
            observed.append(seen);
        }
    }
    Ok((total.finish(), observed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_pushes_are_bit_identical_to_pushing_each_history() {
        // 37 steps (two blocks of 16 and a remainder), two groups: 8 cars and 5
        let steps = 37;
        let value = |car: usize, n: usize| ((car * 31 + n * 7) as f64 * 0.37).sin() * 1e-2;
        let group = |first: usize, cars: usize| -> Vec<Lane> {
            (0..steps)
                .map(|n| std::array::from_fn(|s| value(first + s.min(cars - 1), n)))
                .collect()
        };
        let mut by_lanes = Accumulator::new(steps);
        by_lanes.push_lanes(&group(0, 8), 8);
        by_lanes.push_lanes(&group(8, 5), 5);
        let mut one_by_one = Accumulator::new(steps);
        for car in 0..13 {
            one_by_one.push(&(0..steps).map(|n| value(car, n)).collect::<Vec<_>>());
        }
        assert_eq!(by_lanes.n, 13);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&by_lanes.mean), bits(&one_by_one.mean));
        assert_eq!(bits(&by_lanes.m2), bits(&one_by_one.m2));
        assert!(one_by_one.m2.iter().all(|&m| m > 0.0));
    }

    #[test]
    fn batches_reusing_their_accumulators_merge_as_fresh_chunks_do() {
        // Three batches of chunks in flight, the last one short, so every
        // accumulator of the first batch is reused twice.
        let samples = 2 * CHUNKS_IN_FLIGHT * CHUNK + 45;
        let len = 5;
        let history = |i: usize| -> Vec<f64> {
            (0..len)
                .map(|n| ((i * 13 + n * 5) as f64 * 0.71).sin() * (1 + n) as f64)
                .collect()
        };
        let draw = Draw {
            purpose: Purpose::MonteCarloParameters,
            seed: 1,
            means: [1.0; PARAMETERS],
        };
        let (mc, seen) = run_observed(
            0..samples,
            len,
            &draw,
            &[],
            |part| Ok(part.iter().map(|&(i, _)| history(i)).collect::<Vec<_>>()),
            |part, _| part.iter().map(|&(i, _)| i).collect(),
            &|_| {},
        )
        .unwrap();
        assert_eq!(seen, (0..samples).collect::<Vec<_>>());
        let mut total = Accumulator::new(len);
        for chunk in (0..samples).collect::<Vec<_>>().chunks(CHUNK) {
            let mut fresh = Accumulator::new(len);
            chunk.iter().for_each(|&i| fresh.push(&history(i)));
            total.merge(&fresh);
        }
        let expected = total.finish();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&mc.mean), bits(&expected.mean));
        assert_eq!(bits(&mc.sd), bits(&expected.sd));
    }

    #[test]
    fn chunked_merge_equals_direct_statistics() {
        let data: Vec<Vec<f64>> = (0..100).map(|i| vec![i as f64, (i as f64).sin()]).collect();
        let mut whole = Accumulator::new(2);
        data.iter().for_each(|d| whole.push(d));
        let mut merged = Accumulator::new(2);
        for chunk in data.chunks(7) {
            let mut a = Accumulator::new(2);
            chunk.iter().for_each(|d| a.push(d));
            merged.merge(&a);
        }
        let (w, m) = (whole.finish(), merged.finish());
        let direct_mean = 49.5;
        let direct_var = (0..100).map(|i| (i as f64 - 49.5).powi(2)).sum::<f64>() / 99.0;
        assert!((w.mean[0] - direct_mean).abs() < 1e-12);
        assert!((w.sd[0] - direct_var.sqrt()).abs() < 1e-12);
        for i in 0..2 {
            assert!((w.mean[i] - m.mean[i]).abs() < 1e-12);
            assert!((w.sd[i] - m.sd[i]).abs() < 1e-12);
        }
    }
}
