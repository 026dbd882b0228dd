//! `elevib calibrate`: the random parameters updated by a measured ride.

use super::{OutputArgs, ScenarioArgs, check_overwrite, run_amend_and_record};
use anyhow::{Context, Result};
use clap::Args;
use elevib::measured::comparison::Alignment;
use elevib::model::Model;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib calibrate survey.mcap --ride ride.mcap --set random.l1.cv=0 --set random.l2.cv=0 \\
      --set random.k.cv=0.1 --set random.c.cv=0.2 --plot calibration-plots
  elevib calibrate survey.mcap --ride ride.mcap --write-scenario recentred.json
  elevib calibrate survey.mcap --ride ride.mcap --config recentred.json   # refine further

The scenario's random parameters (any of m, J, k, c, l1, l2, shoe_E, shoe_k)
with their distributions are the prior; the measured lateral axis
(measured.axis) over the ride window is the data, the lag a parameter too;
calibration.noise_mg fixes the noise, calibration.stride thins the samples,
calibration.draws sets the chains' length (docs/calibration.md).")]
pub struct CalibrateArgs {
    /// A run file or an imported survey (MCAP): the rail.
    pub input: PathBuf,
    /// The measured ride (`elevib import-ride`).
    #[arg(long, value_name = "RIDE.mcap")]
    pub ride: PathBuf,
    /// Output run file; default `<input name>.calibration.mcap` here.
    #[arg(short = 'o', long = "output", value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// Topic of the rail profile.
    #[arg(long, default_value = "/rail/profile")]
    pub rail_topic: String,
    /// Write the scenario re-centred on the posterior (means and SDs, normal).
    #[arg(long, value_name = "FILE.json")]
    pub write_scenario: Option<PathBuf>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// Do not write an MCAP file.
    #[arg(long)]
    pub no_record: bool,
}

pub fn run(args: CalibrateArgs) -> Result<()> {
    let name = args.input.display().to_string();
    let bytes = std::fs::read(&args.input).with_context(|| format!("cannot read {name}"))?;
    let input = elevib::replay::load(&bytes, &name, &args.rail_topic)?;
    if let Some(w) = &input.truncated {
        anyhow::bail!("{w}; calibrate needs an intact file");
    }
    let scenario = super::analyse::resolve(input.scenario.clone(), &args.scenario)?;
    if let Some(path) = &args.write_scenario {
        check_overwrite(path, args.output.force)?;
    }
    let model = Model::build(&scenario, Some(&input.rail))
        .with_context(|| format!("cannot run on the rail of {name}"))?;
    let mcap = args
        .mcap
        .clone()
        .unwrap_or_else(|| default_output(&args.input));
    let mut record = super::analyse::record_options(
        "calibrate",
        (&args.input, &bytes),
        &input,
        &args.scenario,
        &args.output,
    );
    let ride = super::analyse::measured_ride(&args.ride, &mut record)?;
    let measured = elevib::report::measured::MeasuredInput {
        ride: &ride,
        alignment: Alignment::Search {
            max_lag: model.scenario.measured.max_lag,
        },
    };
    let target = (!args.no_record).then_some(mcap.as_path());
    let mut recentred = None;
    let quiet = args.output.quiet;
    let report = run_amend_and_record(
        &model,
        &args.output,
        target,
        record,
        Some(measured),
        |result, report| {
            let lag = report.measured.as_ref().map_or(0.0, |m| m.lag_s);
            let bar = super::progress_bar(quiet);
            let outcome = elevib::calibrate::calibrate(
                &model,
                Some(&input.rail),
                result,
                &ride,
                lag,
                &|stage| super::follow(&bar, stage),
            )
            .context("cannot calibrate")?;
            bar.finish_and_clear();
            let plots = elevib::plot::calibration::all(report, &outcome)?;
            recentred = Some(outcome.scenario.clone());
            report.calibration = Some(outcome.calibration);
            Ok(plots)
        },
    )?;
    print!("{}", super::summary::summary_table(&report));
    print_calibration(&report, &args.ride);
    if let (Some(path), Some(s)) = (&args.write_scenario, recentred) {
        write_recentred(path, &s, args.output.force)?;
    }
    if !args.no_record {
        println!("recorded to {}", mcap.display());
    }
    Ok(())
}

/// `<input>.calibration.mcap` beside the input.
fn default_output(input: &Path) -> PathBuf {
    let stem = super::analyse::default_output(input);
    PathBuf::from(
        stem.to_string_lossy()
            .replace(".analysis.mcap", ".calibration.mcap"),
    )
}

/// The measured ride's lines and the calibration's, prior beside posterior.
fn print_calibration(report: &elevib::report::Report, ride: &Path) {
    println!();
    println!("measured ride ({}):", ride.display());
    for line in report.measured_lines() {
        println!("  {line}");
    }
    if let Some(c) = &report.calibration {
        println!();
        println!("calibration (prior → posterior):");
        for line in c.describe() {
            println!("  {line}");
        }
    }
}

/// The scenario re-centred on the posterior, written atomically.
fn write_recentred(path: &Path, s: &elevib::config::Scenario, force: bool) -> Result<()> {
    let text = serde_json::to_string_pretty(s)?;
    elevib::output::create_atomically(path, elevib::output::Replace::from_force(force), |w| {
        std::io::Write::write_all(w, text.as_bytes())
    })
    .with_context(|| format!("cannot write {}", path.display()))?;
    println!("re-centred scenario written to {}", path.display());
    Ok(())
}
