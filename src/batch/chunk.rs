//! Running one chunk (what one Slurm array task does) and reading the chunks' states.
//!
//! A chunk runs into a fresh temporary folder beside the finished ones (`chunks/.tmp-chunk-…`,
//! unique per process) and writes its `chunk.json` record last; only then is the folder renamed
//! to `chunks/chunk-NNNN`. A rename is atomic on one file system, so a chunk killed at any point
//! (kill -9, node failure, time limit) leaves only a temporary folder that nothing reads, and a
//! duplicate task racing the first cannot touch its output: the second rename finds the folder
//! taken and is discarded. The engine is deterministic, so a re-run writes identical files.

use super::manifest::{Batch, BatchLayout, ChunkSpec};
use crate::io::{parse_json, read_text, write_atomic};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `chunk.json`: what a finished chunk ran (written last, so its presence marks a complete folder).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChunkRecord {
    pub index: usize,
    pub core: [usize; 2],
    pub run: [usize; 2],
    /// The manifest's project hash it ran under.
    pub project_hash: String,
    pub aviary_version: String,
}

/// `chunk-NNNN.failed.json`: why the last attempt failed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChunkFailure {
    pub index: usize,
    pub error: String,
}

/// What `run_chunk` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChunkOutcome {
    /// Ran and moved its output into place.
    Ran(PathBuf),
    /// A complete output was already there (a retry or a duplicate task): nothing was changed.
    AlreadyDone(PathBuf),
}

/// Options of `aviary batch run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunChunkOptions {
    /// Run even when the chunk is done, replacing its output.
    pub rerun: bool,
    /// Run even when the project's inputs changed since planning.
    pub ignore_project_changes: bool,
}

/// The chunk index of a Slurm array task (`SLURM_ARRAY_TASK_ID`).
pub fn chunk_from_env() -> Result<usize> {
    let v = std::env::var("SLURM_ARRAY_TASK_ID").map_err(|_| {
        Error::Usage("no chunk given: pass --chunk I (or run as a Slurm array task, SLURM_ARRAY_TASK_ID)".into())
    })?;
    v.trim().parse().map_err(|_| Error::Usage(format!("SLURM_ARRAY_TASK_ID '{v}' is not a chunk index")))
}

fn remove_dir(path: &Path) {
    let _ = std::fs::remove_dir_all(path);
}

/// Runs chunk `index` of the batch in `dir`.
pub fn run_chunk(dir: &Path, index: usize, options: RunChunkOptions) -> anyhow::Result<ChunkOutcome> {
    let batch = Batch::open(dir)?;
    let spec = batch.chunk(index)?;
    let layout = &batch.layout;
    let final_dir = layout.chunk(index);
    if !options.rerun && read_done(&batch, &spec).is_ok() {
        return Ok(ChunkOutcome::AlreadyDone(final_dir));
    }
    if !options.ignore_project_changes {
        let changed = batch.changed_inputs()?;
        if !changed.is_empty() {
            return Err(Error::Usage(format!(
                "the project changed since the batch was planned ({}): plan a new batch, or pass --force to run anyway",
                changed.join(", ")
            ))
            .into());
        }
    }
    std::fs::create_dir_all(&layout.chunks_dir)
        .map_err(|source| Error::Write { path: layout.chunks_dir.clone(), source })?;
    let temp = tempfile::Builder::new()
        .prefix(&BatchLayout::chunk_temp_prefix(index))
        .tempdir_in(&layout.chunks_dir)
        .map_err(|source| Error::Write { path: layout.chunks_dir.clone(), source })?
        // Kept on a crash (never read); removed by us on every handled path below.
        .keep();
    match run_into(&batch, &spec, &temp) {
        Ok(()) => {}
        Err(e) => {
            remove_dir(&temp);
            let failure = ChunkFailure { index, error: format!("{e:#}") };
            let json = serde_json::to_vec_pretty(&failure)?;
            write_atomic(&layout.chunk_failure(index), &json)?;
            return Err(e.context(format!("chunk {index} (frames {}) failed", spec.frames_arg())));
        }
    }
    let outcome = match std::fs::rename(&temp, &final_dir) {
        Ok(()) => ChunkOutcome::Ran(final_dir.clone()),
        Err(_) if final_dir.exists() && !options.rerun => {
            // A duplicate finished first; its output is as good as ours.
            remove_dir(&temp);
            ChunkOutcome::AlreadyDone(final_dir.clone())
        }
        Err(_) if final_dir.exists() => {
            // Replace: move the old output aside (it stays whole until removed), then ours in.
            let aside = layout.chunks_dir.join(format!(".old-chunk-{index:04}-{}", std::process::id()));
            std::fs::rename(&final_dir, &aside).map_err(|source| Error::Write { path: final_dir.clone(), source })?;
            std::fs::rename(&temp, &final_dir).map_err(|source| Error::Write { path: final_dir.clone(), source })?;
            remove_dir(&aside);
            ChunkOutcome::Ran(final_dir.clone())
        }
        Err(source) => {
            remove_dir(&temp);
            return Err(Error::Write { path: final_dir, source }.into());
        }
    };
    if let Ok(d) = std::fs::File::open(&layout.chunks_dir) {
        let _ = d.sync_all();
    }
    let _ = std::fs::remove_file(layout.chunk_failure(index));
    Ok(outcome)
}

