//! The run report: the per-frame statistics a run writes (`frame_stats.csv`) against the run's
//! own totals and the engine's per-frame processing, the metrics of corrected trajectories
//! against ground truth, and the app's Report tab showing both (the engine's and the corrected
//! numbers side by side).

use crate::gui::{open_and_run, press, run_state, synthetic_detections_project, wait_until};
use crate::gui_matches::synthetic_video_project;
use aviary::gui::views::report::{frame_percentages, number, FRAME_SERIES};
use aviary::pipeline::{FrameReader, FrameStatsRow, Pipeline};
use aviary::project::layout::RunLayout;
use aviary::project::Project;
use aviary::track::corrections::{evaluate_corrected, Correction};
use aviary::track::output::{PointRecord, TrajectoryRow};
use egui_kittest::kittest::Queryable;
use nalgebra::Point3;
use std::sync::atomic::AtomicBool;

/// A full SIFT run over the small synthetic video project (3 cameras, 3 frames), into `out`.
fn sift_run(out: &std::path::Path) -> (Project, RunLayout) {
    let project = Project::open(synthetic_video_project()).unwrap();
    assert!(!project.spec.params.matching.box_centre_association);
    aviary::pipeline::run::run_engine(&project, None, Some(out.to_path_buf()), &mut |_| {}, &AtomicBool::new(false))
        .unwrap();
    (project, RunLayout::new(out))
}

#[test]
fn a_run_writes_per_frame_match_fates_that_add_up_to_its_summary() {
    let dir = crate::common::tempdir();
    let (project, run) = sift_run(&dir.path().join("run"));
    let rows: Vec<FrameStatsRow> = aviary::io::read_csv(&run.frame_stats).unwrap();
    assert_eq!(rows.iter().map(|r| r.frame).collect::<Vec<_>>(), vec![0, 1, 2]);
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(&run.summary).unwrap()).unwrap();
    let all = &summary["matching"]["all_pairs"]["counts"];
    let total = |f: fn(&FrameStatsRow) -> usize| rows.iter().map(f).sum::<usize>() as u64;
    assert_eq!(total(|r| r.matches), all["initial"].as_u64().unwrap());
    assert_eq!(total(|r| r.kept), all["kept"].as_u64().unwrap());
    assert_eq!(total(|r| r.rejected_landmark), all["rejected_landmark"].as_u64().unwrap());
    assert_eq!(total(|r| r.rejected_epipolar), all["rejected_epipolar"].as_u64().unwrap());
    assert_eq!(total(|r| r.rejected_both), all["rejected_both"].as_u64().unwrap());
    assert_eq!(total(|r| r.rejected_cluster), all["rejected_cluster"].as_u64().unwrap());
    assert!(total(|r| r.matches) > 0 && total(|r| r.rejected_by_rules()) > 0, "a scene with rejections: {rows:?}");
    // Each match has one fate.
    for r in &rows {
        assert_eq!(r.kept + r.rejected_by_rules() + r.rejected_cluster, r.matches, "{r:?}");
    }
    // The keypoints per frame are the cameras' (their mean per frame is the summary's).
    let mean_sum: f64 =
        summary["matching"]["keypoints"].as_object().unwrap().values().map(|k| k["mean"].as_f64().unwrap()).sum();
    let per_frame = rows.iter().map(|r| r.keypoints as f64).sum::<f64>() / rows.len() as f64;
    assert!((per_frame - mean_sum).abs() < 1e-9, "{per_frame} vs {mean_sum}");
    // Frame 0 (no tracks yet, so SIFT on every box some box of another view could pair with) as
    // the engine's own per-frame processing finds it; in the later frames the run described only
    // the boxes no track had claimed.
    let mut pipeline = Pipeline::new(&project, None).unwrap();
    let images = FrameReader::open(&project).unwrap().read(0).unwrap();
    let unpairable = pipeline.unpairable_boxes(&pipeline.frame_boxes(0), &images);
    let skip = |c: usize, b: usize| unpairable[c][b];
    let result = pipeline.process_unclaimed(0, &images, Some(&skip), None).unwrap();
    let mut fates = aviary::matching::stats::MatchStats::default();
    for p in &result.pairs {
        fates.add(&aviary::matching::stats::pair_stats(p, &|_, _| None));
    }
    assert_eq!(
        (rows[0].matches, rows[0].kept, rows[0].rejected_landmark, rows[0].rejected_epipolar),
        (fates.initial, fates.kept, fates.rejected_landmark, fates.rejected_epipolar)
    );
    assert_eq!(rows[0].keypoints, result.keypoints.iter().sum::<usize>());
    assert!(rows[1].keypoints < rows[0].keypoints, "claimed boxes are not described: {rows:?}");
    let count = |key: &str| summary["matching"][key].as_u64().unwrap() as usize;
    let (boxes, described, unpairable) = (count("boxes"), count("described_boxes"), count("unpairable_boxes"));
    assert!(described < boxes, "{described} of {boxes}");
    // The plotted series are those shares, in percent.
    let (_, all_rules, _) = FRAME_SERIES[0];
    let plotted = frame_percentages(&rows, all_rules);
    for (p, r) in plotted.iter().zip(rows.iter().filter(|r| r.matches > 0)) {
        assert_eq!(p[0], r.frame as f64);
        assert!((p[1] - 100.0 * r.rejected_by_rules() as f64 / r.matches as f64).abs() < 1e-12);
    }
    // The app reads them with the run and its Report tab plots them, with the keypoint table.
    let loaded = aviary::gui::runs::load_run(&run.dir).unwrap();
    assert_eq!(loaded.frame_stats, rows);
    let mut h = crate::gui::open(synthetic_video_project(), [1400.0, 900.0]);
    h.state_mut().state.mode = aviary::gui::state::Mode::Tracks;
    h.state_mut().open_run(run.dir.clone());
    wait_until(&mut h, "the run", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    h.state_mut().timeline_tab = aviary::gui::app::TimelineTab::Report;
    h.run_steps(3);
    h.get_by_label("Rejected matches per frame");
    assert_eq!(h.query_all_by_label_contains("no SIFT matches in this run").count(), 0);
    h.get_by_label("Keypoints per frame, by camera");
    // The pair table says why it counts only some boxes, and how to count them all.
    h.get_by_label(&aviary::matching::stats::sift_boxes_note(boxes, described, unpairable));
    let keypoints = summary["matching"]["keypoints"].as_object().unwrap();
    for (camera, k) in keypoints {
        assert!(h.query_all_by_label(camera).count() >= 1, "{camera} in the keypoint table");
        let mean = format!("{:.1}", k["mean"].as_f64().unwrap());
        assert!(h.query_all_by_label(&mean).count() >= 1, "{camera}'s mean {mean} shown");
    }
}

