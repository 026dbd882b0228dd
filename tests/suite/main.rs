//! All integration tests in one binary (one link, shared helpers).

mod cli;
mod record;
mod replay;
mod schemas;
mod stochastic;
