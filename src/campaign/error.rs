//! Why a campaign could not be planned, run or merged: each variant names
//! the file, the run or the path concerned.

use crate::config::ConfigError;

/// Most runs one campaign may expand to.
pub const MAX_RUNS: usize = 100_000;
/// Longest run name (the file name adds `.mcap`).
pub const MAX_NAME_LEN: usize = 200;

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("{file}: not valid JSON at line {line}, column {column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: `{path}`: {message}")]
    Shape {
        file: String,
        path: String,
        message: String,
    },
    #[error("{file}: sweep `{path}` has no values; give at least one or remove it")]
    EmptySweep { file: String, path: String },
    #[error("{file}: run `{run}`: {cause}")]
    Run {
        file: String,
        run: String,
        cause: Box<ConfigError>,
    },
    #[error("{file}: two runs are both named `{name}`; give them distinct names or overrides")]
    DuplicateName { file: String, name: String },
    #[error("{file}: the campaign has no runs")]
    NoRuns { file: String },
    #[error(
        "shard `{0}` is not of the form i/N with 0 ≤ i < N (e.g. --shard 0/4; Slurm: $SLURM_ARRAY_TASK_ID/N)"
    )]
    Shard(String),
    #[error(
        "{file}: run name `{name}` is not a safe file name: use letters, digits, `.`, `_` and `-` \
         only, not starting with `.`, at most {MAX_NAME_LEN} characters"
    )]
    UnsafeName { file: String, name: String },
    #[error(
        "{file}: the campaign would have {runs} runs ({detail}); at most {MAX_RUNS} are accepted: \
         split it into several campaigns or shorten the sweep"
    )]
    TooManyRuns {
        file: String,
        runs: String,
        detail: String,
    },
    #[error("cannot {action} {path}: {cause}")]
    Io {
        action: &'static str,
        path: String,
        cause: std::io::Error,
    },
    #[error("{file}: base scenario: {cause}")]
    Base {
        file: String,
        cause: Box<ConfigError>,
    },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("{path}: {cause}")]
    Recording {
        path: String,
        cause: crate::record::reader::ReadError,
    },
    #[error("{path} is not a campaign manifest: {cause}")]
    NotAManifest {
        path: String,
        cause: serde_json::Error,
    },
    #[error(
        "{manifest}: run `{run}` names the file `{file}`, which is not a run file name elevib \
         writes (letters, digits, `.`, `_`, `-`, ending in .mcap); the manifest was not made by \
         elevib or was edited"
    )]
    UnsafeRunFile {
        manifest: String,
        run: String,
        file: String,
    },
    #[error("{manifest}: run file {path} is missing")]
    MissingRunFile { manifest: String, path: String },
    #[error("{path}: sha256 does not match the manifest {manifest}")]
    ShaMismatch { path: String, manifest: String },
    #[error("no shard manifests (manifest-shard-*.json) in {dirs}")]
    NoShardManifests { dirs: String },
    #[error("the manifests come from different shard counts {counts}")]
    MixedShardCounts { counts: String },
    #[error("shards {missing} of {count} have no manifest yet")]
    MissingShards { missing: String, count: usize },
    #[error("cannot start the worker threads: {0}")]
    Threads(String),
    #[error("cannot encode the manifest: {0}")]
    Encode(serde_json::Error),
}

// Every variant says its cause in its message; none also returns it as its
// source (text::error_chain says each once).
impl From<serde_json::Error> for CampaignError {
    fn from(e: serde_json::Error) -> Self {
        CampaignError::Encode(e)
    }
}