fn row(frame: i64, track_id: u64, x: f64) -> TrajectoryRow {
    TrajectoryRow { frame, track_id, x, y: 1.0, z: 1.0, vx: 0.0, vy: 0.0, vz: 0.0, n_views: 3, reproj_px: Some(0.5) }
}

#[test]
fn correcting_a_known_identity_switch_scores_perfectly_against_ground_truth() {
    // Two birds 1 m apart for 20 frames; the tracker swapped their identities at frame 10.
    let mut gt = Vec::new();
    let mut rows = Vec::new();
    for f in 0..20 {
        for (bird, x) in [(1u64, 0.5), (2, 1.5)] {
            gt.push(PointRecord {
                frame: f,
                id: bird,
                position_m: Point3::new(x, 1.0, 1.0),
                velocity_m_per_s: None,
                n_views: None,
                reproj_px: None,
                state: None,
                line: gt.len() as u64 + 2,
            });
            let track = if f < 10 { 10 + bird } else { 13 - bird };
            rows.push(row(f, track, x));
        }
    }
    rows.sort_by_key(|r| (r.frame, r.track_id));
    let raw = evaluate_corrected(&gt, &rows, &[], 0.1, 30.0);
    assert_eq!(raw.motmetrics.num_switches, 2);
    assert!(raw.identity.idf1 < 0.6, "half of each track is the other bird: {}", raw.identity.idf1);
    let swap = Correction::Swap { frame: 10, track_a: 11, track_b: 12 };
    let fixed = evaluate_corrected(&gt, &rows, std::slice::from_ref(&swap), 0.1, 30.0);
    assert_eq!(fixed.motmetrics.num_switches, 0);
    assert!((fixed.identity.idf1 - 1.0).abs() < 1e-12);
    assert!((fixed.motmetrics.mota - 1.0).abs() < 1e-12);
    assert!((fixed.hota.HOTA - 1.0).abs() < 1e-9, "HOTA {}", fixed.hota.HOTA);
    // A wrong correction (swapping back a frame late) is scored as worse than none.
    let late = Correction::Swap { frame: 11, track_a: 11, track_b: 12 };
    let wrong = evaluate_corrected(&gt, &rows, &[swap, late], 0.1, 30.0);
    assert!(wrong.identity.idf1 < fixed.identity.idf1 && wrong.motmetrics.num_switches == 2);
}

