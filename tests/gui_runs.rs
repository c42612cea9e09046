//! Runs in the app beyond the happy path: cancelling a run from the Run panel (the UI keeps
//! drawing and answering while the worker runs, reports the cancel, and nothing is written),
//! crash recovery of the ID-switch review's corrections (autosaved, offered and restored),
//! the real encl4 footage from detecting boxes in the Run panel to a run's review and report,
//! and reading leg bands from the Run panel.

use crate::gui::{
    close_window, corrections_of, encl4_copy, open, open_and_run, press, press_key, run_state,
    synthetic_detections_project, wait_until,
};
use aviary::detect::run::{detect_project, DetectRequest};
use aviary::detect::{DetectOptions, DetectionTable};
use aviary::gui::document::load_recovery;
use aviary::gui::runs::DetectStatus;
use aviary::gui::runs::RunStatus;
use aviary::gui::views::review::ReviewAction;
use aviary::project::Project;
use aviary::track::corrections::{apply_corrections, corrections_path, load_corrections};
use egui_kittest::kittest::{NodeT, Queryable};

fn run_status(h: &crate::gui::AppHarness) -> &RunStatus {
    &h.state().session.as_ref().unwrap().run_status
}

fn detect_status(h: &crate::gui::AppHarness) -> &DetectStatus {
    &h.state().session.as_ref().unwrap().detect_status
}

