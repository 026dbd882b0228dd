//! Command-line structure (clap) and what the subcommands share.

mod analyse;
mod calibrate;
mod campaign;
mod convert;
mod export;
mod import;
mod import_ride;
mod inspect;
mod rate;
mod simulate;
mod summary;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use elevib::config::{Scenario, Validated};
use std::io::{IsTerminal, Write};
use std::path::Path;

#[derive(Debug, Parser)]
#[command(
    name = "elevib",
    version,
    about = "Composite random vibration of a high-speed elevator car"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario: mean and SD of the car-floor acceleration.
    Simulate(simulate::SimulateArgs),
    /// Show an MCAP file's channels, scenario and integrity (CRCs, indexes, schemas).
    Inspect(inspect::InspectArgs),
    /// Import a measured rail survey (CSV) as an MCAP rail profile.
    Import(import::ImportArgs),
    /// Import a ride-quality meter's recording (CSV) as an MCAP measured ride.
    ImportRide(import_ride::ImportRideArgs),
    /// Rate a measured ride (or a run file) by its ISO 18738-1 ride figures.
    Rate(rate::RateArgs),
    /// Re-run the stochastic response on the rail of a recorded MCAP file.
    Analyse(analyse::AnalyseArgs),
    /// Update the random parameters by a measured ride (Bayesian, on the surrogate).
    Calibrate(calibrate::CalibrateArgs),
    /// Run a campaign of variants (parallel, shardable, resumable), or merge shards.
    Campaign(campaign::CampaignArgs),
    /// Write a recording's channels as CSV files (one per channel, units in the header).
    Export(export::ExportArgs),
    /// Rewrite an MCAP file as JSON (for Foxglove) or packed (for archives), losslessly.
    Convert(convert::ConvertArgs),
    /// List every scenario path (for --set and scenario files) with its type, unit, default and range.
    #[command(after_help = "Examples:
  elevib paths                          every path, its type, unit, default and range
  elevib paths | grep ride.             the ride verdict's paths
  elevib simulate --set ride.samples=5000 --set ride.limit_mg=40   set two of them")]
    Paths,
}

/// The scenario a command runs: defaults, then a file, then overrides.
#[derive(Debug, Args, Clone, Default)]
pub struct ScenarioArgs {
    /// Scenario file (JSON, see schemas/scenario.schema.json); defaults otherwise.
    #[arg(long, value_name = "FILE.json")]
    pub config: Option<std::path::PathBuf>,
    /// Override one field, e.g. --set random.l1.cv=0.005 (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
}

impl ScenarioArgs {
    /// The validated scenario.
    pub fn resolve(&self) -> Result<Validated> {
        let base = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read scenario file {}", path.display()))?;
                Scenario::from_json(&text, &path.display().to_string())?
            }
            None => Scenario::default(),
        };
        Ok(base.with_overrides(&self.overrides)?.validate()?)
    }
}

/// Output flags shared by the commands that compute.
#[derive(Debug, Args, Clone, Default)]
pub struct OutputArgs {
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write the machine-readable report (schemas/report.schema.json).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<std::path::PathBuf>,
    /// Write SVG plots (acceleration band, ride histogram, Sobol indices, rail profile, shoe force law) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<std::path::PathBuf>,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
    /// Keep every N-th step on the per-step channels (and the last step).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = at_least_one)]
    pub record_every: u64,
    /// How the run file stores its per-step channels: `json`, one message a
    /// step (Foxglove and every MCAP tool read it), or `packed`, lossless
    /// blocks a quarter of the size for archives (`elevib convert` turns
    /// them back into JSON).
    #[arg(long, value_name = "ENC", value_enum, default_value_t = EncodingArg::Json)]
    pub encoding: EncodingArg,
}

impl OutputArgs {
    pub fn encoding(&self) -> elevib::record::writer::Encoding {
        self.encoding.into()
    }
}

/// `--encoding`: how a run file stores its per-step channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum EncodingArg {
    /// One JSON message a step (Foxglove and every MCAP tool read it).
    #[default]
    Json,
    /// Lossless columnar blocks, a quarter of the size, for archives.
    Packed,
}

