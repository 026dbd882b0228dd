//! `elevib import-ride`: a ride meter's CSV becomes an MCAP measured ride.

use super::check_overwrite;
use anyhow::{Context, Result};
use clap::Args;
use elevib::measured::MeterAxis;
use elevib::measured::import::{AccelUnit, RideFormat, TimeUnit, parse};
use elevib::record::MeasuredSourceMsg;
use elevib::record::measured::write_ride;
use elevib::record::sha256_hex;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib import-ride samples/ride.csv -o ride.mcap
  elevib import-ride meter.csv -o ride.mcap --units mg --time-units ms
  elevib import-ride meter.csv -o ride.mcap --time-column Zeit --axis y=Quer --axis z=Vertikal
  elevib rate ride.mcap                          # its ride figures
  elevib analyse survey.mcap --ride ride.mcap    # against the prediction

The CSV has a header row (commas; semicolons or tabs are recognised), `#`
comment lines, a time column (t, time, time_s, …) and one to three axis
columns (x, ax, acc_x, a_x, …; y side to side, z vertical). Units in a header
(`time_ms`, `acc_y [mg]`) are read when no flag gives them.")]
pub struct ImportRideArgs {
    /// The meter's CSV export.
    pub csv: PathBuf,
    /// Output MCAP file.
    #[arg(short = 'o', long = "output", value_name = "FILE.mcap")]
    pub output: PathBuf,
    /// The time column (found by its name otherwise).
    #[arg(long, value_name = "COL")]
    pub time_column: Option<String>,
    /// An axis's column, e.g. `--axis y=Quer` (repeatable; the others are found by name).
    #[arg(long = "axis", value_name = "AXIS=COL", value_parser = axis_column)]
    pub axes: Vec<(MeterAxis, String)>,
    /// Unit of the acceleration columns (from the header, else m/s2).
    #[arg(long, value_enum)]
    pub units: Option<Units>,
    /// Unit of the time column (from the header, else s).
    #[arg(long, value_enum)]
    pub time_units: Option<TimeUnits>,
    /// Take accelerations beyond 2 g as they are (refused otherwise: most
    /// likely another unit).
    #[arg(long)]
    pub accept_large: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Units {
    #[value(name = "m/s2", alias = "m/s^2", alias = "m/s²", alias = "ms2")]
    MetresPerSecondSquared,
    G,
    Mg,
    Gal,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum TimeUnits {
    S,
    Ms,
}

/// `x=COL`, `y=COL` or `z=COL`.
fn axis_column(text: &str) -> Result<(MeterAxis, String), String> {
    let (axis, column) = text.split_once('=').ok_or_else(|| {
        format!(
            "expected AXIS=COLUMN, e.g. y=acc_lateral, got '{}'",
            elevib::text::clip(text)
        )
    })?;
    let axis = MeterAxis::from_name(axis.trim())
        .ok_or_else(|| format!("the axis is x, y or z, got '{}'", elevib::text::clip(axis)))?;
    if column.trim().is_empty() {
        return Err("the column name is empty".into());
    }
    Ok((axis, column.trim().to_string()))
}

pub fn run(args: ImportRideArgs) -> Result<()> {
    check_overwrite(&args.output, args.force)?;
    let bytes =
        std::fs::read(&args.csv).with_context(|| format!("cannot read {}", args.csv.display()))?;
    let name = args.csv.display().to_string();
    let text = std::str::from_utf8(&bytes).with_context(|| format!("{name} is not UTF-8 text"))?;
    let format = RideFormat {
        time_column: args.time_column.clone(),
        axis_columns: args.axes.clone(),
        units: args.units.map(|u| match u {
            Units::MetresPerSecondSquared => AccelUnit::MetresPerSecondSquared,
            Units::G => AccelUnit::G,
            Units::Mg => AccelUnit::MilliG,
            Units::Gal => AccelUnit::Gal,
        }),
        time_units: args.time_units.map(|u| match u {
            TimeUnits::S => TimeUnit::Seconds,
            TimeUnits::Ms => TimeUnit::Milliseconds,
        }),
        accept_large: args.accept_large,
    };
    let imported = parse(text, &name, &format)?;
    let file_name = args
        .csv
        .file_name()
        .map_or(name.clone(), |f| f.to_string_lossy().into_owned());
    let source = MeasuredSourceMsg::of(&imported, &file_name, &sha256_hex(&bytes));
    super::clear_stale_partials(super::folder_of(&args.output));
    elevib::output::create_atomically(
        &args.output,
        elevib::output::Replace::from_force(args.force),
        |w| write_ride(w, &imported.ride, &source).map(drop),
    )
    .with_context(|| format!("cannot write {}", args.output.display()))?;
    let columns: Vec<String> = imported
        .axis_columns
        .iter()
        .map(|(a, c)| format!("{}={c}", a.name()))
        .collect();
    println!(
        "imported {} samples at {} samples/s ({:.3} s from t = {} s; time `{}` in {}, {} in {}) to {}",
        source.samples,
        elevib::text::num((source.rate_hz * 1000.0).round() / 1000.0),
        source.duration_s,
        elevib::text::num(source.start_s),
        imported.time_column,
        imported.time_units.name(),
        columns.join(", "),
        imported.units.name(),
        args.output.display()
    );
    Ok(())
}
