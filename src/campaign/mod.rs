//! Campaigns: many variants of one scenario, expanded, named, sharded, run
//! in parallel, archived with a manifest and compared
//! (`schemas/campaign.schema.json`, `schemas/manifest.schema.json`).
//!
//! - `plan`: the campaign file, its expansion into runs with stable safe
//!   names, shard selection;
//! - `execute`: running it into a folder — resume, atomic files, the live
//!   manifest, failures recorded and the rest carried on;
//! - [`manifest`]: the archive's manifest and key figures;
//! - [`summary`]: `summary.md` with the paper's findings, and the plots;
//! - [`merge`](mod@merge): gathering shards.

pub mod error;
pub(crate) mod execute;
pub mod manifest;
pub mod merge;
pub(crate) mod plan;
pub mod summary;

pub use error::{CampaignError, MAX_NAME_LEN, MAX_RUNS};
pub use execute::{CampaignOptions, CampaignOutcome, Notice, max_jobs, run};
pub use manifest::{KeyFigures, Manifest, ManifestFailure, ManifestRun, RideKey};
pub use merge::{MergeOutcome, merge};
pub use plan::{CampaignFile, PlannedRun, RunSpec, Shard, Study, is_safe_name, is_safe_run_file};
pub use summary::{
    Finding, exceedance_sweeps, findings, pkpk_sweeps, summary_markdown, write_summary,
};
