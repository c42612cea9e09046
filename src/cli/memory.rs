//! `aviary memory`: runs the whole engine (as `aviary run` does, in this process) and samples its
//! resident memory (`VmRSS` of /proc/self/status) every N frames, writing the curve as CSV
//! (`frame,rss_mib`) and reporting resident memory after warm-up against the end: the check that
//! a long run (the issue asks for a 5-minute synthetic scene) stays flat. A benchmark, not a test:
//! the numbers depend on the machine and the allocator; nothing is asserted here.

use crate::bench::{peak_rss_mib, rss_mib, RssSample};
use crate::pipeline::run::{run_engine, RunProgress};
use crate::project::layout::RunLayout;
use crate::project::Project;
use crate::{Error, Result};
use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Arguments of `aviary memory`.
#[derive(Debug, Args)]
pub struct MemoryArgs {
    /// The project folder (or its project.toml).
    pub project: PathBuf,
    /// Frames to run, e.g. 0..9000 (default: all).
    #[arg(long)]
    pub frames: Option<String>,
    /// Sample resident memory every N frames.
    #[arg(long, default_value_t = 30)]
    pub every: usize,
    /// Frames counted as warm-up: the growth is measured from the first sample at or after it.
    #[arg(long, default_value_t = 900)]
    pub warmup_frames: usize,
    /// The box-centre fast path (no SIFT, no decoding) — needed for a `--no-video` synthetic scene.
    #[arg(long)]
    pub fast: bool,
    /// The run folder to write (default PROJECT/runs/run-…).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where to write the curve (default RUN/memory.csv).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A run's resident-memory curve.
#[derive(Debug, Clone, Serialize)]
pub struct MemoryCurve {
    /// The run folder the engine wrote.
    pub run_dir: PathBuf,
    /// Frames the run processed, `[start, end)`.
    pub frames: [usize; 2],
    /// One sample every `every` processed frames (the first after the first frame), and one after
    /// the last frame.
    pub samples: Vec<RssSample>,
    /// Peak resident memory of the process (`VmHWM`) when the run ended, MiB.
    pub peak_rss_mib: Option<f64>,
    /// Points of the trajectories the run wrote. With `tracking.memory_tail_frames` 0 the engine
    /// keeps every one in memory until the run ends, so resident memory grows with them; by
    /// default only each track's last frames are in memory, the rest in a temporary file.
    pub trajectory_points: usize,
    /// Of them, the points with an observation (not coasted or bridged): each also keeps what
    /// updated it, for the offline smoother.
    pub observed_points: usize,
}

impl MemoryCurve {
    /// What the trajectory points take in memory, MiB: `trajectory_points` ×
    /// `size_of::<TrackPoint>()`, plus one observation on the heap for each observed point
    /// (`size_of::<Observed>()` and the allocator's 16 bytes; a single-view point with several
    /// pixels keeps more), without the vectors' spare capacity: the growth a run must show.
    pub fn trajectory_mib(&self) -> f64 {
        let point = std::mem::size_of::<crate::track::TrackPoint>();
        let observation = std::mem::size_of::<crate::track::Observed>() + 16;
        (self.trajectory_points * point + self.observed_points * observation) as f64 / (1024.0 * 1024.0)
    }
}

/// Resident memory after warm-up against the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MemoryGrowth {
    /// The first sample at or after the warm-up frame.
    pub warmup_frame: usize,
    pub warmup_rss_mib: f64,
    pub end_frame: usize,
    pub end_rss_mib: f64,
    /// Largest sample after warm-up.
    pub max_after_warmup_mib: f64,
    /// `end_rss_mib − warmup_rss_mib`.
    pub growth_mib: f64,
    /// Least-squares slope of the samples after warm-up, MiB per 1000 frames.
    pub slope_mib_per_1000_frames: f64,
}

impl MemoryCurve {
    /// Growth after the first `warmup_frames` processed frames; `None` when fewer than two samples
    /// lie after the warm-up.
    pub fn growth(&self, warmup_frames: usize) -> Option<MemoryGrowth> {
        let from = self.frames[0] + warmup_frames;
        let after: Vec<&RssSample> = self.samples.iter().filter(|s| s.frame >= from).collect();
        let (first, last) = (*after.first()?, *after.last()?);
        if after.len() < 2 {
            return None;
        }
        let n = after.len() as f64;
        let mean_x = after.iter().map(|s| s.frame as f64).sum::<f64>() / n;
        let mean_y = after.iter().map(|s| s.rss_mib).sum::<f64>() / n;
        let sxx: f64 = after.iter().map(|s| (s.frame as f64 - mean_x).powi(2)).sum();
        let sxy: f64 = after.iter().map(|s| (s.frame as f64 - mean_x) * (s.rss_mib - mean_y)).sum();
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        Some(MemoryGrowth {
            warmup_frame: first.frame,
            warmup_rss_mib: first.rss_mib,
            end_frame: last.frame,
            end_rss_mib: last.rss_mib,
            max_after_warmup_mib: after.iter().map(|s| s.rss_mib).fold(f64::MIN, f64::max),
            growth_mib: last.rss_mib - first.rss_mib,
            slope_mib_per_1000_frames: slope * 1000.0,
        })
    }

