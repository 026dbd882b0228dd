//! `elevib simulate`: run a scenario and report.

use super::{OutputArgs, ScenarioArgs, write_atomically};
use anyhow::{Context, Result};
use clap::Args;
use elevib::model::Model;
use elevib::report::Report;
use elevib::stochastic;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// Print the fully resolved scenario as JSON and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Write the machine-readable report (schemas/report.schema.json).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let scenario = args.scenario.resolve()?;
    if args.print_config {
        println!("{scenario}");
        return Ok(());
    }
    let model = Model::build(&scenario, None).context("cannot set up the run")?;
    let deterministic = model.deterministic_response()?;
    let bar = args
        .output
        .progress(scenario.montecarlo.samples as u64, "Monte Carlo");
    let result = stochastic::analyse(&model, &|done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let report = Report::new(&model, &deterministic, &result);
    if let Some(path) = &args.report {
        let json = serde_json::to_vec_pretty(&report).context("cannot encode the report")?;
        write_atomically(path, &json)?;
    }
    print!("{}", report.summary_table());
    Ok(())
}
