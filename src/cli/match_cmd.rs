//! `aviary match`: cross-view matching statistics over a frame range (the paper's Tables 2–3).

use super::calibrate::open_frames;
use crate::pipeline::{Pipeline, StatsAccumulator};
use crate::project::Project;
use crate::Error;
use std::path::Path;

pub fn run(path: &Path, frames: Option<&str>, pair: Option<&str>, fast: bool, json: bool) -> anyhow::Result<()> {
    let mut project = Project::open(path)?;
    if fast {
        project.spec.params.matching.box_centre_association = true;
    }
    let only_pair = match pair {
        Some(text) => {
            let (a, b) = text
                .split_once(',')
                .ok_or_else(|| Error::Usage(format!("--pair '{text}' must name two cameras, such as GoPro3,GoPro5")))?;
            let ia = project.camera_index(a.trim()).ok_or_else(|| project.camera(a.trim()).unwrap_err())?;
            let ib = project.camera_index(b.trim()).ok_or_else(|| project.camera(b.trim()).unwrap_err())?;
            if ia == ib {
                return Err(Error::Usage("--pair needs two different cameras".into()).into());
            }
            Some((ia, ib))
        }
        None => None,
    };
    let mut pipeline = Pipeline::new(&project, only_pair)?;
    let (mut reader, range, _) = open_frames(&project, &pipeline, frames)?;
    let bar = indicatif::ProgressBar::new(range.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("matching {bar:40} {pos}/{len} frames, eta {eta}").expect("template"),
    );
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut acc = StatsAccumulator::default();
    for frame in range {
        let images = match &mut reader {
            Some(r) => r.read(frame)?,
            None => Vec::new(),
        };
        let result = pipeline.process(frame, &images)?;
        acc.add(&pipeline, &result);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let stats = acc.finish(&pipeline);
    if json {
        return super::print_json(&stats);
    }
    for w in &stats.warnings {
        eprintln!("warning: {w}");
    }
    println!("{} frames", stats.frames);
    for (cam, k) in &stats.keypoints {
        println!("  keypoints {cam:<10} [min {:.0}, max {:.0}]  {:.1} ± {:.1}", k.min, k.max, k.mean, k.std);
    }
    let pct = |v: f64| format!("{:.1} %", 100.0 * v);
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into());
    for (name, r) in stats.pairs.iter().chain([(&"all pairs".to_string(), &stats.all_pairs)]) {
        println!(
            "  {name:<16} matches {:>6}  kept {}  rejected: landmark {}, epipolar {}, both {}, cluster {}  precision {}  recall {}  box precision {}",
            r.counts.initial,
            pct(r.kept_fraction),
            pct(r.rejected_landmark_fraction),
            pct(r.rejected_epipolar_fraction),
            pct(r.rejected_both_fraction),
            pct(r.rejected_cluster_fraction),
            opt(r.precision),
            opt(r.recall),
            opt(r.box_precision)
        );
    }
    println!(
        "  multi-view observations {}  correct {}   triangulated birds {} ({:.2} views each)  correct {}",
        stats.observations.observations,
        opt(stats.observations.precision()),
        stats.birds.observations,
        stats.birds.views as f64 / stats.birds.observations.max(1) as f64,
        opt(stats.birds.precision())
    );
    Ok(())
}
