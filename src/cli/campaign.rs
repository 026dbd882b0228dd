//! `elevib campaign`: run a campaign (in parallel, sharded, resumable) and
//! `elevib campaign merge`: join shard manifests. The work is the
//! library's (`elevib::campaign`); this parses, shows progress and prints.

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use elevib::campaign::{CampaignOptions, Notice, Shard, max_jobs};
use elevib::text::plural;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = "Examples:
  elevib campaign samples/paper-studies.json -o runs/paper --jobs 2
  elevib campaign samples/speed-sweep.json -o runs/speed   # P(exceed) against speed
  elevib campaign c.json -o /shared/c --shard 3/8           # one of 8 machines
  elevib campaign merge /shared/c                           # gather the 8 shards

Re-running skips runs already done (their file matches the manifest); a
failing run is listed and the others go on (exit 1 at the end)."
)]
pub struct CampaignArgs {
    #[command(subcommand)]
    pub action: Option<CampaignAction>,
    /// Campaign file (schemas/campaign.schema.json).
    #[arg(required = true)]
    pub file: Option<PathBuf>,
    /// Archive folder: one MCAP per run, manifest.json, summary.md, plots.
    #[arg(short = 'o', long = "output", value_name = "DIR", required = true)]
    pub dir: Option<PathBuf>,
    /// Runs at once, in threads (default: all cores; at most 4 × the cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run only shard i of N (0 ≤ i < N), e.g. --shard $SLURM_ARRAY_TASK_ID/8.
    #[arg(long, value_name = "i/N")]
    pub shard: Option<String>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Subcommand)]
pub enum CampaignAction {
    /// Merge the shard manifests of one or more archive folders into the first:
    /// checks every run file against its shard's manifest, copies files from
    /// the other folders, writes manifest.json, summary.md and the plots in
    /// the campaign's order.
    #[command(after_help = "Examples:
  elevib campaign merge runs/paper                  shards that shared one folder
  elevib campaign merge runs/a runs/b runs/c        shard folders from three machines, gathered into runs/a")]
    Merge {
        #[arg(required = true, value_name = "DIR")]
        dirs: Vec<PathBuf>,
    },
}

pub fn run(args: CampaignArgs) -> Result<()> {
    match args.action {
        Some(CampaignAction::Merge { dirs }) => merge(&dirs),
        None => run_campaign(&args),
    }
}

fn run_campaign(args: &CampaignArgs) -> Result<()> {
    let path = args.file.as_ref().expect("clap requires it");
    let dir = args.dir.as_ref().expect("clap requires it");
    let shard: Option<Shard> = args.shard.as_deref().map(str::parse).transpose()?;
    match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) if n > max_jobs() => bail!(
            "--jobs {n} is more than this machine can use: at most {} (4 per hardware thread)",
            max_jobs()
        ),
        _ => {}
    }
    let bar = super::progress_bar(args.quiet);
    let notice = |n: Notice| {
        bar.suspend(|| match n {
            Notice::TookOverLock { dir, pid } => eprintln!(
                "took over {}'s lock from elevib process {pid}, which is no longer running",
                dir.display()
            ),
            Notice::RemovedStale(stale) => super::say_removed(stale),
            Notice::RunFailed { name, error } => eprintln!("run `{name}` failed: {error}"),
        })
    };
    let options = CampaignOptions {
        jobs: args.jobs,
        shard,
    };
    let outcome = elevib::campaign::run(
        path,
        dir,
        &options,
        &|stage| super::follow(&bar, stage),
        &notice,
    );
    bar.finish_and_clear();
    let outcome = outcome?;
    let failed = outcome.manifest.failures.len();
    println!(
        "campaign `{}`{}: {}, {} already done, {failed} failed; manifest {}",
        outcome.campaign,
        shard.map(|s| format!(" shard {s}")).unwrap_or_default(),
        plural(outcome.ran, "run", "runs"),
        outcome.skipped,
        outcome.manifest_path.display()
    );
    if failed > 0 {
        bail!(
            "{failed} of {} failed (see above and {})",
            plural(outcome.selected, "run", "runs"),
            outcome.manifest_path.display()
        );
    }
    Ok(())
}

fn merge(dirs: &[PathBuf]) -> Result<()> {
    let outcome = elevib::campaign::merge(dirs)?;
    let m = &outcome.manifest;
    println!(
        "merged {}: {}, {} failed, into {}",
        plural(outcome.shards, "shard", "shards"),
        plural(m.runs.len(), "run", "runs"),
        m.failures.len(),
        outcome.manifest_path.display()
    );
    if !m.failures.is_empty() {
        bail!("{} failed", plural(m.failures.len(), "run", "runs"));
    }
    Ok(())
}
