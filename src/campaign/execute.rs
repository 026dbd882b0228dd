//! Running a campaign into its archive folder: runs in parallel on a pool
//! of threads, each file written atomically, the manifest rewritten as runs
//! finish (so a killed campaign resumes from it), runs already done and
//! intact skipped, a failing (or panicking) run recorded and the rest
//! carried on. What happens is told to the caller, never printed.

use super::error::CampaignError;
use super::manifest::{KeyFigures, Manifest, ManifestFailure, ManifestRun};
use super::plan::{CampaignFile, PlannedRun, Shard};
use super::summary::write_summary;
use crate::config::Scenario;
use crate::model::Model;
use crate::output::{FolderLock, Replace, StaleFile, remove_stale_partials, write_atomically};
use crate::progress::{Progress, Stage};
use crate::record::RailSource;
use crate::record::sha256_hex;
use crate::record::writer::{Encoding, RecordOptions, write_run};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How a campaign is run.
#[derive(Debug, Clone, Copy, Default)]
pub struct CampaignOptions {
    /// Runs at once (default: all cores).
    pub jobs: Option<usize>,
    /// Only this shard of the runs.
    pub shard: Option<Shard>,
}

/// What a running campaign tells its caller besides progress.
#[derive(Debug)]
pub enum Notice<'a> {
    /// The folder's lock was held by a process that is no longer running.
    TookOverLock { dir: &'a Path, pid: u32 },
    /// A killed process's temporary file was removed.
    RemovedStale(&'a StaleFile),
    /// A run failed; the others go on.
    RunFailed { name: &'a str, error: &'a str },
}

/// The hook notices go to.
pub(crate) type Notices<'a> = &'a (dyn Fn(Notice) + Sync);

/// How a campaign ended (its failed runs are in the manifest).
#[derive(Debug, Clone)]
pub struct CampaignOutcome {
    pub campaign: String,
    pub manifest: Manifest,
    pub manifest_path: PathBuf,
    /// Runs this shard selected, ran now and found done already.
    pub selected: usize,
    pub ran: usize,
    pub skipped: usize,
}

/// Most runs at once: a few per hardware thread (more only adds memory).
pub fn max_jobs() -> usize {
    4 * std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The campaign's base scenario: none, a file beside the campaign file, or inline.
fn load_base(file: &CampaignFile, campaign_path: &Path) -> Result<Scenario, CampaignError> {
    let name = campaign_path.display().to_string();
    let base_err = |cause| CampaignError::Base {
        file: name.clone(),
        cause: Box::new(cause),
    };
    let scenario = match &file.base {
        None => Scenario::default(),
        Some(serde_json::Value::String(rel)) => {
            let path = campaign_path.parent().unwrap_or(Path::new(".")).join(rel);
            let text = std::fs::read_to_string(&path).map_err(|cause| CampaignError::Io {
                action: "read the base scenario",
                path: path.display().to_string(),
                cause,
            })?;
            Scenario::from_json(&text, &path.display().to_string()).map_err(base_err)?
        }
        Some(inline) => {
            Scenario::from_value(inline.clone(), &format!("{name}: base")).map_err(base_err)?
        }
    };
    scenario.validate().map_err(base_err)?;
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

type RunError = Box<dyn std::error::Error + Send + Sync>;

/// Where and how a campaign's runs are written.
#[derive(Clone, Copy)]
struct Archive<'a> {
    campaign: &'a str,
    dir: &'a Path,
    encoding: Encoding,
}

fn execute(run: &PlannedRun, archive: Archive) -> Result<ManifestRun, RunError> {
    let Archive {
        campaign,
        dir,
        encoding,
    } = archive;
    let start = Instant::now();
    let model = Model::build(&run.scenario, None)?;
    let (result, report) = crate::report::run(&model, &crate::progress::silent)?;
    let options = RecordOptions {
        record_every: 1,
        command_line: recorded_command(campaign, run),
        rail_source: RailSource::Generated,
        extra_metadata: Default::default(),
        encoding,
    };
    let bytes = write_run(
        std::io::Cursor::new(Vec::new()),
        &model,
        &result,
        &report,
        &options,
    )?
    .into_inner();
    write_atomically(&dir.join(run.file_name()), Replace::Allowed, &bytes)?;
    Ok(ManifestRun {
        name: run.name.clone(),
        overrides: run.overrides.clone(),
        file: run.file_name(),
        sha256: sha256_hex(&bytes),
        scenario_sha256: run.scenario_sha256(),
        elevib_version: crate::VERSION.to_string(),
        key_figures: KeyFigures::of(&report),
        wall_time_s: start.elapsed().as_secs_f64(),
        file_bytes: bytes.len() as u64,
        order: 0,
    })
}

/// One run, a panic included: a defect in one run is that run's failure,
/// not the campaign's end.
fn execute_guarded(run: &PlannedRun, archive: Archive) -> Result<ManifestRun, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| execute(run, archive))) {
        Ok(outcome) => outcome.map_err(|e| crate::text::error_chain(e.as_ref())),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(format!("internal error (please report it): {what}"))
        }
    }
}