#[test]
fn the_report_tab_shows_the_corrected_metrics_next_to_the_engines() {
    let dir = synthetic_detections_project(5, 10, 3.0);
    let mut h = open_and_run(dir.path());
    press(&mut h, "Report");
    let run = run_state(&h).clone();
    let gt = run.ground_truth.clone().expect("the synthetic project has ground truth");
    let raw = &run.summary["evaluation"];
    let (threshold_m, fps) = (number(raw, "threshold").unwrap(), number(raw, "fps").unwrap());
    // With no corrections, scoring the trajectories again gives the run's own numbers.
    let again = serde_json::to_value(evaluate_corrected(&gt, &run.rows, &[], threshold_m, fps)).unwrap();
    for path in ["motmetrics/mota", "identity/idf1", "hota/HOTA", "motmetrics/num_switches"] {
        assert_eq!(number(&again, path), number(raw, path), "{path}");
    }
    h.get_by_label("Corrections made in the ID-switch review (left panel) are scored here too.");
    assert_eq!(h.query_all_by_label("corrected").count(), 0);
    // The synthetic aviary's birds wear leg bands: what naming by them did is shown.
    let bands = &run.summary["tracking"]["bands"];
    let named = format!("{} of 10", bands["birds_named"].as_u64().expect("the run named its tracks by leg bands"));
    assert_eq!(h.query_all_by_label("Leg bands").count(), 2, "the Run panel's row and the report's column");
    h.get_by_label("birds named");
    h.get_by_label(&named);
    h.get_by_label("filling a gap");
    // A swap at the worst two-track candidate: the corrected column appears with its numbers.
    let c = run.candidates.iter().find(|c| c.track_b.is_some()).expect("a two-track candidate").clone();
    h.state_mut().session.as_mut().unwrap().set_frame(c.frame);
    h.state_mut().select_track(Some(c.track_a), false);
    h.state_mut().select_track(c.track_b, true);
    h.state_mut().review_action(aviary::gui::views::review::ReviewAction::Swap);
    let corrections = crate::gui::corrections_of(&h);
    assert_eq!(corrections.len(), 1);
    wait_until(&mut h, "the corrected metrics", |a| {
        a.session.as_ref().and_then(|s| s.run.as_ref()).is_some_and(|r| r.corrected_for(&corrections).is_some())
    });
    h.run_steps(2);
    h.get_by_label("corrected");
    let expected = serde_json::to_value(evaluate_corrected(&gt, &run.rows, &corrections, threshold_m, fps)).unwrap();
    let shown = run_state(&h).corrected_for(&corrections).unwrap().report.clone().unwrap();
    assert_eq!(number(&shown, "identity/idf1"), number(&expected, "identity/idf1"));
    let idf1 = format!("{:.3}", number(&expected, "identity/idf1").unwrap());
    let raw_idf1 = format!("{:.3}", number(raw, "identity/idf1").unwrap());
    let count = h.query_all_by_label(&idf1).count();
    assert!(count >= if idf1 == raw_idf1 { 2 } else { 1 }, "corrected IDF1 {idf1} shown (engine's {raw_idf1})");
    // Undoing the correction goes back to the engine's numbers alone.
    h.state_mut().undo();
    h.run_steps(2);
    assert_eq!(h.query_all_by_label("corrected").count(), 0);
}
