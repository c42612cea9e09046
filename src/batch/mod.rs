//! Batch processing of long recordings in chunks, on a Slurm cluster or locally.
//!
//! `plan` freezes the project (its `project.toml` and a content hash of its inputs) and splits its
//! frames into chunks that overlap their neighbours ([`manifest`]); each chunk is one `aviary run`
//! over its frames, written atomically ([`chunk`]); `stitch` links the chunks' track identities
//! across the boundaries and writes one run folder ([`stitch`]). [`slurm`] writes the array and
//! stitch jobs; [`local`] runs the same plan on this machine.

pub mod chunk;
pub mod compare;
pub mod manifest;
pub mod slurm;
pub mod stitch;

pub use chunk::{chunk_statuses, run_chunk, ChunkOutcome, ChunkState, ChunkStatus, RunChunkOptions};
pub use manifest::{plan, Batch, BatchLayout, ChunkSpec, Manifest, PlanOptions};
pub use slurm::{write_scripts, SlurmOptions, SlurmScripts};
pub use stitch::{stitch, StitchOptions, StitchReport};

use std::path::Path;

/// What `local` did.
#[derive(Debug)]
pub struct LocalOutcome {
    /// Chunks run now.
    pub ran: Vec<usize>,
    /// Chunks already done before.
    pub already_done: Vec<usize>,
    /// Chunks that failed, with their errors.
    pub failed: Vec<(usize, String)>,
    /// The stitch, when every chunk succeeded.
    pub stitch: Option<StitchReport>,
}

/// Runs every chunk not done yet with `jobs` chunks at a time on this machine, then stitches.
pub fn local(dir: &Path, jobs: usize, options: RunChunkOptions) -> anyhow::Result<LocalOutcome> {
    let batch = Batch::open(dir)?;
    let todo: Vec<usize> = chunk_statuses(&batch)
        .into_iter()
        .filter(|s| options.rerun || s.state != ChunkState::Done)
        .map(|s| s.index)
        .collect();
    let already_done: Vec<usize> = (0..batch.manifest.chunks.len()).filter(|i| !todo.contains(i)).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(todo.len().max(1)) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&index) = todo.get(k) else { break };
                let r = run_chunk(&batch.layout.dir, index, options);
                match &r {
                    Ok(_) => eprintln!("chunk {index} done"),
                    Err(e) => eprintln!("chunk {index} failed: {e:#}"),
                }
                results.lock().expect("results").push((index, r.map_err(|e| format!("{e:#}"))));
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|(i, _)| *i);
    let mut outcome = LocalOutcome { ran: Vec::new(), already_done, failed: Vec::new(), stitch: None };
    for (index, r) in results {
        match r {
            Ok(_) => outcome.ran.push(index),
            Err(e) => outcome.failed.push((index, e)),
        }
    }
    if outcome.failed.is_empty() {
        outcome.stitch = Some(stitch(
            &batch.layout.dir,
            StitchOptions { ignore_project_changes: options.ignore_project_changes, allow_missing: false },
        )?);
    }
    Ok(outcome)
}
