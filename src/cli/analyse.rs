//! `elevib analyse`: re-run the stochastic response on a recorded rail.

use super::{OutputArgs, ScenarioArgs, run_and_record};
use anyhow::{Context, Result};
use clap::Args;
use elevib::config::{Scenario, Validated};
use elevib::model::Model;
use elevib::record::sha256_hex;
use elevib::record::writer::RecordOptions;
use elevib::replay::{compare, load};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib analyse run.mcap                         # replay a run: identical, and says so
  elevib analyse survey.mcap -o survey-run.mcap   # the default car on a measured rail
  elevib analyse run.mcap --no-record --set random.l1.cv=0.005
  elevib analyse survey.mcap --print-config       # the scenario it would use
  elevib analyse survey.mcap --ride ride.mcap --plot plots   # a measured ride against the prediction

The scenario is the file's recorded one (defaults for a survey), then
--config's keys over it, then --set; the output says which and what part of
the rail the run used.")]
pub struct AnalyseArgs {
    /// A run file or an imported survey (MCAP).
    pub input: PathBuf,
    /// Output run file; default `<input name>.analysis.mcap` here.
    #[arg(short = 'o', long = "output", value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// Topic of the rail profile.
    #[arg(long, default_value = "/rail/profile")]
    pub rail_topic: String,
    /// A measured ride (`elevib import-ride`) to hold against the prediction:
    /// aligned, ranked in the distribution, compared with the band.
    #[arg(long, value_name = "RIDE.mcap")]
    pub ride: Option<PathBuf>,
    /// The ride's lag (s): the meter's clock at the run's t = 0 (found by
    /// cross-correlation within ±measured.max_lag otherwise).
    #[arg(
        long,
        value_name = "SECONDS",
        requires = "ride",
        allow_hyphen_values = true
    )]
    pub lag: Option<f64>,
    /// Run on the intact part of a truncated file instead of refusing it.
    #[arg(long)]
    pub accept_truncated: bool,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// Print the scenario the re-run would use (JSON) and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Do not write an MCAP file.
    #[arg(long)]
    pub no_record: bool,
}

/// The scenario of the re-run: the recorded one (defaults for a survey),
/// then the keys of `--config` over it, then `--set`.
pub(super) fn resolve(recorded: Option<Scenario>, args: &ScenarioArgs) -> Result<Validated> {
    let mut tree = serde_json::to_value(recorded.unwrap_or_default())?;
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        // parse (and so check) the file as a scenario, then lay its keys over
        Scenario::from_json(&text, &path.display().to_string())?;
        let overlay: serde_json::Value = serde_json::from_str(&text)?;
        merge(&mut tree, overlay);
    }
    let scenario = Scenario::from_value(tree, "scenario")?.with_overrides(&args.overrides)?;
    Ok(scenario.validate()?)
}

fn merge(base: &mut serde_json::Value, overlay: serde_json::Value) {
    match (base, overlay) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                merge(b.entry(k).or_insert(serde_json::Value::Null), v);
            }
        }
        (slot, v) => *slot = v,
    }
}

pub(super) fn default_output(input: &Path) -> PathBuf {
    let stem = input
        .file_stem()
        .map_or("input".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from(format!("{stem}.analysis.mcap"))
}

pub fn run(args: AnalyseArgs) -> Result<()> {
    let name = args.input.display().to_string();
    let bytes = std::fs::read(&args.input).with_context(|| format!("cannot read {name}"))?;
    let input = load(&bytes, &name, &args.rail_topic)?;
    if let Some(w) = &input.truncated {
        if !args.accept_truncated {
            anyhow::bail!("{w}; pass --accept-truncated to analyse what is intact");
        }
        eprintln!("warning: {w}");
    }
    let recorded = input.scenario.clone();
    let scenario = resolve(recorded.clone(), &args.scenario)?;
    if args.print_config {
        println!("{}", scenario.scenario());
        return Ok(());
    }
    let model = Model::build(&scenario, Some(&input.rail))
        .with_context(|| format!("cannot run on the rail of {name}"))?;
    println!(
        "{}",
        what_it_used(&name, recorded.is_some(), &args.scenario, &model)
    );
    let mcap = args
        .mcap
        .clone()
        .unwrap_or_else(|| default_output(&args.input));
    let mut record = record_options(
        "analyse",
        (&args.input, &bytes),
        &input,
        &args.scenario,
        &args.output,
    );
    let target = (!args.no_record).then_some(mcap.as_path());
    let ride = match &args.ride {
        Some(path) => Some(measured_ride(path, &mut record)?),
        None => None,
    };
    let measured = ride
        .as_ref()
        .map(|ride| elevib::report::measured::MeasuredInput {
            ride,
            alignment: match args.lag {
                Some(lag) => elevib::measured::comparison::Alignment::Fixed(lag),
                None => elevib::measured::comparison::Alignment::Search {
                    max_lag: model.scenario.measured.max_lag,
                },
            },
        });
    let report = run_and_record(&model, &args.output, target, record, measured).with_context(
        || match &args.ride {
            Some(r) => format!("cannot hold {} against the run", r.display()),
            None => "the run failed".into(),
        },
    )?;
    print!("{}", super::summary::summary_table(&report));
    print_measured_lines(&report, args.ride.as_deref());
    if !input.recorded.is_empty() {
        print_replay(
            &input.recorded,
            &report,
            recorded.as_ref() == Some(&scenario),
        );
    }
    if !args.no_record {
        println!("recorded to {}", mcap.display());
    }
    Ok(())
}

/// The measured ride's comparison lines, under its file name.
fn print_measured_lines(report: &elevib::report::Report, ride: Option<&Path>) {
    let lines = report.measured_lines();
    if !lines.is_empty() {
        println!();
        println!(
            "measured ride ({}):",
            ride.map_or(String::new(), |p| p.display().to_string())
        );
        for line in lines {
            println!("  {line}");
        }
    }
}

/// The re-run against the recorded response: identical, or how far off.
fn print_replay(
    recorded: &[elevib::record::AccelerationMsg],
    report: &elevib::report::Report,
    unchanged: bool,
) {
    let c = compare(recorded, report);
    println!();
    if c.identical {
        println!(
            "replay: identical to the recorded /response/acceleration at {} instants (max |Δ| = 0)",
            c.compared
        );
    } else {
        println!(
            "replay: {} the recording at {} instants: max |Δmean| {:.3e}, max |ΔSD| {:.3e} m/s²",
            if unchanged {
                "DIFFERS from"
            } else {
                "re-run with overrides vs"
            },
            c.compared,
            c.max_abs_diff_mean,
            c.max_abs_diff_sd
        );
        print_side_by_side(recorded, report);
    }
}

/// The measured ride of `--ride`, its name and sha256 noted in the run
/// file's metadata.
pub(super) fn measured_ride(
    path: &Path,
    record: &mut RecordOptions,
) -> Result<elevib::measured::MeasuredRide> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
    let ride = match elevib::record::measured::read_rateable(&bytes, &name)? {
        elevib::record::measured::Rateable::Measured { ride, .. } => ride,
        // a run's own response stands in for a meter on its lateral axis
        elevib::record::measured::Rateable::Run { ride, .. } => ride,
    };
    let file_name = path
        .file_name()
        .map_or(name.clone(), |f| f.to_string_lossy().into_owned());
    record.extra_metadata.insert("ride_file".into(), file_name);
    record
        .extra_metadata
        .insert("ride_sha256".into(), sha256_hex(&bytes));
    Ok(ride)
}

