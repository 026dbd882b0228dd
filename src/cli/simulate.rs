//! `elevib simulate`: run a scenario, record it, report.

use super::{OutputArgs, ScenarioArgs, run_and_record};
use anyhow::{Context, Result};
use clap::Args;
use elevib::model::Model;
use elevib::record::writer::RecordOptions;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib simulate -o run.mcap                                # the paper's case, recorded
  elevib simulate --no-record --set random.l1.cv=0.005       # Table 1, smaller scatter
  elevib simulate --no-record --set montecarlo.samples=10000 # check against Monte Carlo
  elevib simulate --no-record --set ride.limit_mg=40 --plot plots
  elevib simulate --set motion.profile=trapezoid --set motion.travel=60 -o trip.mcap
  elevib paths                                               # every --set path, unit, default

Figures print in m/s² and mg (1 mg = 9.80665e-3 m/s²). Every output is
checked before the run computes and all appear together at the end.")]
pub struct SimulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// Print the fully resolved scenario as JSON and exit.
    #[arg(long)]
    pub print_config: bool,
    /// The run's MCAP file.
    #[arg(
        short = 'o',
        long = "output",
        value_name = "FILE.mcap",
        default_value = "run.mcap"
    )]
    pub mcap: PathBuf,
    /// Do not write an MCAP file.
    #[arg(long)]
    pub no_record: bool,
}

/// The command line as recorded in a file: overrides and options, no paths.
pub fn recorded_command(name: &str, scenario: &ScenarioArgs, output: &OutputArgs) -> String {
    let mut parts = vec![format!("elevib {name}")];
    if scenario.config.is_some() {
        parts.push("--config <file>".to_string());
    }
    parts.extend(scenario.overrides.iter().map(|o| format!("--set {o}")));
    if output.record_every != 1 {
        parts.push(format!("--record-every {}", output.record_every));
    }
    parts.join(" ")
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let scenario = args.scenario.resolve()?;
    if args.print_config {
        println!("{}", scenario.scenario());
        return Ok(());
    }
    let model = Model::build(&scenario, None).context("cannot set up the run")?;
    let mcap = (!args.no_record).then_some(args.mcap.as_path());
    let record = RecordOptions {
        record_every: args.output.record_every as usize,
        encoding: args.output.encoding(),
        command_line: recorded_command("simulate", &args.scenario, &args.output),
        rail_source: elevib::record::RailSource::Generated,
        extra_metadata: Default::default(),
    };
    let report = run_and_record(&model, &args.output, mcap, record, None)?;
    print!("{}", super::summary::summary_table(&report));
    if let Some(path) = mcap {
        println!("recorded to {}", path.display());
    }
    Ok(())
}
