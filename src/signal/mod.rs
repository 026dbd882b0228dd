//! Ride-quality signal processing, independent of elevators
//! (docs/model.md §12): the Wd frequency weighting as a digital filter
//! ([`weighting`]), half-cycle peak-to-peak values with their max and A95
//! (`half_cycle`), the sample statistics the ride figures share
//! ([`stats`]: nearest-rank percentiles, spreads, the Wilson interval), and
//! the amplitude spectrum the plots show (`spectrum`).

pub(crate) mod half_cycle;
pub(crate) mod spectrum;
pub mod stats;
pub mod weighting;

pub use half_cycle::*;
pub use spectrum::amplitude_spectrum;
pub use stats::*;
pub use weighting::*;

#[cfg(test)]
mod tests;