/// The real encl4 footage end to end in the app: its two calibrated cameras (GoPro3, GoPro5)
/// in runs, GoPro5's missing boxes detected from the Run panel (cancelled once, then resumed
/// from the frames already done), a SIFT run of the pair, its results in the 3D view, the
/// ID-switch review and the report.
#[test]
fn encl4_boxes_detected_from_the_run_panel_then_a_run_of_the_calibrated_pair_opens_for_review() {
    let (_dir, root) = encl4_copy();
    let mut project = Project::open(&root).unwrap();
    for c in &mut project.spec.cameras {
        c.in_runs = c.name == "GoPro3" || c.name == "GoPro5";
    }
    // The two views' boxes (a nest box, branches in the wind) lie on none of each other's
    // epipolar lines: by default a run would leave every one of them out of SIFT as unpairable.
    // Here SIFT describes them, to show the matches' fates of real footage.
    project.spec.params.matching.sift_unpairable_boxes = true;
    project.save().unwrap();
    // What the engine's background subtraction finds in GoPro5, written nowhere.
    let request = DetectRequest {
        kind: aviary::config::DetectorKind::Bgsub,
        cameras: vec!["GoPro5".into()],
        frames: None,
        model: None,
        options: DetectOptions { force: true, dry_run: true },
    };
    let expected = detect_project(&project, &request, &mut |_, _, _| true).unwrap().remove(0).table;
    assert!(!root.join("detections/GoPro5.csv").exists());

    let mut h = open(&root, [1400.0, 1000.0]);
    wait_until(&mut h, "first frames", |a| a.frames_ready());
    press(&mut h, "Runs & tracks");
    h.get_by_label_contains("No detector boxes yet: GoPro5.");
    press(&mut h, "Detect boxes");
    assert!(detect_status(&h).is_running());
    assert!(h.query_all_by_label("Cancel detection").count() == 1);
    press(&mut h, "Cancel detection");
    wait_until(&mut h, "the cancelled detection", |a| !a.session.as_ref().unwrap().detect_status.is_running());
    assert!(
        matches!(detect_status(&h), DetectStatus::Cancelled(c) if c == &["GoPro5".to_string()]),
        "{:?}",
        detect_status(&h)
    );
    let cache = aviary::detect::DetectionCache::load(&root.join("detections/GoPro5.csv")).unwrap().unwrap();
    let kept: usize = cache.frames.iter().map(|r| r[1] - r[0]).sum();
    assert!((1..100).contains(&kept), "{kept} frames kept");
    h.step();
    h.get_by_label_contains("The detection was cancelled");
    // Detect boxes goes on from the frames already done.
    press(&mut h, "Detect boxes");
    wait_until(&mut h, "the detection", |a| !a.session.as_ref().unwrap().detect_status.is_running());
    let DetectStatus::Finished(summaries) = detect_status(&h).clone() else {
        panic!("{:?}", detect_status(&h));
    };
    assert_eq!(summaries.len(), 1);
    assert_eq!((summaries[0].camera.as_str(), summaries[0].frames), ("GoPro5", [0, 100]));
    assert_eq!(summaries[0].frames_cached, kept);
    assert_eq!(summaries[0].frames_detected, 100 - kept);
    // The app shows, and the file holds, exactly the engine's boxes.
    let shown = h.state().session.as_ref().unwrap().detections.get("GoPro5").cloned().expect("GoPro5's boxes loaded");
    assert_eq!(shown, expected);
    assert_eq!(DetectionTable::load(&root.join("detections/GoPro5.csv")).unwrap(), expected);
    assert_eq!(summaries[0].boxes, expected.frames.values().map(Vec::len).sum::<usize>());
    assert!(summaries[0].boxes > 0);
    h.step();
    assert_eq!(h.query_all_by_label_contains("No detector boxes yet").count(), 0);
    h.get_by_label_contains(&format!("GoPro5: {} boxes in 100 frames (bgsub)", summaries[0].boxes));

    // The match view of the pair: GoPro5's new boxes have keypoints; only the pair's own
    // cameras are spoken of (the uncalibrated GoPro1, 2 and 4 are not in it).
    h.state_mut().state.mode = aviary::gui::state::Mode::Matches;
    h.state_mut().match_view.camera_a = Some(2);
    h.state_mut().match_view.camera_b = Some(4);
    h.run_steps(2);
    wait_until(&mut h, "the pair's matches", |a| {
        !a.match_view.busy() && (a.match_view.result.is_some() || a.match_view.error.is_some())
    });
    let outcome = h.state().match_view.result.clone().expect("the pair's matches");
    assert_eq!((outcome.camera_a, outcome.camera_b), (2, 4));
    let in_boxes = shown.frame(outcome.frame).len();
    assert!(!outcome.keypoints_b.is_empty() || in_boxes == 0, "GoPro5's boxes give keypoints");
    assert!(outcome.warnings.iter().all(|w| !w.contains("GoPro1") && !w.contains("GoPro4")), "{:?}", outcome.warnings);
    press(&mut h, "Runs & tracks");
    // A run of the calibrated pair with SIFT over all 100 frames.
    assert!(!h.state().run_form.fast);
    press(&mut h, "Start run");
    wait_until(&mut h, "the run's results", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    h.step();
    h.step();
    let run = run_state(&h).clone();
    assert_eq!(run.summary["cameras"], serde_json::json!(["GoPro3", "GoPro5"]));
    assert_eq!(run.summary["frames"], serde_json::json!([0, 100]));
    let pair = &run.summary["matching"]["pairs"]["GoPro3,GoPro5"]["counts"];
    let count = |k: &str| pair[k].as_u64().unwrap_or_else(|| panic!("{k} in {pair}"));
    assert!(count("initial") > 0, "SIFT matched the two real views: {pair}");
    assert_eq!(run.summary["matching"]["unpairable_boxes"], 0);
    let fates = ["kept", "rejected_landmark", "rejected_epipolar", "rejected_both", "rejected_cluster"];
    assert_eq!(fates.iter().map(|k| count(k)).sum::<u64>(), count("initial"), "every match has one fate: {pair}");
    assert_eq!(run.frame_stats.len(), 100);
    // The app shows what the engine wrote (GoPro3's one imported box is a nest box, GoPro5's
    // boxes are mostly branches moving in the wind; no bird was found in both views by eye).
    let written = std::fs::read_to_string(&run.layout.trajectories).unwrap();
    assert_eq!(run.rows.len(), written.lines().count() - 1);
    assert_eq!(run.summary["tracking"]["tracks"].as_u64().unwrap() as usize, run.tracks.len());
    if run.tracks.is_empty() {
        h.get_by_label_contains(&format!("This run found no tracks: all {} SIFT matches", count("initial")));
    }
    // The 3D view is drawn with the run (enclosure and the two cameras); each candidate of the
    // review jumps to its frame; the report lists the pair's matches.
    assert!(h.state().session.as_ref().unwrap().view3d_rect.is_some());
    for (i, c) in run.events.iter().enumerate() {
        h.state_mut().review_action(ReviewAction::Jump(i));
        h.step();
        assert_eq!(h.state().session.as_ref().unwrap().frame as i64, c.frame);
    }
    press(&mut h, "Report");
    h.get_by_label_contains("GoPro3,GoPro5");

    // By default (the parameter back off, an undoable edit) the run leaves the unpairable boxes
    // out of SIFT and says so.
    let s = h.state_mut().session.as_mut().unwrap();
    let before = Box::new(s.doc.project.spec.params.clone());
    let mut after = before.clone();
    after.matching.sift_unpairable_boxes = false;
    assert!(s.apply(aviary::gui::document::Edit::SetParams { before, after }, 0.0));
    let first_run = run.layout.trajectories.clone();
    press(&mut h, "Runs & tracks");
    press(&mut h, "Start run");
    wait_until(&mut h, "the second run's results", |a| {
        a.session.as_ref().and_then(|s| s.run.as_ref()).is_some_and(|r| r.layout.trajectories != first_run)
    });
    h.step();
    let second = run_state(&h).clone();
    let m = &second.summary["matching"];
    let n = |k: &str| m[k].as_u64().unwrap();
    assert!(n("unpairable_boxes") * 2 >= n("boxes"), "most boxes of these views are unpairable: {m}");
    assert!(n("described_boxes") + n("unpairable_boxes") <= n("boxes"));
    assert!(m["all_pairs"]["counts"]["initial"].as_u64().unwrap() < count("initial"));
    // The Report tab (still open) gives the count and why it holds no SIFT matches; the lanes
    // say why the run found no tracks.
    let note = aviary::matching::stats::sift_boxes_note(
        n("boxes") as usize,
        n("described_boxes") as usize,
        n("unpairable_boxes") as usize,
    );
    h.get_by_label(&note);
    if n("described_boxes") == 0 {
        h.get_by_label_contains("no box was left that a box of another view could pair with");
    }
    if second.tracks.is_empty() {
        h.state_mut().timeline_tab = aviary::gui::app::TimelineTab::Lanes;
        h.run_steps(2);
        h.get_by_label_contains("have no box in another view near their epipolar line");
    }
}

/// A box-centre run from the Run panel of a 30 s scene of 20 birds (900 frames: long enough to
/// still be running while a test cancels it or closes the window).
fn start_a_long_fast_run() -> (tempfile::TempDir, crate::gui::AppHarness) {
    let dir = synthetic_detections_project(3, 20, 30.0);
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    press(&mut h, "Box centres only (fast: no SIFT, no video decoding)");
    press(&mut h, "Start run");
    (dir, h)
}

#[test]
fn cancelling_a_run_from_the_panel_keeps_the_ui_responsive_and_writes_nothing() {
    let (dir, mut h) = start_a_long_fast_run();
    assert!(run_status(&h).is_running());
    h.get_by_label("You can keep working while it runs.");
    // The UI thread keeps drawing frames while the worker runs: it sees the progress move.
    let mut seen = std::collections::BTreeSet::new();
    let mut frames_drawn = 0;
    wait_until(&mut h, "progress of the run", |a| match &a.session.as_ref().unwrap().run_status {
        RunStatus::Running { frames_done, .. } => *frames_done >= 2,
        other => panic!("the run ended before it could be cancelled: {other:?}"),
    });
    while seen.len() < 3 {
        h.step();
        frames_drawn += 1;
        match run_status(&h) {
            RunStatus::Running { frames_done, .. } => seen.insert(*frames_done),
            other => panic!("the run ended before it could be cancelled: {other:?}"),
        };
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // And it answers input: the scrubber steps while the run goes on.
    let before = h.state().frame();
    press_key(&mut h, egui::Key::ArrowRight);
    assert_eq!(h.state().frame(), before + 1);
    assert!(run_status(&h).is_running(), "still running after {frames_drawn} frames drawn");
    let label = match run_status(&h) {
        RunStatus::Running { frames_total, .. } => format!("/{frames_total} frames"),
        _ => unreachable!(),
    };
    assert!(h.query_all_by_label_contains(&label).count() == 1, "the progress bar shows {label}");
    // Cancel: the panel says so, no run is loaded, no run folder (whole or half) is left.
    press(&mut h, "Cancel");
    wait_until(&mut h, "the cancel", |a| !a.session.as_ref().unwrap().run_status.is_running());
    h.run_steps(2);
    assert!(matches!(run_status(&h), RunStatus::Cancelled), "{:?}", run_status(&h));
    h.get_by_label("The run was cancelled; nothing was written.");
    assert!(h.state().session.as_ref().unwrap().run.is_none());
    let runs = dir.path().join("runs");
    let left: Vec<_> = std::fs::read_dir(&runs).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "nothing written under runs/: {left:?}");
    // Start is offered again.
    assert!(!h.get_by_label("Start run").accesskit_node().is_disabled());
}

/// With the identity vote on, the Run panel says which stage a run is in once its own tracking
/// is done (the bar counts the passes' frames too), and so does the question on closing; a
/// cancel during the passes writes nothing.
#[test]
fn the_run_panel_counts_the_identity_votes_passes() {
    let dir = synthetic_detections_project(3, 20, 30.0);
    let mut h = open(dir.path(), [1400.0, 900.0]);
    let s = h.state_mut().session.as_mut().unwrap();
    let before = Box::new(s.doc.project.spec.params.clone());
    let mut after = before.clone();
    after.tracking.identity_vote = true;
    assert!(s.apply(aviary::gui::document::Edit::SetParams { before, after }, 0.0));
    press(&mut h, "Runs & tracks");
    press(&mut h, "Box centres only (fast: no SIFT, no video decoding)");
    press(&mut h, "Start run");
    wait_until(&mut h, "the identity vote's passes", |a| match &a.session.as_ref().unwrap().run_status {
        RunStatus::Running { vote_passes, .. } => vote_passes.is_some(),
        other => panic!("the run ended before its passes were seen: {other:?}"),
    });
    h.run_steps(2);
    let RunStatus::Running { frames_total, vote_passes: Some((_, passes)), .. } = run_status(&h).clone() else {
        panic!("{:?}", run_status(&h))
    };
    assert_eq!((frames_total, passes), (900 * 12, 11));
    h.get_by_label_contains("Identity vote: ");
    h.get_by_label_contains(" of 11 passes done (the bar counts the run's frames and each pass's).");
    h.get_by_label_contains(&format!("/{frames_total} frames"));
    close_window(&mut h);
    h.get_by_label_contains("a run, in its identity vote (");
    press(&mut h, "Keep working");
    press(&mut h, "Cancel");
    wait_until(&mut h, "the cancel", |a| !a.session.as_ref().unwrap().run_status.is_running());
    h.run_steps(2);
    assert!(matches!(run_status(&h), RunStatus::Cancelled), "{:?}", run_status(&h));
    let runs = dir.path().join("runs");
    let left: Vec<_> = std::fs::read_dir(&runs).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "nothing written under runs/: {left:?}");
}

