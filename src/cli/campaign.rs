//! `elevib campaign`: run a campaign (in parallel, sharded, resumable) and
//! `elevib campaign merge`: join shard manifests.

use super::{clear_stale_partials, write_atomically};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use elevib::campaign::{
    CampaignFile, KeyFigures, Manifest, ManifestFailure, ManifestRun, PlannedRun, Shard,
    summary_markdown,
};
use elevib::config::Scenario;
use elevib::model::Model;
use elevib::record::writer::{RecordOptions, write_run};
use elevib::record::{AccelerationMsg, RESPONSE_ACCELERATION, reader, sha256_hex};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

fn load_base(file: &CampaignFile, campaign_path: &Path) -> Result<Scenario> {
    let name = campaign_path.display().to_string();
    let scenario = match &file.base {
        None => Scenario::default(),
        Some(serde_json::Value::String(rel)) => {
            let path = campaign_path.parent().unwrap_or(Path::new(".")).join(rel);
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("{name}: cannot read base scenario {}", path.display()))?;
            Scenario::from_json(&text, &path.display().to_string())?
        }
        Some(inline) => Scenario::from_value(inline.clone(), &format!("{name}: base"))?,
    };
    scenario
        .validate()
        .with_context(|| format!("{name}: base scenario"))?;
    Ok(scenario)
}

/// The command line a campaign run records (the same whether sharded or not).
fn recorded_command(campaign: &str, run: &PlannedRun) -> String {
    let mut parts = vec![format!("elevib campaign {campaign}: run {}", run.name)];
    for (p, v) in &run.overrides {
        parts.push(format!(
            "--set {p}={}",
            v.as_str().map_or(v.to_string(), str::to_string)
        ));
    }
    parts.join(" ")
}

fn execute(run: &PlannedRun, campaign: &str, dir: &Path) -> Result<ManifestRun> {
    let start = Instant::now();
    let model = Model::build(&run.scenario, None)?;
    let (result, report) = elevib::report::run(&model, &|_| {})?;
    let options = RecordOptions {
        record_every: 1,
        command_line: recorded_command(campaign, run),
        rail_source: "generated".into(),
        extra_metadata: Default::default(),
    };
    let bytes = write_run(
        std::io::Cursor::new(Vec::new()),
        &model,
        &result,
        &report,
        &options,
    )?
    .into_inner();
    let path = dir.join(run.file_name());
    write_atomically(&path, true, &bytes)?;
    Ok(ManifestRun {
        name: run.name.clone(),
        overrides: run.overrides.clone(),
        file: run.file_name(),
        sha256: sha256_hex(&bytes),
        scenario_sha256: run.scenario_sha256(),
        elevib_version: elevib::VERSION.to_string(),
        key_figures: KeyFigures::of(&report),
        wall_time_s: start.elapsed().as_secs_f64(),
        file_bytes: bytes.len() as u64,
        order: 0,
    })
}

/// A finished run from an earlier manifest whose file is still intact and
/// whose scenario is the one planned now (a changed base re-runs everything).
fn resumable(previous: Option<&Manifest>, run: &PlannedRun, dir: &Path) -> Option<ManifestRun> {
    let entry = previous?
        .runs
        .iter()
        .find(|r| r.name == run.name && r.scenario_sha256 == run.scenario_sha256())?;
    let bytes = std::fs::read(dir.join(&entry.file)).ok()?;
    (sha256_hex(&bytes) == entry.sha256 && entry.elevib_version == elevib::VERSION)
        .then(|| entry.clone())
}

/// Most runs at once: a few per hardware thread (more only adds memory).
fn max_jobs() -> usize {
    4 * std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The manifest as runs finish: rewritten (atomically) at most every
/// half second and once at the end, so a killed campaign resumes from it.
struct LiveManifest<'a> {
    path: &'a Path,
    head: Manifest,
    slots: Vec<Option<Result<ManifestRun, ManifestFailure>>>,
    last_write: Option<Instant>,
}

impl LiveManifest<'_> {
    fn manifest(&self) -> Manifest {
        let mut m = self.head.clone();
        for slot in self.slots.iter().flatten() {
            match slot {
                Ok(r) => m.runs.push(r.clone()),
                Err(f) => m.failures.push(f.clone()),
            }
        }
        m
    }

    fn record(
        &mut self,
        index: usize,
        outcome: Result<ManifestRun, ManifestFailure>,
    ) -> Result<()> {
        self.slots[index] = Some(outcome);
        if self
            .last_write
            .is_none_or(|t| t.elapsed().as_secs_f64() >= 0.5)
        {
            self.write()?;
        }
        Ok(())
    }

    fn write(&mut self) -> Result<()> {
        write_atomically(
            self.path,
            true,
            &serde_json::to_vec_pretty(&self.manifest())?,
        )?;
        self.last_write = Some(Instant::now());
        Ok(())
    }
}

