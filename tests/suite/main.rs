//! All integration tests in one binary (one link, shared helpers).

mod architecture;
mod calibration;
mod campaign;
mod cli;
mod everyday;
mod expansion;
mod figure_sobol;
mod hardening;
mod lanes;
mod measured;
mod packed;
mod pins;
mod readme;
mod record;
mod replay;
mod ride;
mod sampling;
mod schemas;
mod stochastic;
mod util;
mod viewer_schemas;

#[path = "../common/lz4.rs"]
mod common;