/// Closing the window while a run goes on asks first (nothing unsaved, but the run would be
/// lost): "Keep working" leaves it running; "Stop and close" cancels it, and the window closes
/// once it has stopped, with nothing written.
#[test]
fn closing_while_a_run_goes_on_asks_then_stops_it_before_closing() {
    let (dir, mut h) = start_a_long_fast_run();
    wait_until(&mut h, "progress of the run", |a| match &a.session.as_ref().unwrap().run_status {
        RunStatus::Running { frames_done, .. } => *frames_done >= 2,
        other => panic!("the run ended before the window was closed: {other:?}"),
    });
    assert!(!h.state().is_dirty());
    close_window(&mut h);
    h.get_by_label("Stop what is running and close?");
    h.get_by_label_contains("a run, at frame");
    assert!(!h.state().closing());
    press(&mut h, "Keep working");
    assert!(h.query_by_label("Stop what is running and close?").is_none());
    assert!(run_status(&h).is_running(), "{:?}", run_status(&h));
    close_window(&mut h);
    press(&mut h, "Stop and close");
    wait_until(&mut h, "the stopped run", |a| !a.session.as_ref().unwrap().run_status.is_running());
    h.run_steps(2);
    assert!(matches!(run_status(&h), RunStatus::Cancelled), "{:?}", run_status(&h));
    assert!(h.state().closing(), "the window closes once the run has stopped");
    let runs = dir.path().join("runs");
    let left: Vec<_> = std::fs::read_dir(&runs).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "nothing written under runs/: {left:?}");
}

