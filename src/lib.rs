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
//! - [`report`]: a whole run (`report::run`) and its machine-readable report;
//! - [`output`]: atomic writes, stale temporaries, folder locks;
//! - [`text`]: numbers, echoed input, warnings in words and error chains.
//!
//! A run from a library: scenario → validation → model → run (expansion,
//! ride verdict) → report → run file, read back.
//!
//! ```
//! use elevib::{config::Scenario, model::Model, record, report};
//! let scenario = Scenario::default()
//!     .with_overrides(&["motion.duration=2.0", "montecarlo.samples=0"])
//!     .unwrap();
//! let model = Model::build(&scenario.validate().unwrap(), None).unwrap();
//! let (result, report) = report::run(&model, &|_| {}).unwrap();
//! assert_eq!(result.mean.len(), 2001);
//! assert!(result.sd.iter().all(|s| *s >= 0.0));
//! // the ride figures' distribution and P(exceed) of the limit
//! let ride = &report.ride;
//! assert!(ride.distribution.max_pkpk.p5 <= ride.distribution.max_pkpk.p95);
//! assert!((0.0..=1.0).contains(&ride.exceedance.probability));
//! // a run file in memory, and what a reader finds in it
//! let options = record::writer::RecordOptions { record_every: 1, ..Default::default() };
//! let file = std::io::Cursor::new(Vec::new());
//! let file = record::writer::write_run(file, &model, &result, &report, &options).unwrap();
//! let recording = record::reader::read(file.get_ref()).unwrap();
//! let steps = recording.topic_messages(record::RESPONSE_ACCELERATION.topic).count();
//! assert_eq!(steps, 2001);
//! ```

pub mod calibrate;
pub mod campaign;
pub mod config;
pub(crate) mod csv_input;
pub mod export;
pub mod integrate;
pub(crate) mod kinematics;
pub mod measured;
pub mod memory;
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