/// A finished run from an earlier manifest whose file is still intact and
/// whose scenario is the one planned now (a changed base re-runs everything).
fn resumable(previous: Option<&Manifest>, run: &PlannedRun, dir: &Path) -> Option<ManifestRun> {
    let entry = previous?
        .runs
        .iter()
        .find(|r| r.name == run.name && r.scenario_sha256 == run.scenario_sha256())?;
    let bytes = std::fs::read(dir.join(&entry.file)).ok()?;
    (sha256_hex(&bytes) == entry.sha256 && entry.elevib_version == crate::VERSION)
        .then(|| entry.clone())
}

/// The manifest as runs finish: rewritten (atomically) at most every
/// half second and once at the end, so a killed campaign resumes from it.
struct LiveManifest<'a> {
    path: &'a Path,
    head: Manifest,
    slots: Vec<Option<Result<ManifestRun, ManifestFailure>>>,
    last_write: Option<Instant>,
}

impl<'a> LiveManifest<'a> {
    /// A manifest at `path` with `runs` slots, none yet filled.
    fn new(path: &'a Path, head: Manifest, runs: usize) -> Self {
        LiveManifest {
            path,
            head,
            slots: vec![None; runs],
            last_write: None,
        }
    }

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
    ) -> Result<(), CampaignError> {
        self.slots[index] = Some(outcome);
        if self
            .last_write
            .is_none_or(|t| t.elapsed().as_secs_f64() >= 0.5)
        {
            self.write()?;
        }
        Ok(())
    }

    fn write(&mut self) -> Result<(), CampaignError> {
        let bytes = serde_json::to_vec_pretty(&self.manifest())?;
        write_atomically(self.path, Replace::Allowed, &bytes)?;
        self.last_write = Some(Instant::now());
        Ok(())
    }
}

/// The campaign's name: its file's, or the file stem.
fn campaign_name(file: &CampaignFile, path: &Path) -> String {
    if file.name.is_empty() {
        path.file_stem()
            .map_or("campaign".into(), |s| s.to_string_lossy().into_owned())
    } else {
        file.name.clone()
    }
}

/// Lock the folder (a shard locks only its own part) and clear what killed
/// runs left there.
fn claim(dir: &Path, shard: Option<Shard>, notice: Notices) -> Result<FolderLock, CampaignError> {
    std::fs::create_dir_all(dir).map_err(|cause| CampaignError::Io {
        action: "create",
        path: dir.display().to_string(),
        cause,
    })?;
    let lock = match shard {
        None => FolderLock::acquire(dir)?,
        Some(s) => FolderLock::acquire_named(
            dir,
            &format!(".elevib-shard-{}-of-{}.lock", s.index, s.count),
        )?,
    };
    if let Some(pid) = lock.took_over_from {
        notice(Notice::TookOverLock { dir, pid });
    }
    for stale in remove_stale_partials(dir) {
        notice(Notice::RemovedStale(&stale));
    }
    Ok(lock)
}

