//! `aviary bands`: reads the leg-band colours inside every detection box of each camera
//! (`detect::bands`) and writes `detections/<camera>_bands.csv`, which a run names its tracks by
//! (with the roster `birds.csv`). With the synthetic aviary's truth beside the project
//! (`detections/<camera>_truth.csv`) it also says how many readings are right.

use crate::detect::DetectionTruth;
use crate::project::Project;
use crate::track::bands::{BandReadings, Roster};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `aviary bands`.
#[derive(Debug, Args)]
pub struct BandsArgs {
    pub project: PathBuf,
    /// Only this camera (default: all).
    #[arg(long)]
    pub camera: Option<String>,
}

/// Readings against the truth of the boxes: right (a colour a bird in the box wears), wrong,
/// and the (box, readable colour worn) chances.
fn against_truth(
    readings: &BandReadings,
    truth: &DetectionTruth,
    roster: &Roster,
    unreadable: &[String],
) -> (usize, usize, usize) {
    let worn = |ids: &[u32]| -> Vec<String> {
        let mut w: Vec<String> = ids
            .iter()
            .filter_map(|&id| roster.birds.iter().find(|b| b.bird_id == id as u64))
            .flat_map(|b| b.bands.iter().cloned())
            .filter(|c| !unreadable.contains(c))
            .collect();
        w.sort();
        w.dedup();
        w
    };
    let (mut right, mut wrong, mut chances) = (0, 0, 0);
    for (&f, boxes) in &truth.frames {
        for (k, ids) in boxes.iter().enumerate() {
            let w = worn(ids);
            chances += w.len();
            for c in readings.boxes.get(&(f, k)).map(|v| v.as_slice()).unwrap_or(&[]) {
                if w.contains(c) {
                    right += 1;
                } else {
                    wrong += 1;
                }
            }
        }
    }
    (right, wrong, chances)
}

pub fn run(args: BandsArgs) -> anyhow::Result<()> {
    let project = Project::open(&args.project)?;
    let layout = project.layout();
    let cameras: Vec<String> = args.camera.into_iter().collect();
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} frames, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut current = String::new();
    let done = crate::detect::bands::read_project_bands(&project, &cameras, &mut |camera, d, total| {
        if camera != current {
            current = camera.to_string();
            bar.reset();
            bar.set_length(total as u64);
            bar.set_message(format!("bands {camera}"));
        }
        bar.set_position(d as u64);
        true
    })?;
    bar.finish_and_clear();
    let roster = Roster::load(&project.root.join("birds.csv"))?;
    let unreadable = crate::track::bands::colour_list(&project.spec.detector.bands.unreadable);
    for cam in done {
        print!("{} → {}", cam.describe(), cam.path.display());
        let truth_path = layout.detections_dir.join(format!("{}_truth.csv", cam.camera));
        if truth_path.exists() {
            let truth = DetectionTruth::load(&truth_path)?;
            let (right, wrong, chances) = against_truth(&cam.readings, &truth, &roster, &unreadable);
            print!(
                "; against truth: {right} right, {wrong} wrong ({:.1} % right), {:.1} % of the worn readable colours read",
                100.0 * right as f64 / (right + wrong).max(1) as f64,
                100.0 * right as f64 / chances.max(1) as f64
            );
        }
        println!();
    }
    Ok(())
}