fn run_into(batch: &Batch, spec: &ChunkSpec, temp: &Path) -> anyhow::Result<()> {
    let project = batch.frozen_project()?;
    crate::cli::run_cmd::run_opened(project, Some(&spec.frames_arg()), Some(temp.to_path_buf()), true)?;
    let record = ChunkRecord {
        index: spec.index,
        core: spec.core,
        run: spec.run,
        project_hash: batch.manifest.project_hash.digest.clone(),
        aviary_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    write_atomic(&temp.join("chunk.json"), &serde_json::to_vec_pretty(&record)?)?;
    Ok(())
}

/// The record of a finished chunk whose output stitch may trust, or why not.
pub fn read_done(batch: &Batch, spec: &ChunkSpec) -> Result<ChunkRecord> {
    let dir = batch.layout.chunk(spec.index);
    let path = dir.join("chunk.json");
    if !path.exists() {
        return Err(Error::Usage(format!("chunk {} has no finished output ({})", spec.index, dir.display())));
    }
    let record: ChunkRecord = parse_json(&path, &read_text(&path)?)?;
    if record.index != spec.index || record.run != spec.run || record.core != spec.core {
        return Err(Error::invalid(&path, "index/run/core", "does not match the manifest's chunk"));
    }
    if record.project_hash != batch.manifest.project_hash.digest {
        return Err(Error::invalid(&path, "project_hash", "ran under another plan of the project"));
    }
    let run = crate::project::layout::RunLayout::new(&dir);
    for f in [&run.trajectories, &run.id_switch_candidates, &run.summary] {
        if !f.exists() {
            return Err(Error::invalid(f, "file", "missing from a finished chunk"));
        }
    }
    Ok(record)
}

/// Where one chunk stands.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum ChunkState {
    Done,
    /// The last attempt failed (and no output is there).
    Failed {
        error: String,
    },
    /// An output folder that stitch will not trust.
    Invalid {
        reason: String,
    },
    /// Not run yet (or running, or killed: see `temp_folders`).
    Missing,
}

/// One chunk's status.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ChunkStatus {
    pub index: usize,
    pub run: [usize; 2],
    #[serde(flatten)]
    pub state: ChunkState,
    /// Temporary folders of attempts in progress or killed (never read; safe to delete when no
    /// attempt is running).
    pub temp_folders: usize,
}

/// The status of every chunk, from the chunk outputs.
pub fn chunk_statuses(batch: &Batch) -> Vec<ChunkStatus> {
    let temp_names: Vec<String> = std::fs::read_dir(&batch.layout.chunks_dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    batch
        .manifest
        .chunks
        .iter()
        .map(|spec| {
            let prefix = BatchLayout::chunk_temp_prefix(spec.index);
            let temp_folders = temp_names.iter().filter(|n| n.starts_with(&prefix)).count();
            let state = if batch.layout.chunk(spec.index).exists() {
                match read_done(batch, spec) {
                    Ok(_) => ChunkState::Done,
                    Err(e) => ChunkState::Invalid { reason: e.to_string() },
                }
            } else {
                let failure_path = batch.layout.chunk_failure(spec.index);
                match read_text(&failure_path).ok().and_then(|t| parse_json::<ChunkFailure>(&failure_path, &t).ok()) {
                    Some(f) => ChunkState::Failed { error: f.error },
                    None => ChunkState::Missing,
                }
            };
            ChunkStatus { index: spec.index, run: spec.run, state, temp_folders }
        })
        .collect()
}
