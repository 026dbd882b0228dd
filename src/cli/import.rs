//! `elevib import`: a survey CSV becomes an MCAP rail profile.

use super::check_overwrite;
use anyhow::{Context, Result};
use clap::Args;
use elevib::record::sha256_hex;
use elevib::survey::{DeviationUnit, SurveyFormat, parse};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib import samples/survey.csv -o survey.mcap
  elevib import laser.csv -o survey.mcap --units um --position-column height --deviation-column dev
  elevib analyse survey.mcap -o survey-run.mcap    # then run the car on it

The CSV has a header row (commas; semicolons or tabs are recognised), `#`
comment lines, positions in m increasing strictly.")]
pub struct ImportArgs {
    /// Survey CSV with a header row (`#` lines are comments).
    pub survey: PathBuf,
    /// Output MCAP file.
    #[arg(short = 'o', long = "output", value_name = "FILE.mcap")]
    pub output: PathBuf,
    /// Column of the height along the hoistway (m).
    #[arg(long, default_value = "position_m")]
    pub position_column: String,
    /// Column of the lateral deviation of the rail.
    #[arg(long, default_value = "deviation_mm")]
    pub deviation_column: String,
    /// Unit of the deviation column (um and µm are the same).
    #[arg(long, value_enum, default_value = "mm")]
    pub units: Units,
    /// Take deviations beyond 20 mm as they are (beyond any real rail they
    /// are refused: most likely µm read as mm).
    #[arg(long)]
    pub accept_large_deviations: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Units {
    Mm,
    #[value(alias = "µm", alias = "μm")]
    Um,
    M,
}

pub fn run(args: ImportArgs) -> Result<()> {
    check_overwrite(&args.output, args.force)?;
    let bytes = std::fs::read(&args.survey)
        .with_context(|| format!("cannot read {}", args.survey.display()))?;
    let name = args.survey.display().to_string();
    let text =
        String::from_utf8(bytes.clone()).with_context(|| format!("{name} is not UTF-8 text"))?;
    let format = SurveyFormat {
        position_column: args.position_column.clone(),
        deviation_column: args.deviation_column.clone(),
        units: match args.units {
            Units::Mm => DeviationUnit::Mm,
            Units::Um => DeviationUnit::Um,
            Units::M => DeviationUnit::M,
        },
        accept_large_deviations: args.accept_large_deviations,
    };
    let profile = parse(&text, &name, &format)?;
    let (lo, hi) = profile.range();
    let file_name = args
        .survey
        .file_name()
        .map_or(name.clone(), |f| f.to_string_lossy().into_owned());
    let metadata = BTreeMap::from([
        ("source_file".to_string(), file_name),
        ("source_sha256".to_string(), sha256_hex(&bytes)),
        (
            "position_column".to_string(),
            format.position_column.clone(),
        ),
        (
            "deviation_column".to_string(),
            format.deviation_column.clone(),
        ),
        ("units".to_string(), format.units.name().to_string()),
        ("points".to_string(), profile.position_m.len().to_string()),
        ("range_m".to_string(), format!("{lo} {hi}")),
    ]);
    super::clear_stale_partials(super::folder_of(&args.output));
    elevib::output::create_atomically(
        &args.output,
        elevib::output::Replace::from_force(args.force),
        |w| elevib::record::survey::write_survey(w, &profile, metadata).map(drop),
    )
    .with_context(|| format!("cannot write {}", args.output.display()))?;
    println!(
        "imported {} points over [{lo}, {hi}] m (max |deviation| {:.4} mm) to {}",
        profile.position_m.len(),
        profile.max_abs_mm(),
        args.output.display()
    );
    Ok(())
}
