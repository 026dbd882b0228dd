//! Command-line structure (clap) and what the subcommands share.

mod inspect;
mod simulate;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use elevib::config::Scenario;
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
    pub fn resolve(&self) -> Result<Scenario> {
        let base = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read scenario file {}", path.display()))?;
                Scenario::from_json(&text, &path.display().to_string())?
            }
            None => Scenario::default(),
        };
        let scenario = base.with_overrides(&self.overrides)?;
        scenario.validate()?;
        Ok(scenario)
    }
}

/// Output flags shared by the commands that compute.
#[derive(Debug, Args, Clone, Default)]
pub struct OutputArgs {
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

impl OutputArgs {
    /// A progress bar on stderr, hidden with --quiet or when stderr is not a terminal.
    pub fn progress(&self, total: u64, what: &str) -> indicatif::ProgressBar {
        if self.quiet || !std::io::stderr().is_terminal() || total == 0 {
            return indicatif::ProgressBar::hidden();
        }
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        bar
    }
}

/// Refuse to replace an existing file unless asked to.
pub fn check_overwrite(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        anyhow::bail!(
            "{} exists; pass --force to overwrite it, or -o to choose another name",
            path.display()
        );
    }
    Ok(())
}

/// Create `path` through a temporary file in the same folder: `fill`
/// writes into it, and it is renamed into place only when `fill` succeeds.
pub fn create_atomically(
    path: &Path,
    fill: impl FnOnce(std::io::BufWriter<std::fs::File>) -> Result<std::io::BufWriter<std::fs::File>>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".elevib-")
        .suffix(".partial")
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    let (file, tmp_path) = tmp.into_parts();
    // Temporary files are created 0600; a finished output is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o644))
            .with_context(|| format!("cannot set the permissions of {}", path.display()))?;
    }
    let writer = fill(std::io::BufWriter::new(file))?;
    let file = writer
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("cannot write {}", path.display()))?;
    file.sync_all()
        .with_context(|| format!("cannot write {}", path.display()))?;
    tmp_path
        .persist(path)
        .with_context(|| format!("cannot rename the temporary file to {}", path.display()))?;
    Ok(())
}

/// Write `bytes` to `path` through a temporary file renamed when complete.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    create_atomically(path, |mut w| {
        w.write_all(bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(w)
    })
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Inspect(args) => inspect::run(args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(a.report.unwrap().to_str(), Some("r.json"));
    }
}
