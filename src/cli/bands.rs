//! `aviary bands`: reads the leg-band colours inside every detection box of each camera
//! (`detect::bands`) and writes `detections/<camera>_bands.csv`, which a run names its tracks by
//! (with the roster `birds.csv`). With the synthetic aviary's truth beside the project
//! (`detections/<camera>_truth.csv`) it also says how many readings are right.

use crate::detect::{DetectionTable, DetectionTruth};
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
    let roster_path = project.root.join("birds.csv");
    if !roster_path.exists() {
        anyhow::bail!(
            "{}: no roster — list the birds as bird_id,band_left,band_right (one row per bird) before reading bands",
            roster_path.display()
        );
    }
    let roster = Roster::load(&roster_path)?;
    let mut wanted: Vec<String> = roster.birds.iter().flat_map(|b| b.bands.iter().cloned()).collect();
    wanted.sort();
    wanted.dedup();
    let config = &project.spec.detector.bands;
    let unreadable = crate::track::bands::colour_list(&config.unreadable);
    let cameras: Vec<_> =
        project.spec.cameras.iter().filter(|c| args.camera.as_ref().is_none_or(|n| &c.name == n)).collect();
    if cameras.is_empty() {
        anyhow::bail!("no camera named '{}' in {}", args.camera.unwrap_or_default(), project.root.display());
    }
    for cam in cameras {
        let det_path = layout.detections(&cam.name);
        if !det_path.exists() {
            anyhow::bail!(
                "camera '{}' has no detections yet ({}); run `aviary detect` first",
                cam.name,
                det_path.display()
            );
        }
        let detections = DetectionTable::load(&det_path)?;
        let mut source = crate::video::open_camera(&project, cam)?;
        let bar = indicatif::ProgressBar::new(detections.frames.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} frames, eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(format!("bands {}", cam.name));
        let readings =
            crate::detect::bands::read_camera(source.as_mut(), &detections, &wanted, config, &mut |d, _| {
                bar.set_position(d as u64)
            })?;
        bar.finish_and_clear();
        let out = layout.detections_dir.join(format!("{}_bands.csv", cam.name));
        readings.save(&out)?;
        let boxes: usize = detections.frames.values().map(|v| v.len()).sum();
        let n: usize = readings.boxes.values().map(|v| v.len()).sum();
        print!("{}: {n} readings in {} of {boxes} boxes → {}", cam.name, readings.boxes.len(), out.display());
        let truth_path = layout.detections_dir.join(format!("{}_truth.csv", cam.name));
        if truth_path.exists() {
            let truth = DetectionTruth::load(&truth_path)?;
            let (right, wrong, chances) = against_truth(&readings, &truth, &roster, &unreadable);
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
