//! `elevib export`: a recording as CSV files.

use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib export run.mcap --csv run-csv
  elevib export survey.mcap --csv survey-csv --force")]
pub struct ExportArgs {
    /// The MCAP file (a run or an imported survey).
    pub file: PathBuf,
    /// Folder for the CSV files, one per channel (created if missing).
    #[arg(long, value_name = "DIR")]
    pub csv: PathBuf,
    /// Replace CSV files that exist.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: ExportArgs) -> Result<()> {
    let name = args.file.display().to_string();
    let bytes = std::fs::read(&args.file).with_context(|| format!("cannot read {name}"))?;
    let rec = elevib::record::reader::read(&bytes).with_context(|| name.clone())?;
    let files = elevib::export::csv_files(&rec, &name)?;
    super::check_output_folder(&args.csv, "CSV files")?;
    let replace = elevib::output::Replace::from_force(args.force);
    let staging = super::folder_of(&args.csv);
    let mut staged = Vec::new();
    for f in &files {
        staged.push(elevib::output::prepare(
            &args.csv.join(&f.name),
            staging,
            replace,
            |w| w.write_all(f.text.as_bytes()),
        )?);
    }
    std::fs::create_dir_all(&args.csv)
        .with_context(|| format!("cannot create {}", args.csv.display()))?;
    for s in staged {
        s.commit()?;
    }
    println!(
        "{} from {name} into {}",
        elevib::text::plural(files.len(), "CSV file", "CSV files"),
        args.csv.display()
    );
    Ok(())
}
