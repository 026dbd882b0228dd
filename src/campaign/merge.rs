//! Gathering the shards of a campaign: every shard manifest's run files
//! checked against their hashes and copied into the first folder, one
//! manifest in the campaign's order, the summary and plots.

use super::error::CampaignError;
use super::manifest::Manifest;
use super::plan::is_safe_run_file;
use super::summary::write_summary;
use crate::output::{FolderLock, Replace, write_atomically};
use crate::record::sha256_hex;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// How a merge ended.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    pub shards: usize,
    pub manifest: Manifest,
    pub manifest_path: PathBuf,
}

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> CampaignError {
    let path = path.display().to_string();
    move |cause| CampaignError::Io {
        action,
        path,
        cause,
    }
}

/// The shard manifests in `dir`, their run files checked and copied to `target`.
fn gather(dir: &Path, target: &Path, parts: &mut Vec<Manifest>) -> Result<(), CampaignError> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io("read", dir))?
        .map(|e| e.map(|e| e.path()).map_err(io("read", dir)))
        .collect::<Result<_, _>>()?;
    paths.sort();
    for path in paths {
        let fname = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !(fname.starts_with("manifest-shard-") && fname.ends_with(".json")) {
            continue;
        }
        let shown = path.display().to_string();
        let bytes = std::fs::read(&path).map_err(io("read", &path))?;
        let m: Manifest =
            serde_json::from_slice(&bytes).map_err(|cause| CampaignError::NotAManifest {
                path: shown.clone(),
                cause,
            })?;
        for r in &m.runs {
            if !is_safe_run_file(&r.file) {
                return Err(CampaignError::UnsafeRunFile {
                    manifest: shown,
                    run: crate::text::clip(&r.name),
                    file: crate::text::clip(&r.file),
                });
            }
            let src = dir.join(&r.file);
            let bytes = std::fs::read(&src).map_err(|_| CampaignError::MissingRunFile {
                manifest: shown.clone(),
                path: src.display().to_string(),
            })?;
            if sha256_hex(&bytes) != r.sha256 {
                return Err(CampaignError::ShaMismatch {
                    path: src.display().to_string(),
                    manifest: shown,
                });
            }
            let dst = target.join(&r.file);
            if dst != src && !dst.exists() {
                write_atomically(&dst, Replace::Never, &bytes)?;
            }
        }
        parts.push(m);
    }
    Ok(())
}

/// Merge the shard manifests of `dirs` into the first: all shards of one
/// count must be there; writes manifest.json, summary.md and the plots.
pub fn merge(dirs: &[PathBuf]) -> Result<MergeOutcome, CampaignError> {
    let target = dirs
        .first()
        .ok_or_else(|| CampaignError::NoShardManifests {
            dirs: String::new(),
        })?;
    let _lock = FolderLock::acquire(target)?;
    let mut parts = Vec::new();
    for dir in dirs {
        gather(dir, target, &mut parts)?;
    }
    if parts.is_empty() {
        return Err(CampaignError::NoShardManifests {
            dirs: dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let counts: BTreeSet<usize> = parts
        .iter()
        .filter_map(|p| p.shard.map(|s| s.count))
        .collect();
    let shards: BTreeSet<usize> = parts
        .iter()
        .filter_map(|p| p.shard.map(|s| s.index))
        .collect();
    let &[count] = counts.iter().copied().collect::<Vec<_>>().as_slice() else {
        return Err(CampaignError::MixedShardCounts {
            counts: format!("{counts:?}"),
        });
    };
    let missing: Vec<usize> = (0..count).filter(|i| !shards.contains(i)).collect();
    if !missing.is_empty() {
        return Err(CampaignError::MissingShards {
            missing: format!("{missing:?}"),
            count,
        });
    }
    let manifest = Manifest::merge(parts);
    let manifest_path = target.join("manifest.json");
    write_atomically(
        &manifest_path,
        Replace::Allowed,
        &serde_json::to_vec_pretty(&manifest)?,
    )?;
    write_summary(&manifest, target)?;
    Ok(MergeOutcome {
        shards: count,
        manifest,
        manifest_path,
    })
}
