//! `elevib simulate`: run a scenario, record it, report.

use super::{OutputArgs, ScenarioArgs, check_overwrite, create_atomically, write_atomically};
use anyhow::{Context, Result};
use clap::Args;
use elevib::model::Model;
use elevib::record::writer::{RecordOptions, write_run};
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
    /// The run's MCAP file.
    #[arg(
        short = 'o',
        long = "output",
        value_name = "FILE.mcap",
        default_value = "run.mcap"
    )]
    pub mcap: PathBuf,
    /// Overwrite the MCAP file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Do not write an MCAP file.
    #[arg(long, conflicts_with_all = ["force"])]
    pub no_record: bool,
    /// Keep every N-th step on the per-step channels (and the last step).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub record_every: u64,
}

impl SimulateArgs {
    /// The command line as recorded in the file: overrides and options, no paths.
    fn recorded_command(&self) -> String {
        let mut parts = vec!["elevib simulate".to_string()];
        if self.scenario.config.is_some() {
            parts.push("--config <file>".to_string());
        }
        parts.extend(self.scenario.overrides.iter().map(|o| format!("--set {o}")));
        if self.record_every != 1 {
            parts.push(format!("--record-every {}", self.record_every));
        }
        parts.join(" ")
    }
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let scenario = args.scenario.resolve()?;
    if args.print_config {
        println!("{scenario}");
        return Ok(());
    }
    if !args.no_record {
        check_overwrite(&args.mcap, args.force)?;
    }
    let model = Model::build(&scenario, None).context("cannot set up the run")?;
    let deterministic = model.deterministic_response()?;
    let bar = args
        .output
        .progress(scenario.montecarlo.samples as u64, "Monte Carlo");
    let result = stochastic::analyse(&model, &|done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let report = Report::new(&model, &deterministic, &result);
    if !args.no_record {
        let options = RecordOptions {
            record_every: args.record_every as usize,
            command_line: args.recorded_command(),
            rail_source: "generated".to_string(),
            extra_metadata: Default::default(),
        };
        create_atomically(&args.mcap, |w| {
            write_run(w, &model, &result, &report, &options)
                .with_context(|| format!("cannot record the run to {}", args.mcap.display()))
        })?;
    }
    if let Some(path) = &args.report {
        let json = serde_json::to_vec_pretty(&report).context("cannot encode the report")?;
        write_atomically(path, &json)?;
    }
    print!("{}", report.summary_table());
    if !args.no_record {
        println!("recorded to {}", args.mcap.display());
    }
    Ok(())
}
