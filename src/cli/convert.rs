//! `elevib convert`: a recording in the other encoding (JSON for Foxglove,
//! packed for archives), message for message and bit for bit.

use super::{EncodingArg, check_overwrite};
use anyhow::{Context, Result, bail};
use clap::Args;
use elevib::record::{convert::convert, integrity::check_consistency, reader};
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib convert run.mcap -o run.packed.mcap --encoding packed   # 4.9 MB → 1.2 MB
  elevib convert runs/c/run-0001.mcap -o view.mcap               # back to JSON for Foxglove

Every message comes back as the same bytes: a packed run converted to JSON
is the file `simulate` writes without --encoding packed.")]
pub struct ConvertArgs {
    /// The MCAP file to convert (never modified).
    pub file: PathBuf,
    /// The converted file.
    #[arg(
        short = 'o',
        long = "output",
        value_name = "FILE.mcap",
        required = true
    )]
    pub output: PathBuf,
    /// `json` (one message a step, what Foxglove reads) or `packed`.
    #[arg(long, value_name = "ENC", value_enum, default_value_t = EncodingArg::Json)]
    pub encoding: EncodingArg,
    /// Overwrite the output file if it exists.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let name = args.file.display().to_string();
    if let (Ok(a), Ok(b)) = (args.file.canonicalize(), args.output.canonicalize())
        && a == b
    {
        bail!(
            "{name} is both the input and the output; give another -o (the input is never modified)"
        );
    }
    check_overwrite(&args.output, args.force)?;
    let bytes = std::fs::read(&args.file).with_context(|| format!("cannot read {name}"))?;
    let mut rec = reader::read(&bytes).with_context(|| name.clone())?;
    check_consistency(&mut rec, false);
    if let Some(why) = &rec.truncated {
        bail!(
            "{name}: {why}; only a complete file converts (`elevib inspect` shows what it holds)"
        );
    }
    if let Some(p) = rec.errors().next() {
        bail!(
            "{name}: {}; it is not converted (`elevib inspect {name}` lists every problem)",
            p.message
        );
    }
    let encoding = args.encoding.into();
    let out = convert(&rec, encoding, std::io::Cursor::new(Vec::new()))
        .with_context(|| format!("cannot convert {name}"))?
        .into_inner();
    elevib::output::write_atomically(
        &args.output,
        elevib::output::Replace::from_force(args.force),
        &out,
    )
    .with_context(|| format!("cannot write {}", args.output.display()))?;
    println!(
        "{} ({} bytes) → {} ({} bytes, {})",
        name,
        bytes.len(),
        args.output.display(),
        out.len(),
        args.encoding
    );
    Ok(())
}
