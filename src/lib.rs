//! # elevib — composite random vibration of a high-speed elevator car
//!
//! A 2-DOF car (lateral x, rotation θ) on rolling guide shoes with the Hertz
//! force law, driven by rail irregularity, with random car parameters handled
//! by polynomial chaos (Galerkin projection, Wilson-θ integration) and checked
//! against Monte Carlo. Its numerics are in docs/model.md; the modules:
//!
//! - [`config`]: the scenario (defaults = the paper's case), its paths, overrides;
//! - [`validate`]: the one validation pass, its ranges, sizes and memory footprint;
//! - [`model`]: shoe, rail, motion, car, excitation;
//! - [`integrate`]: Wilson-θ and Newmark for any linear second-order system;
//! - [`sparse`]: block-CSR Kronecker sums, preconditioners, PCG;
//! - [`stochastic`]: bases, Galerkin system, Monte Carlo, excitation variance;
//! - [`measured`]: measured rides — meter CSV import, rating, comparison with a prediction;
//! - [`calibrate`]: the random parameters updated by a measured ride;
//! - [`replay`]: a recorded file's rail and scenario for a re-run, and the comparison;
//! - [`record`]: the MCAP run files, their writer and reader;
//! - [`report`]: the run summary and the machine-readable report;
//! - [`output`]: atomic writes, stale temporaries, folder locks;
//! - [`text`]: numbers and echoed input in messages.
//!
//! ```
//! use elevib::{config::Scenario, model::Model, stochastic};
//! let scenario = Scenario::default().with_overrides(&["motion.duration=1.0"]).unwrap();
//! let model = Model::build(&scenario.validate().unwrap(), None).unwrap();
//! let result = stochastic::response(&model, &|_| {}).unwrap();
//! assert_eq!(result.mean.len(), 1001);
//! assert!(result.sd.iter().all(|s| *s >= 0.0));
//! ```

pub mod calibrate;
pub mod campaign;
pub mod config;
pub(crate) mod csv_input;
pub mod export;
pub mod integrate;
pub(crate) mod kinematics;
pub mod measured;
pub mod model;
pub mod output;
pub mod plot;
pub mod progress;
pub mod quadrature;
pub mod random;
pub mod record;
pub mod replay;
pub mod report;
pub mod signal;
pub mod sparse;
pub mod stochastic;
pub mod survey;
pub mod text;
pub mod validate;

/// The version written into every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