/// The campaign file at `path` read, parsed and expanded into its runs,
/// with the campaign's name.
fn load_plan(path: &Path) -> Result<(CampaignFile, Vec<PlannedRun>, String), CampaignError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| CampaignError::Io {
        action: "read",
        path: name.clone(),
        cause,
    })?;
    let file = CampaignFile::parse(&text, &name)?;
    let runs = file.expand(&load_base(&file, path)?, &name)?;
    let campaign = campaign_name(&file, path);
    Ok((file, runs, campaign))
}

/// One run: its entry from the previous manifest when its file still
/// matches (resumed), or run now; a failure is told and listed.
fn run_or_resume(
    run: &PlannedRun,
    order: usize,
    previous: Option<&Manifest>,
    archive: Archive<'_>,
    notice: Notices,
) -> (Result<ManifestRun, ManifestFailure>, bool) {
    let outcome = match resumable(previous, run, archive.dir) {
        Some(done) => Ok((done, true)),
        None => execute_guarded(run, archive).map(|r| (r, false)),
    };
    match outcome {
        Ok((r, resumed)) => (Ok(ManifestRun { order, ..r }), resumed),
        Err(error) => {
            notice(Notice::RunFailed {
                name: &run.name,
                error: &error,
            });
            let name = run.name.clone();
            (Err(ManifestFailure { name, error }), false)
        }
    }
}

/// The pool the runs share: `jobs` threads, or one per core.
fn thread_pool(jobs: Option<usize>) -> Result<rayon::ThreadPool, CampaignError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| CampaignError::Threads(e.to_string()))
}

/// Run the campaign file at `path` into the folder `dir`: every run of
/// the shard not already done, then the manifest and (unsharded) the
/// summary. Progress counts runs; failed runs are in the outcome's manifest.
pub fn run(
    path: &Path,
    dir: &Path,
    options: &CampaignOptions,
    progress: Progress,
    notice: Notices,
) -> Result<CampaignOutcome, CampaignError> {
    let (file, runs, campaign) = load_plan(path)?;
    let shard = options.shard;
    let lock = claim(dir, shard, notice)?;
    let manifest_path = dir.join(Manifest::file_name(shard));
    // a manifest that cannot be read resumes nothing: its runs run again
    let previous: Option<Manifest> = std::fs::read(&manifest_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    // (position in the campaign, run): merged shards keep the campaign's order
    let selected: Vec<(usize, &PlannedRun)> = runs
        .iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| s.selects(*k)))
        .collect();
    let pool = thread_pool(options.jobs)?;
    let head = Manifest {
        campaign: campaign.clone(),
        elevib_version: crate::VERSION.to_string(),
        shard,
        runs: Vec::new(),
        failures: Vec::new(),
        studies: file.studies.clone(),
    };
    let live = std::sync::Mutex::new(LiveManifest::new(&manifest_path, head, selected.len()));
    let total = selected.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let archive = Archive {
        campaign: &campaign,
        dir,
        encoding: file.encoding,
    };
    let report = |d| {
        progress(Stage {
            label: "campaign runs",
            done: d,
            total,
        })
    };
    report(0);
    let outcomes: Vec<Result<bool, CampaignError>> = pool.install(|| {
        selected
            .par_iter()
            .enumerate()
            .map(|(index, &(order, run))| {
                let (entry, resumed) =
                    run_or_resume(run, order, previous.as_ref(), archive, notice);
                report(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                let mut live = live.lock().unwrap_or_else(|p| p.into_inner());
                live.record(index, entry)?;
                Ok(resumed)
            })
            .collect()
    });
    let mut live = live.into_inner().unwrap_or_else(|p| p.into_inner());
    live.write()?;
    let manifest = live.manifest();
    let skipped = outcomes
        .into_iter()
        .try_fold(0, |n, resumed| resumed.map(|r| n + usize::from(r)))?;
    if shard.is_none() {
        write_summary(&manifest, dir)?;
    }
    drop(lock);
    Ok(CampaignOutcome {
        campaign,
        ran: manifest.runs.len() - skipped,
        manifest,
        manifest_path,
        selected: selected.len(),
        skipped,
    })
}