/// One run, a panic included: a defect in one run is that run's failure,
/// not the campaign's end.
fn execute_guarded(run: &PlannedRun, campaign: &str, dir: &Path) -> Result<ManifestRun> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| execute(run, campaign, dir))) {
        Ok(outcome) => outcome,
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            bail!("internal error (please report it): {what}")
        }
    }
}

fn run_campaign(args: &CampaignArgs) -> Result<()> {
    let path = args.file.as_ref().expect("clap requires it");
    let dir = args.dir.as_ref().expect("clap requires it");
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {name}"))?;
    let file = CampaignFile::parse(&text, &name)?;
    let shard: Option<Shard> = args.shard.as_deref().map(str::parse).transpose()?;
    match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) if n > max_jobs() => bail!(
            "--jobs {n} is more than this machine can use: at most {} (4 per hardware thread)",
            max_jobs()
        ),
        _ => {}
    }
    let base = load_base(&file, path)?;
    let runs = file.expand(&base, &name)?;
    let campaign = if file.name.is_empty() {
        path.file_stem()
            .map_or("campaign".into(), |s| s.to_string_lossy().into_owned())
    } else {
        file.name.clone()
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let lock = match shard {
        None => elevib::output::FolderLock::acquire(dir)?,
        Some(s) => elevib::output::FolderLock::acquire_named(
            dir,
            &format!(".elevib-shard-{}-of-{}.lock", s.index, s.count),
        )?,
    };
    if let Some(pid) = lock.took_over_from {
        eprintln!(
            "took over {}'s lock from elevib process {pid}, which is no longer running",
            dir.display()
        );
    }
    clear_stale_partials(dir);
    let manifest_path = dir.join(Manifest::file_name(shard));
    let previous: Option<Manifest> = std::fs::read(&manifest_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    // (position in the campaign, run): merged shards keep the campaign's order
    let selected: Vec<(usize, &PlannedRun)> = runs
        .iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| s.selects(*k)))
        .collect();
    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(selected.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs ({eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        b.set_message(campaign.clone());
        b
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("cannot start the worker threads")?;
    let live = std::sync::Mutex::new(LiveManifest {
        path: &manifest_path,
        head: Manifest {
            campaign: campaign.clone(),
            elevib_version: elevib::VERSION.to_string(),
            shard,
            runs: Vec::new(),
            failures: Vec::new(),
            studies: file.studies.clone(),
        },
        slots: vec![None; selected.len()],
        last_write: None,
    });
    let outcomes: Vec<Result<bool>> = pool.install(|| {
        selected
            .par_iter()
            .enumerate()
            .map(|(index, &(order, run))| {
                let outcome = match resumable(previous.as_ref(), run, dir) {
                    Some(done) => Ok((done, true)),
                    None => execute_guarded(run, &campaign, dir).map(|r| (r, false)),
                }
                .map(|(r, resumed)| (ManifestRun { order, ..r }, resumed));
                bar.inc(1);
                let (entry, resumed) = match outcome {
                    Ok((r, resumed)) => (Ok(r), Some(resumed)),
                    Err(e) => {
                        bar.suspend(|| {
                            eprintln!("run `{}` failed: {}", run.name, super::error_chain(&e))
                        });
                        let failure = ManifestFailure {
                            name: run.name.clone(),
                            error: super::error_chain(&e),
                        };
                        (Err(failure), None)
                    }
                };
                let mut live = live.lock().unwrap_or_else(|p| p.into_inner());
                live.record(index, entry)?;
                Ok(resumed.unwrap_or(false))
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut live = live.into_inner().unwrap_or_else(|p| p.into_inner());
    live.write()?;
    let manifest = live.manifest();
    let skipped = outcomes
        .into_iter()
        .collect::<Result<Vec<bool>>>()?
        .into_iter()
        .filter(|&resumed| resumed)
        .count();
    let ran = manifest.runs.len() - skipped;
    if shard.is_none() {
        write_summary(&manifest, dir)?;
    }
    println!(
        "campaign `{campaign}`{}: {}, {skipped} already done, {} failed; manifest {}",
        shard.map(|s| format!(" shard {s}")).unwrap_or_default(),
        elevib::text::plural(ran, "run", "runs"),
        manifest.failures.len(),
        manifest_path.display()
    );
    if !manifest.failures.is_empty() {
        bail!(
            "{} of {} failed (see above and {})",
            manifest.failures.len(),
            elevib::text::plural(selected.len(), "run", "runs"),
            manifest_path.display()
        );
    }
    drop(lock);
    Ok(())
}

fn read_acceleration(path: &Path) -> Result<Vec<AccelerationMsg>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let rec = reader::read(&bytes).with_context(|| path.display().to_string())?;
    Ok(rec
        .topic_messages(RESPONSE_ACCELERATION.topic)
        .filter_map(|m| serde_json::from_slice(&m.data).ok())
        .collect())
}

/// summary.md and the comparison plots.
fn write_summary(manifest: &Manifest, dir: &Path) -> Result<()> {
    let mut means = Vec::new();
    let mut sds = Vec::new();
    for r in &manifest.runs {
        let acc = read_acceleration(&dir.join(&r.file))?;
        let t: Vec<f64> = acc.iter().map(|m| m.t).collect();
        means.push((
            r.name.clone(),
            t.clone(),
            acc.iter().map(|m| m.mean).collect(),
        ));
        sds.push((r.name.clone(), t, acc.iter().map(|m| m.sd).collect()));
    }
    let mut plots = vec![
        (
            "compare-mean.svg".to_string(),
            elevib::plot::compare("Mean car-floor acceleration", "mean (m/s²)", &means)?,
        ),
        (
            "compare-sd.svg".to_string(),
            elevib::plot::compare("SD of the car-floor acceleration", "SD (m/s²)", &sds)?,
        ),
    ];
    let limit = manifest
        .runs
        .iter()
        .find_map(|r| r.key_figures.ride.as_ref().map(|k| k.limit_mg));
    for (path, series) in elevib::campaign::exceedance_sweeps(manifest) {
        // path is a scenario path the campaign file validated: [a-z_.0-9]
        let name = format!("exceedance-vs-{}.svg", path.replace('.', "-"));
        plots.push((
            name,
            elevib::plot::exceedance_against(&path, limit, &series)?,
        ));
    }
    for (name, svg) in &plots {
        write_atomically(&dir.join(name), true, svg.as_bytes())?;
    }
    let names: Vec<&str> = plots.iter().map(|p| p.0.as_str()).collect();
    write_atomically(
        &dir.join("summary.md"),
        true,
        summary_markdown(manifest, &names).as_bytes(),
    )
}

fn merge(dirs: &[PathBuf]) -> Result<()> {
    let target = &dirs[0];
    let _lock = elevib::output::FolderLock::acquire(target)?;
    let mut parts = Vec::new();
    for dir in dirs {
        let entries =
            std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
        for e in entries {
            let path = e?.path();
            let fname = path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            if !(fname.starts_with("manifest-shard-") && fname.ends_with(".json")) {
                continue;
            }
            let m: Manifest = serde_json::from_slice(&std::fs::read(&path)?)
                .with_context(|| format!("{} is not a campaign manifest", path.display()))?;
            for r in &m.runs {
                if !elevib::campaign::is_safe_run_file(&r.file) {
                    bail!(
                        "{}: run `{}` names the file `{}`, which is not a run file name elevib writes \
                         (letters, digits, `.`, `_`, `-`, ending in .mcap); the manifest was not made by \
                         elevib or was edited",
                        path.display(),
                        elevib::text::clip(&r.name),
                        elevib::text::clip(&r.file)
                    );
                }
                let src = dir.join(&r.file);
                let bytes = std::fs::read(&src).with_context(|| {
                    format!("{}: run file {} is missing", path.display(), src.display())
                })?;
                if sha256_hex(&bytes) != r.sha256 {
                    bail!(
                        "{}: sha256 does not match the manifest {}",
                        src.display(),
                        path.display()
                    );
                }
                let dst = target.join(&r.file);
                if dst != src && !dst.exists() {
                    write_atomically(&dst, false, &bytes)?;
                }
            }
            parts.push(m);
        }
    }
    if parts.is_empty() {
        bail!(
            "no shard manifests (manifest-shard-*.json) in {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let counts: std::collections::BTreeSet<usize> = parts
        .iter()
        .filter_map(|p| p.shard.map(|s| s.count))
        .collect();
    let shards: std::collections::BTreeSet<usize> = parts
        .iter()
        .filter_map(|p| p.shard.map(|s| s.index))
        .collect();
    if counts.len() != 1 {
        bail!("the manifests come from different shard counts {counts:?}");
    }
    let n = *counts.iter().next().expect("one count");
    let missing: Vec<usize> = (0..n).filter(|i| !shards.contains(i)).collect();
    if !missing.is_empty() {
        bail!("shards {missing:?} of {n} have no manifest yet");
    }
    let merged = Manifest::merge(parts);
    write_atomically(
        &target.join("manifest.json"),
        true,
        &serde_json::to_vec_pretty(&merged)?,
    )?;
    write_summary(&merged, target)?;
    println!(
        "merged {}: {}, {} failed, into {}",
        elevib::text::plural(n, "shard", "shards"),
        elevib::text::plural(merged.runs.len(), "run", "runs"),
        merged.failures.len(),
        target.join("manifest.json").display()
    );
    if !merged.failures.is_empty() {
        bail!(
            "{} failed",
            elevib::text::plural(merged.failures.len(), "run", "runs")
        );
    }
    Ok(())
}