/// What a re-run on `input` records: the command line, the rail's source
/// and the input file's name and sha256 in the metadata.
pub(super) fn record_options(
    command: &str,
    (path, bytes): (&Path, &[u8]),
    input: &elevib::replay::Input,
    scenario: &ScenarioArgs,
    output: &OutputArgs,
) -> RecordOptions {
    let file_name = path.file_name().map_or(path.display().to_string(), |f| {
        f.to_string_lossy().into_owned()
    });
    RecordOptions {
        record_every: output.record_every as usize,
        encoding: output.encoding(),
        command_line: super::simulate::recorded_command(command, scenario, output),
        rail_source: input.rail_source,
        extra_metadata: BTreeMap::from([
            ("input_file".to_string(), file_name),
            ("input_sha256".to_string(), sha256_hex(bytes)),
        ]),
    }
}

/// Where the scenario came from and which part of the rail the run used.
fn what_it_used(name: &str, recorded: bool, args: &ScenarioArgs, model: &Model) -> String {
    let mut source = vec![if recorded {
        format!("the scenario recorded in {name} (/run/config)")
    } else {
        "the defaults (the file records no scenario)".to_string()
    }];
    if let Some(c) = &args.config {
        source.push(format!("the keys of {}", c.display()));
    }
    if !args.overrides.is_empty() {
        source.push(format!("--set {}", args.overrides.join(" ")));
    }
    let (reach_lo, reach_hi) = model
        .stations
        .reach(&model.motion, model.scenario.motion.duration);
    let (a, b) = model.rail.range();
    let mut cropped = Vec::new();
    if reach_lo > a {
        cropped.push(format!("[{a:.3}, {reach_lo:.3}) m"));
    }
    if reach_hi < b {
        cropped.push(format!("({reach_hi:.3}, {b:.3}] m"));
    }
    format!(
        "scenario: {}\nrail: {name} covers [{a:.3}, {b:.3}] m; the shoes reach [{reach_lo:.3}, {reach_hi:.3}] m{}\n",
        source.join(", then "),
        if cropped.is_empty() {
            String::new()
        } else {
            format!("; not used: {}", cropped.join(" and "))
        }
    )
}

/// Recorded and re-run mean and SD at the ten instants of the re-run.
fn print_side_by_side(
    recorded: &[elevib::record::AccelerationMsg],
    report: &elevib::report::Report,
) {
    println!("  time (s)   recorded mean   re-run mean   recorded SD   re-run SD");
    for row in &report.instants {
        let Some(r) = recorded
            .iter()
            .min_by(|a, b| (a.t - row.t).abs().total_cmp(&(b.t - row.t).abs()))
        else {
            return;
        };
        if (r.t - row.t).abs() > 0.5 * report.scenario.solver.dt {
            println!(
                "  {:>8.3}   {:>13}   {:>11.5}   {:>11}   {:>9.5}",
                row.t, "—", row.mean, "—", row.sd
            );
        } else {
            println!(
                "  {:>8.3}   {:>13.5}   {:>11.5}   {:>11.5}   {:>9.5}",
                row.t, r.mean, row.mean, r.sd, row.sd
            );
        }
    }
}