    /// Writes `frame,rss_mib` atomically.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        crate::io::write_csv(path, &self.samples)
    }
}

/// Runs the engine on `project` over `frames` (all when `None`) into `out`, sampling resident
/// memory every `every` frames (≥ 1). Off Linux there is no /proc and the curve is refused.
pub fn memory_curve(
    project: &Project,
    frames: Option<std::ops::Range<usize>>,
    out: Option<PathBuf>,
    every: usize,
) -> Result<MemoryCurve> {
    if every == 0 {
        return Err(Error::Usage("--every must be at least 1 frame".into()));
    }
    if rss_mib().is_none() {
        return Err(Error::Usage("resident memory is read from /proc/self/status, which this system lacks".into()));
    }
    let start = frames.as_ref().map(|f| f.start).unwrap_or(0);
    let mut samples = Vec::new();
    let mut progress = |p: RunProgress| {
        let last = p.frames_done == p.frames_total;
        if p.frames_done > 0 && (p.frames_done % every == 0 || last) {
            if let Some(rss_mib) = rss_mib() {
                samples.push(RssSample { frame: start + p.frames_done, rss_mib });
            }
        }
    };
    let never = AtomicBool::new(false);
    let outcome = run_engine(project, frames, out, &mut progress, &never)?;
    let peak_rss_mib = peak_rss_mib();
    let rows = crate::track::read_trajectories(&RunLayout::new(&outcome.dir).trajectories)?;
    Ok(MemoryCurve {
        run_dir: outcome.dir,
        frames: [outcome.frames.start, outcome.frames.end],
        samples,
        peak_rss_mib,
        trajectory_points: rows.len(),
        observed_points: rows.iter().filter(|r| r.n_views.unwrap_or(0) > 0).count(),
    })
}

#[derive(Serialize)]
struct Report<'a> {
    curve_csv: &'a Path,
    run_dir: &'a Path,
    frames: [usize; 2],
    samples: usize,
    peak_rss_mib: Option<f64>,
    trajectory_points: usize,
    trajectory_mib: f64,
    growth: Option<MemoryGrowth>,
}

pub fn run(args: MemoryArgs) -> anyhow::Result<()> {
    let mut project = Project::open(&args.project)?;
    if args.fast {
        project.spec.params.matching.box_centre_association = true;
    }
    let frames = args.frames.as_deref().map(super::calibrate::parse_range).transpose()?;
    let curve = memory_curve(&project, frames, args.out, args.every)?;
    let csv = args.csv.unwrap_or_else(|| curve.run_dir.join("memory.csv"));
    curve.write_csv(&csv)?;
    let growth = curve.growth(args.warmup_frames);
    if args.json {
        return super::print_json(&Report {
            curve_csv: &csv,
            run_dir: &curve.run_dir,
            frames: curve.frames,
            samples: curve.samples.len(),
            peak_rss_mib: curve.peak_rss_mib,
            trajectory_points: curve.trajectory_points,
            trajectory_mib: curve.trajectory_mib(),
            growth,
        });
    }
    println!(
        "run of frames {}..{} written to {}; {} memory samples in {}",
        curve.frames[0],
        curve.frames[1],
        curve.run_dir.display(),
        curve.samples.len(),
        csv.display()
    );
    let tail = project.spec.params.tracking.memory_tail_frames;
    if tail > 0 {
        println!(
            "the run wrote {} trajectory points ({} of them with the observation the smoother needs), ≈ {:.1} MiB; \
             it kept only each track's last {} or more frames in memory (tracking.memory_tail_frames) and the \
             rest in a temporary file until the finish",
            curve.trajectory_points,
            curve.observed_points,
            curve.trajectory_mib(),
            tail
        );
    } else {
        println!(
            "the run keeps {} trajectory points ({} of them with the observation the smoother needs) until it \
             ends (tracking.memory_tail_frames = 0): ≈ {:.1} MiB of the growth is theirs",
            curve.trajectory_points,
            curve.observed_points,
            curve.trajectory_mib()
        );
    }
    match growth {
        Some(g) => println!(
            "resident memory: {:.1} MiB at frame {} (after warm-up), {:.1} MiB at frame {} (end), growth {:+.1} MiB \
             ({:+.3} MiB per 1000 frames), max after warm-up {:.1} MiB, peak {}",
            g.warmup_rss_mib,
            g.warmup_frame,
            g.end_rss_mib,
            g.end_frame,
            g.growth_mib,
            g.slope_mib_per_1000_frames,
            g.max_after_warmup_mib,
            curve.peak_rss_mib.map(|m| format!("{m:.1} MiB")).unwrap_or_else(|| "n/a".into())
        ),
        None => println!(
            "fewer than two samples after the {} warm-up frames: run more frames or sample more often",
            args.warmup_frames
        ),
    }
    Ok(())
}
