//! The named random streams of a run. Each purpose has its own ChaCha8 key,
//! derived from its seed and its name by SHA-256, and one stream per
//! sample: streams of different purposes are independent whatever the
//! seeds (`rail.seed == montecarlo.seed` correlates nothing), and a
//! sample's numbers do not depend on how many threads drew the others.
//!
//! The run's own rail noise keeps the generator it has always had
//! (`seed_from_u64(rail.seed)`, stream 0) so recorded rails replay.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// What a stream is drawn for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// Monte Carlo sample i's standard variables (seed: `montecarlo.seed`).
    MonteCarloParameters,
    /// Process-mode Monte Carlo sample i's rail noise (seed: `rail.seed`).
    SampleRailNoise,
    /// Ride-figure sample i's standard variables (seed: `ride.seed`).
    RideParameters,
    /// Process-mode ride sample i's rail noise (seed: `ride.seed`).
    RideRailNoise,
}

impl Purpose {
    fn tag(self) -> &'static [u8] {
        match self {
            Purpose::MonteCarloParameters => b"elevib/montecarlo/parameters",
            Purpose::SampleRailNoise => b"elevib/process/rail-noise",
            Purpose::RideParameters => b"elevib/ride/parameters",
            Purpose::RideRailNoise => b"elevib/ride/rail-noise",
        }
    }
}

/// Stream `stream` of `purpose` under `seed`.
pub(crate) fn stream(purpose: Purpose, seed: u64, stream: u64) -> ChaCha8Rng {
    let mut hash = Sha256::new();
    hash.update(purpose.tag());
    hash.update(seed.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(hash.finalize().into());
    rng.set_stream(stream);
    rng
}

/// The run's own rail noise: ChaCha8 from `seed_from_u64(rail.seed)`.
pub(crate) fn run_rail_noise(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn equal_seeds_give_unrelated_streams() {
        let draw = |mut r: ChaCha8Rng| -> Vec<u64> { (0..4).map(|_| r.next_u64()).collect() };
        let seed = 7;
        let params: Vec<Vec<u64>> = (0..3)
            .map(|i| draw(stream(Purpose::MonteCarloParameters, seed, i)))
            .collect();
        let noise: Vec<Vec<u64>> = (0..3)
            .map(|i| draw(stream(Purpose::SampleRailNoise, seed, i)))
            .collect();
        let rail = draw(run_rail_noise(seed));
        for p in &params {
            assert!(!noise.contains(p));
            assert_ne!(p, &rail);
        }
        for n in &noise {
            assert_ne!(n, &rail);
        }
        // and each stream is reproducible
        assert_eq!(
            params[1],
            draw(stream(Purpose::MonteCarloParameters, seed, 1))
        );
    }
}