impl From<EncodingArg> for elevib::record::writer::Encoding {
    fn from(e: EncodingArg) -> Self {
        match e {
            EncodingArg::Json => Self::Json,
            EncodingArg::Packed => Self::Packed,
        }
    }
}

impl std::fmt::Display for EncodingArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EncodingArg::Json => "json",
            EncodingArg::Packed => "packed",
        })
    }
}

/// Run the stochastic analysis of a model and write what was asked for:
/// the MCAP run file, the report, the plots. Returns the report.
pub fn run_and_record(
    model: &elevib::model::Model,
    out: &OutputArgs,
    mcap: Option<&Path>,
    record: elevib::record::writer::RecordOptions,
    measured: Option<elevib::report::measured::MeasuredInput>,
) -> Result<elevib::report::Report> {
    run_amend_and_record(model, out, mcap, record, measured, |_, _| Ok(Vec::new()))
}

/// Plots a command adds to the run's: (file name, SVG).
pub type ExtraPlots = Vec<(&'static str, String)>;

/// [`run_and_record`], with `amend` changing the report (and naming more
/// plots) after the run and before anything is written.
pub fn run_amend_and_record(
    model: &elevib::model::Model,
    out: &OutputArgs,
    mcap: Option<&Path>,
    record: elevib::record::writer::RecordOptions,
    measured: Option<elevib::report::measured::MeasuredInput>,
    amend: impl FnOnce(
        &elevib::stochastic::StochasticResult,
        &mut elevib::report::Report,
    ) -> Result<ExtraPlots>,
) -> Result<elevib::report::Report> {
    for path in mcap.iter().copied().chain(out.report.as_deref()) {
        check_overwrite(path, out.force)?;
    }
    if let Some(dir) = &out.plot {
        check_output_folder(dir, "plots")?;
    }
    let bar = out.progress();
    let (result, mut report) =
        elevib::report::measured::run_with_ride(model, measured, &|stage| follow(&bar, stage))?;
    bar.finish_and_clear();
    let extra_plots = amend(&result, &mut report)?;
    // Every output is written to a temporary first and all are renamed at
    // the end: they appear together or not at all.
    let replace = elevib::output::Replace::from_force(out.force);
    let mut staged = Vec::new();
    if let Some(path) = mcap {
        clear_stale_partials(folder_of(path));
        staged.push(elevib::output::prepare(
            path,
            folder_of(path),
            replace,
            |w| {
                elevib::record::writer::write_run(w, model, &result, &report, &record)
                    .with_context(|| format!("cannot record the run to {}", path.display()))
                    .map(|_| ())
                    .map_err(|e| std::io::Error::other(error_chain(&e)))
            },
        )?);
    }
    if let Some(path) = &out.report {
        let json = serde_json::to_vec_pretty(&report).context("cannot encode the report")?;
        staged.push(elevib::output::prepare(
            path,
            folder_of(path),
            replace,
            |w| w.write_all(&json),
        )?);
    }
    if let Some(dir) = &out.plot {
        // staged beside the folder, which is created only when all is ready
        let staging = folder_of(dir);
        for (name, svg) in elevib::plot::all(model, &report)?
            .into_iter()
            .chain(extra_plots)
        {
            staged.push(elevib::output::prepare(
                &dir.join(name),
                staging,
                elevib::output::Replace::Allowed,
                |w| w.write_all(svg.as_bytes()),
            )?);
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    for file in staged {
        file.commit()?;
    }
    Ok(report)
}

/// Point the bar at a stage: its label, its length, how far it is.
pub fn follow(bar: &indicatif::ProgressBar, stage: elevib::progress::Stage) {
    if bar.length() != Some(stage.total) {
        bar.set_length(stage.total);
        bar.reset_eta();
    }
    bar.set_message(stage.label);
    bar.set_position(stage.done);
}

impl OutputArgs {
    pub fn progress(&self) -> indicatif::ProgressBar {
        progress_bar(self.quiet)
    }
}

/// The progress bar on stderr, hidden with --quiet or when stderr is not a
/// terminal; stages set its label and length as they come.
pub fn progress_bar(quiet: bool) -> indicatif::ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>13} [{bar:40}] {pos}/{len} (eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

/// `--record-every`: a whole number ≥ 1, said in words.
fn at_least_one(text: &str) -> Result<u64, String> {
    match text.parse::<u64>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!(
            "must be a whole number ≥ 1 (1 keeps every step), got '{}'",
            elevib::text::clip(text)
        )),
    }
}

/// An output folder (of `what`: "plots", "CSV files") can be written: it
/// is a folder or does not exist yet, in a folder that does.
pub fn check_output_folder(dir: &Path, what: &str) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!(
            "cannot write {what} into {}: it is a file, not a folder",
            dir.display()
        );
    }
    let parent = folder_of(dir);
    if !parent.is_dir() {
        anyhow::bail!(
            "cannot write {what} into {}: the folder {} does not exist",
            dir.display(),
            parent.display()
        );
    }
    Ok(())
}

