//! `aviary batch …`: plan a project into overlapping chunks, run one chunk (a Slurm array task),
//! run them all locally, show progress, write and submit Slurm jobs, and stitch the chunks.

use crate::batch::{self, ChunkState, RunChunkOptions, SlurmOptions, StitchOptions};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum BatchCommand {
    /// Split a project into overlapping chunks and freeze its parameters (writes BATCH_DIR).
    Plan {
        project: PathBuf,
        /// Length of a chunk, seconds.
        #[arg(long, default_value_t = 60.0)]
        chunk_seconds: f64,
        /// Frames shared by adjacent chunks, seconds (half before, half after each cut); keep it
        /// at least `tracking.gap_close_max_secs`.
        #[arg(long, default_value_t = 4.0)]
        overlap_seconds: f64,
        /// Use the box-centre fast path in every chunk (no SIFT, no decoding).
        #[arg(long)]
        fast: bool,
        /// The new batch folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one chunk (default: the Slurm array task's, SLURM_ARRAY_TASK_ID).
    Run {
        batch_dir: PathBuf,
        #[arg(long, value_name = "I")]
        chunk: Option<usize>,
        /// Run it again even though it is done (replaces its output atomically).
        #[arg(long)]
        rerun: bool,
        /// Run even though the project changed since planning.
        #[arg(long)]
        force: bool,
    },
    /// Run every chunk not done yet on this machine, N at a time, then stitch.
    Local {
        batch_dir: PathBuf,
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Run even though the project changed since planning.
        #[arg(long)]
        force: bool,
    },
    /// Show each chunk's state from the chunk outputs.
    Status {
        batch_dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Write Slurm scripts (an array over the chunks not done, and a stitch job after it).
    Slurm {
        batch_dir: PathBuf,
        #[arg(long)]
        partition: Option<String>,
        /// Time limit per chunk, e.g. 1:00:00.
        #[arg(long)]
        time: Option<String>,
        /// CPUs per chunk.
        #[arg(long)]
        cpus: Option<u32>,
        /// Memory per chunk, e.g. 4G.
        #[arg(long)]
        mem: Option<String>,
        /// The aviary executable the jobs run (default: this one; it must be reachable from the nodes).
        #[arg(long)]
        aviary: Option<PathBuf>,
        /// Also submit them (sbatch).
        #[arg(long)]
        submit: bool,
    },
    /// Link the chunks' tracks and write one run folder (BATCH_DIR/stitched) and stitch_report.json.
    Stitch {
        batch_dir: PathBuf,
        /// Stitch even though the project changed since planning.
        #[arg(long)]
        force: bool,
        /// Stitch the chunks that are done even though others are missing or failed.
        #[arg(long)]
        allow_missing: bool,
    },
}

fn print_stitch(report: &batch::StitchReport) {
    if let Some(dir) = &report.stitched {
        println!("stitched {} of {} chunks into {}", report.done, report.chunks, dir.display());
    }
    let links: usize = report.boundaries.iter().map(|b| b.links).sum();
    println!(
        "  {} tracks, {} ID-switch candidates, {links} links over {} boundaries",
        report.tracks,
        report.id_switch_candidates,
        report.boundaries.len()
    );
    if let Some(idf1) = report.idf1 {
        println!("  vs ground truth: IDF1 {idf1:.4}");
    }
    for cmd in &report.rerun {
        println!("  not stitched, re-run: {cmd}");
    }
}

pub fn run(command: BatchCommand) -> anyhow::Result<()> {
    match command {
        BatchCommand::Plan { project, chunk_seconds, overlap_seconds, fast, out } => {
            let options = batch::PlanOptions { chunk_secs: chunk_seconds, overlap_secs: overlap_seconds, fast };
            let m = batch::plan(&project, &options, &out)?;
            let gap_secs = batch::Batch::open(&out)?.frozen_project()?.spec.params.tracking.gap_close_max_secs;
            if overlap_seconds / 2.0 < gap_secs {
                eprintln!(
                    "warning: half the overlap ({:.1} s) is shorter than tracking.gap_close_max_secs ({gap_secs} s): \
                     identities near the cuts may differ from a single run; --overlap-seconds {} avoids it",
                    overlap_seconds / 2.0,
                    2.0 * gap_secs
                );
            }
            println!(
                "planned {} chunks of {} frames (+{} overlap) over frames {}..{} into {}",
                m.chunks.len(),
                m.chunk_frames,
                m.overlap_frames,
                m.frames[0],
                m.frames[1],
                out.display()
            );
            println!("  project hash {}", m.project_hash.digest);
            Ok(())
        }
        BatchCommand::Run { batch_dir, chunk, rerun, force } => {
            let index = match chunk {
                Some(i) => i,
                None => batch::chunk::chunk_from_env()?,
            };
            let options = RunChunkOptions { rerun, ignore_project_changes: force };
            match batch::run_chunk(&batch_dir, index, options)? {
                batch::ChunkOutcome::Ran(dir) => println!("chunk {index} written to {}", dir.display()),
                batch::ChunkOutcome::AlreadyDone(dir) => {
                    println!("chunk {index} is already done ({}); --rerun runs it again", dir.display())
                }
            }
            Ok(())
        }
        BatchCommand::Local { batch_dir, jobs, force } => {
            let options = RunChunkOptions { rerun: false, ignore_project_changes: force };
            let outcome = batch::local(&batch_dir, jobs, options)?;
            println!("ran {} chunks ({} were already done)", outcome.ran.len(), outcome.already_done.len());
            if !outcome.failed.is_empty() {
                let list: Vec<String> = outcome.failed.iter().map(|(i, _)| i.to_string()).collect();
                return Err(crate::Error::Usage(format!(
                    "chunks {} failed (see `aviary batch status`); run `aviary batch local` again to retry them",
                    list.join(", ")
                ))
                .into());
            }
            if let Some(r) = &outcome.stitch {
                print_stitch(r);
            }
            Ok(())
        }
        BatchCommand::Status { batch_dir, json } => {
            let b = batch::Batch::open(&batch_dir)?;
            let statuses = batch::chunk_statuses(&b);
            if json {
                return super::print_json(&statuses);
            }
            let done = statuses.iter().filter(|s| s.state == ChunkState::Done).count();
            println!("{done} of {} chunks done ({})", statuses.len(), b.layout.dir.display());
            for s in &statuses {
                let state = match &s.state {
                    ChunkState::Done => "done".to_string(),
                    ChunkState::Missing if s.temp_folders > 0 => "running or killed".to_string(),
                    ChunkState::Missing => "not run".to_string(),
                    ChunkState::Failed { error } => format!("FAILED: {error}"),
                    ChunkState::Invalid { reason } => format!("INVALID: {reason}"),
                };
                let temp =
                    if s.temp_folders > 0 { format!(" ({} temporary folders)", s.temp_folders) } else { String::new() };
                println!("  chunk {:4}  frames {}..{}  {state}{temp}", s.index, s.run[0], s.run[1]);
            }
            if b.layout.stitched.join("summary.json").exists() {
                println!("stitched: {}", b.layout.stitched.display());
            }
            Ok(())
        }
        BatchCommand::Slurm { batch_dir, partition, time, cpus, mem, aviary, submit } => {
            let options = SlurmOptions { partition, time, cpus, mem, aviary };
            let scripts = batch::write_scripts(&batch_dir, &options)?;
            println!(
                "wrote {}, {} and {}",
                scripts.chunks.display(),
                scripts.stitch.display(),
                scripts.submit.display()
            );
            match &scripts.array {
                Some(a) => println!("  array {a} (the chunks not done yet)"),
                None => println!("  every chunk is done: only the stitch job"),
            }
            if submit {
                let s = batch::slurm::submit(&scripts)?;
                if let Some(a) = &s.array_job {
                    println!("submitted array job {a}");
                }
                println!("submitted stitch job {} (after the array succeeds)", s.stitch_job);
            } else {
                println!("  submit with: bash {}", batch::slurm::shell_quote(&scripts.submit.to_string_lossy())?);
            }
            Ok(())
        }
        BatchCommand::Stitch { batch_dir, force, allow_missing } => {
            let report = batch::stitch(&batch_dir, StitchOptions { ignore_project_changes: force, allow_missing })?;
            print_stitch(&report);
            Ok(())
        }
    }
}
