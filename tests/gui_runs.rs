//! Runs in the app beyond the happy path: cancelling a run from the Run panel (the UI keeps
//! drawing and answering while the worker runs, reports the cancel, and nothing is written), and
//! crash recovery of the ID-switch review's corrections (autosaved, offered and restored).

use crate::gui::{
    corrections_of, open, open_and_run, press, press_key, run_state, synthetic_detections_project, wait_until,
};
use aviary::gui::document::load_recovery;
use aviary::gui::runs::RunStatus;
use aviary::gui::views::review::ReviewAction;
use aviary::track::corrections::{apply_corrections, corrections_path, load_corrections};
use egui_kittest::kittest::{NodeT, Queryable};

fn run_status(h: &crate::gui::AppHarness) -> &RunStatus {
    &h.state().session.as_ref().unwrap().run_status
}

#[test]
fn cancelling_a_run_from_the_panel_keeps_the_ui_responsive_and_writes_nothing() {
    // 30 s of 20 birds: 900 frames, long enough to still be running when Cancel is pressed.
    let dir = synthetic_detections_project(3, 20, 30.0);
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    press(&mut h, "Box centres only (fast: no SIFT, no video decoding)");
    press(&mut h, "Start run");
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

#[test]
fn a_review_correction_survives_a_crash_through_the_autosave() {
    let dir = synthetic_detections_project(5, 10, 4.0);
    let root = dir.path().to_path_buf();
    let (run_dir, swap, rows) = {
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
        assert!(h.state().is_dirty());
        wait_until(&mut h, "the autosave", |_| {
            load_recovery(&root).ok().flatten().is_some_and(|r| r.doc.corrections.get(&run.layout.dir) == Some(&list))
        });
        // Dropped without saving: a crash.
        (run.layout.dir.clone(), list[0].clone(), run.rows.clone())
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
    h.step();
    let expected = aviary::gui::runs::group_tracks(&apply_corrections(&rows, std::slice::from_ref(&swap)));
    assert_eq!(run_state(&h).tracks, expected);
    assert!(h.state().is_dirty(), "restored, not saved yet");
    // Saving writes the correction with the run and drops the autosave.
    h.state_mut().save();
    crate::gui::wait_idle(&mut h);
    let saved = load_corrections(&corrections_path(&aviary::project::layout::RunLayout::new(&run_dir))).unwrap();
    assert_eq!(saved, vec![swap]);
    assert!(load_recovery(&root).unwrap().is_none());
    drop(h);
    // Reopened: nothing to restore (what the autosave held is saved).
    let h = open(&root, [1400.0, 900.0]);
    assert!(h.state().recovery.is_none());
}
