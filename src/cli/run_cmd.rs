//! `aviary run`: the whole engine over a frame range ([`crate::pipeline::run`]) with a progress
//! bar, then a short report of what it wrote.

pub use crate::pipeline::run::observations;
use crate::pipeline::run::{run_engine, RunProgress};
use crate::project::Project;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// As [`run_project`] with the box-centre fast path (no SIFT, no decoding).
pub fn run_project_fast(path: &Path, frames: Option<&str>, out: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    let mut project = Project::open(path)?;
    project.spec.params.matching.box_centre_association = true;
    run_opened(project, frames, out, false)
}

/// Runs the engine; returns the run folder.
pub fn run_project(path: &Path, frames: Option<&str>, out: Option<PathBuf>, quiet: bool) -> anyhow::Result<PathBuf> {
    run_opened(Project::open(path)?, frames, out, quiet)
}

/// Runs the engine on an opened project (its parameters as given), with a progress bar.
pub fn run_opened(
    project: Project,
    frames: Option<&str>,
    out: Option<PathBuf>,
    quiet: bool,
) -> anyhow::Result<PathBuf> {
    let frames = frames.map(super::calibrate::parse_range).transpose()?;
    let left_out = project.cameras_out_of_runs();
    if !quiet && !left_out.is_empty() {
        eprintln!("cameras left out of this run: {}", left_out.join(", "));
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
            .expect("template"),
    );
    bar.set_message("running");
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut progress = |p: RunProgress| {
        bar.set_length(p.frames_total as u64);
        bar.set_position(p.frames_done as u64);
        if let Some((done, passes)) = p.vote_passes {
            bar.set_message(format!("identity vote, {done} of {passes} passes done"));
        }
    };
    let never = AtomicBool::new(false);
    let outcome = run_engine(&project, frames, out, &mut progress, &never);
    bar.finish_and_clear();
    let outcome = outcome?;
    if !quiet {
        let matching = &outcome.matching;
        for w in &matching.warnings {
            eprintln!("warning: {w}");
        }
        for p in &outcome.video_problems {
            eprintln!("warning: {p}");
        }
        println!("run written to {}", outcome.dir.display());
        println!(
            "  {} frames, {} tracks, {} ID-switch candidates in {} review events",
            outcome.frames.len(),
            outcome.tracks,
            outcome.id_switch_candidates,
            outcome.id_switch_events
        );
        if let Some(v) = &outcome.vote {
            println!(
                "  identity vote of {} passes: {} of {} pieces relinked ({} by the fallback pairing, {} track tails kept)",
                v.voters, v.relinks, v.tracklets, v.fallback_links, v.kept_tails
            );
        }
        if let Some(b) = &outcome.bands {
            println!(
                "  named by leg bands: {} of {} birds of the roster; {} of {} pieces named by their readings, {} after \
                 a neighbouring piece, {} filling a gap in a bird's track, {} unnamed; {} exchanges of names moved by the \
                 readings; {:.1} % of the rows under a bird's id",
                b.birds_named,
                b.roster_birds,
                b.named_by_readings,
                b.pieces,
                b.named_by_neighbour,
                b.named_by_fill,
                b.unnamed,
                b.moved_exchanges,
                100.0 * b.named_points as f64 / b.points.max(1) as f64
            );
            for group in &b.indistinguishable {
                let ids: Vec<String> = group.iter().map(|i| i.to_string()).collect();
                println!(
                    "  warning: birds {} show the same readable band colours: the reader cannot tell them apart",
                    ids.join(", ")
                );
            }
        }
        if let Some(p) = matching.all_pairs.precision {
            println!("  match precision {p:.4}, recall {:.4}", matching.all_pairs.recall.unwrap_or(0.0));
        }
        let (described, unpairable) = (matching.described_boxes, matching.unpairable_boxes);
        if described < matching.boxes && (described > 0 || unpairable > 0) {
            println!(
                "  {} (unpairable: no box in another view within matching.centre_max_sampson_px of its \
                 epipolar line; tracking.sift_claimed_boxes and matching.sift_unpairable_boxes = true \
                 describe them)",
                crate::matching::stats::sift_boxes_note(
                    matching.boxes,
                    matching.described_boxes,
                    matching.unpairable_boxes
                )
            );
        }
        if let Some(e) = &outcome.evaluation {
            println!(
                "  vs ground truth: IDF1 {:.4}  HOTA {:.4}  MOTA {:.4}  ID switches {}  3D RMSE {:.2} cm",
                e.identity.idf1,
                e.hota.HOTA,
                e.motmetrics.mota,
                e.motmetrics.num_switches,
                e.rmse_m.unwrap_or(f64::NAN) * 100.0
            );
        }
    }
    Ok(outcome.dir)
}