/// Refuse to replace an existing file unless asked to.
/// Checked before any work: the output may be written (its folder exists,
/// it is not a device or folder, and it exists only if it may be replaced).
pub fn check_overwrite(path: &Path, force: bool) -> Result<()> {
    elevib::output::check_target(path, elevib::output::Replace::from_force(force))?;
    let folder = folder_of(path);
    if !folder.is_dir() {
        anyhow::bail!(
            "cannot write {}: the folder {} does not exist",
            path.display(),
            folder.display()
        );
    }
    Ok(())
}

/// Clear the temporaries killed elevib runs left in `dir`, saying so.
pub fn clear_stale_partials(dir: &Path) {
    for stale in elevib::output::remove_stale_partials(dir) {
        say_removed(&stale);
    }
}

pub fn say_removed(stale: &elevib::output::StaleFile) {
    eprintln!(
        "removed {} (left by elevib process {}, which is no longer running)",
        stale.path.display(),
        stale.pid
    );
}

/// The folder a file lands in.
pub use elevib::output::folder_of;

/// An error and its causes on one line, each said once: a cause whose text
/// the line already holds is left out, and one that repeats the whole line
/// replaces it.
pub fn error_chain(e: &anyhow::Error) -> String {
    elevib::text::error_chain(e.as_ref())
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Import(args) => import::run(args),
        Command::ImportRide(args) => import_ride::run(args),
        Command::Rate(args) => rate::run(args),
        Command::Analyse(args) => analyse::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Campaign(args) => campaign::run(args),
        Command::Export(args) => export::run(args),
        Command::Convert(args) => convert::run(args),
        Command::Paths => {
            print!("{}", elevib::config::paths::table());
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_subcommand_parses() {
        for args in [
            &["elevib", "inspect", "--json", "run.mcap"][..],
            &[
                "elevib",
                "import",
                "s.csv",
                "-o",
                "s.mcap",
                "--units",
                "um",
                "--position-column",
                "h",
            ],
            &[
                "elevib",
                "analyse",
                "s.mcap",
                "-o",
                "a.mcap",
                "--set",
                "rail.scale=0.5",
                "--plot",
                "p",
                "--accept-truncated",
            ],
            &[
                "elevib",
                "simulate",
                "-o",
                "x.mcap",
                "--force",
                "--record-every",
                "5",
                "--no-record",
            ],
        ] {
            Cli::try_parse_from(args).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        }
        assert!(Cli::try_parse_from(["elevib", "simulate", "--record-every", "0"]).is_err());
        assert!(
            Cli::try_parse_from(["elevib", "import", "s.csv", "-o", "x", "--units", "inch"])
                .is_err()
        );
    }

    #[test]
    fn simulate_parses_its_flags() {
        let cli = Cli::try_parse_from([
            "elevib",
            "simulate",
            "--set",
            "car.m=900",
            "--set",
            "rail.scale=0.5",
            "--report",
            "r.json",
            "--quiet",
        ])
        .unwrap();
        let Command::Simulate(a) = cli.command else {
            panic!("parsed as another command")
        };
        assert_eq!(a.scenario.overrides, ["car.m=900", "rail.scale=0.5"]);
        assert!(a.output.quiet);
        assert_eq!(a.output.report.unwrap().to_str(), Some("r.json"));
    }
}