#[test]
fn a_review_correction_and_a_reviewed_mark_survive_a_crash_through_the_autosave() {
    let dir = synthetic_detections_project(5, 10, 4.0);
    let root = dir.path().to_path_buf();
    let (run_dir, swap, rows, mark) = {
        let mut h = open_and_run(&root);
        h.state_mut().state.autosave_secs = 0.0;
        let run = run_state(&h).clone();
        let c = run.candidates.iter().find(|c| c.track_b.is_some()).expect("a two-track candidate").clone();
        h.state_mut().session.as_mut().unwrap().set_frame(c.frame);
        h.state_mut().select_track(Some(c.track_a), false);
        h.state_mut().select_track(c.track_b, true);
        h.state_mut().review_action(ReviewAction::Swap);
        let list = corrections_of(&h);
        assert_eq!(list.len(), 1);
        h.state_mut().review_action(ReviewAction::Jump(0));
        h.state_mut().review_action(ReviewAction::ToggleReviewed);
        let marks = h.state().session.as_ref().unwrap().doc.reviewed[&run.layout.dir].clone();
        assert_eq!(marks.len(), 1);
        assert!(h.state().is_dirty());
        wait_until(&mut h, "the autosave", |_| {
            load_recovery(&root).ok().flatten().is_some_and(|r| {
                r.doc.corrections.get(&run.layout.dir) == Some(&list)
                    && r.doc.reviewed.get(&run.layout.dir) == Some(&marks)
            })
        });
        // Dropped without saving: a crash.
        (run.layout.dir.clone(), list[0].clone(), run.rows.clone(), marks)
    };
    // Not saved with the run.
    let saved = load_corrections(&corrections_path(&aviary::project::layout::RunLayout::new(&run_dir))).unwrap();
    assert!(saved.is_empty(), "{saved:?}");

    let mut h = open(&root, [1400.0, 900.0]);
    assert!(h.state().recovery.is_some(), "the autosave is offered");
    h.step();
    press(&mut h, "Restore");
    // The run with the restored correction opens; its tracks show it.
    wait_until(&mut h, "the corrected run", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    assert_eq!(corrections_of(&h), vec![swap.clone()]);
    assert_eq!(h.state().session.as_ref().unwrap().doc.reviewed.get(&run_dir), Some(&mark));
    h.step();
    let expected = aviary::gui::runs::group_tracks(&apply_corrections(&rows, std::slice::from_ref(&swap)));
    assert_eq!(run_state(&h).tracks, expected);
    assert!(h.state().is_dirty(), "restored, not saved yet");
    // Saving writes the correction with the run and drops the autosave.
    h.state_mut().save();
    crate::gui::wait_idle(&mut h);
    let saved = load_corrections(&corrections_path(&aviary::project::layout::RunLayout::new(&run_dir))).unwrap();
    assert_eq!(saved, vec![swap]);
    let layout = aviary::project::layout::RunLayout::new(&run_dir);
    assert_eq!(
        aviary::track::corrections::load_reviewed(&aviary::track::corrections::reviewed_path(&layout)).unwrap(),
        mark
    );
    assert!(load_recovery(&root).unwrap().is_none());
    drop(h);
    // Reopened: nothing to restore (what the autosave held is saved).
    let h = open(&root, [1400.0, 900.0]);
    assert!(h.state().recovery.is_none());
}

/// "Import boxes..." in the Run panel: the authors' raw YOLOv5 CSV of GoPro4 becomes that
/// camera's boxes exactly as the engine's import reads it (and as saved); a file that is not a
/// box table is refused with its name and line, and the camera keeps its boxes.
#[test]
fn boxes_imported_from_the_run_panel_are_the_engines_import_and_a_bad_file_is_refused_by_line() {
    use aviary::detect::{import, ImportFormat, ImportOptions};
    let (_dir, root) = encl4_copy();
    let raw = crate::common::shared().join("data/real-encl4/detections-base-yolov5/GoPro4.csv");
    let options = ImportOptions { image_size_px: Some((1920, 1080)), ..Default::default() };
    let format = ImportFormat::guess(&raw).unwrap();
    assert_eq!(format, ImportFormat::Yolov5Csv);
    let expected = import(&raw, format, &options).unwrap();
    // The project ships this very import; start without it.
    let shipped = root.join("detections/GoPro4.csv");
    assert!(DetectionTable::load(&shipped).unwrap() == expected);
    std::fs::remove_file(&shipped).unwrap();

    let mut h = open(&root, [1400.0, 1000.0]);
    press(&mut h, "Runs & tracks");
    h.get_by_label("Import boxes...");
    let loaded = |h: &crate::gui::AppHarness| h.state().session.as_ref().unwrap().detections.get("GoPro4").cloned();
    assert!(loaded(&h).is_none());
    h.get_by_label_contains("No detector boxes yet: GoPro1, GoPro2, GoPro4, GoPro5.");
    h.state_mut().import_boxes("GoPro4".into(), raw.clone());
    wait_until(&mut h, "the imported boxes", |a| {
        a.session.as_ref().unwrap().detections.get("GoPro4") == Some(&expected)
    });
    assert!(DetectionTable::load(&shipped).unwrap() == expected, "saved as imported");
    h.step();
    h.get_by_label_contains("No detector boxes yet: GoPro1, GoPro2, GoPro5.");
    assert!(h.state().status.contains("imported 562 boxes on 511 frames for GoPro4"), "{}", h.state().status);

    let bad = root.join("notes.txt");
    std::fs::write(&bad, "bird seen at the feeder\n").unwrap();
    let said = h.state().messages.len();
    h.state_mut().import_boxes("GoPro4".into(), bad.clone());
    wait_until(&mut h, "the refusal", |a| a.messages.len() > said);
    let message = h.state().messages.last().unwrap().clone();
    assert!(
        message.contains("cannot import boxes for GoPro4")
            && message.contains("notes.txt")
            && message.contains("line 1"),
        "{message}"
    );
    assert!(loaded(&h).as_ref() == Some(&expected), "the camera keeps its boxes");
    assert!(DetectionTable::load(&shipped).unwrap() == expected);
}

/// Leg bands read from the Run panel: without a roster the row says what to add; with one the
/// reader runs on a worker thread (progress and Cancel in the row) and writes each camera's
/// readings, the same as the engine's reader gives, and the status line says what it read.
#[test]
fn leg_bands_read_from_the_run_panel_are_the_band_readers() {
    let dir = crate::common::tempdir();
    let root = dir.path();
    let config = aviary::synth::SynthConfig {
        seed: 11,
        birds: 8,
        // The reader's background is a median over the clip: birds that sit through a
        // shorter clip are part of it. Bands are a few pixels: full HD.
        duration_secs: 1.5,
        cameras: 2,
        render_video: true,
        ..aviary::synth::SynthConfig::default()
    };
    crate::common::generate_quick(root, config);
    // The simulated reader's files go: the app's reader writes its own.
    for cam in ["cam1", "cam2"] {
        std::fs::remove_file(root.join(format!("detections/{cam}_bands.csv"))).unwrap();
    }
    std::fs::rename(root.join("birds.csv"), root.join("birds.csv.away")).unwrap();
    let mut h = open(root, [1400.0, 1000.0]);
    press(&mut h, "Runs & tracks");
    h.get_by_label_contains("add birds.csv");
    assert_eq!(h.query_all_by_label("Read leg bands").count(), 0);
    std::fs::rename(root.join("birds.csv.away"), root.join("birds.csv")).unwrap();
    h.run_steps(2);
    press(&mut h, "Read leg bands");
    assert!(h.state().session.as_ref().unwrap().bands_job.is_some());
    wait_until(&mut h, "the band reading", |a| a.session.as_ref().unwrap().bands_job.is_none());
    assert!(h.state().status.starts_with("leg bands read"), "{}", h.state().status);
    let written: Vec<_> = ["cam1", "cam2"]
        .iter()
        .map(|c| aviary::track::bands::BandReadings::load(&root.join(format!("detections/{c}_bands.csv"))).unwrap())
        .collect();
    let project = Project::open(root).unwrap();
    let direct = aviary::detect::bands::read_project_bands(&project, &[], &mut |_, _, _| true).unwrap();
    assert_eq!(direct.len(), 2);
    for (d, w) in direct.iter().zip(&written) {
        assert_eq!(&d.readings, w, "{}", d.camera);
        assert!(h.state().status.contains(&d.describe()), "{}", h.state().status);
    }
    assert!(written.iter().any(|w| !w.boxes.is_empty()), "the reader read some bands");
}
