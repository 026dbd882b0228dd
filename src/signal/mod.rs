//! Ride-quality signal processing, independent of elevators
//! (docs/model.md §12): the Wd frequency weighting as a digital filter
//! ([`weighting`]), half-cycle peak-to-peak values with their max and A95
//! (`half_cycle`), and the sample statistics the ride figures share
//! ([`stats`]: nearest-rank percentiles, spreads, the Wilson interval).

pub(crate) mod half_cycle;
pub mod stats;
pub mod weighting;

pub use half_cycle::*;
pub use stats::*;
pub use weighting::*;

#[cfg(test)]
mod tests;
