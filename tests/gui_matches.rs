//! The app's live match view driven headless through egui_kittest on a small synthetic aviary
//! with video: what it shows for a camera pair and frame must be what the engine's own
//! `Pipeline::process` finds, and it must follow parameter and frame changes.

use crate::common::tempdir;
use aviary::config::EngineConfig;
use aviary::gui::state::Mode;
use aviary::gui::views::matches::stat_lines;
use aviary::gui::AviaryApp;
use aviary::matching::pair::MatchFate;
use aviary::matching::stats::{pair_stats, MatchStats};
use aviary::matching::PairMatches;
use aviary::pipeline::{FrameReader, Pipeline};
use aviary::project::Project;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use std::path::Path;

type AppHarness = Harness<'static, AviaryApp>;

fn wait_until(h: &mut AppHarness, what: &str, cond: impl Fn(&AviaryApp) -> bool) {
    let start = std::time::Instant::now();
    while !cond(h.state()) {
        assert!(start.elapsed().as_secs() < 120, "timed out waiting for {what}; messages: {:?}", h.state().messages);
        std::thread::sleep(std::time::Duration::from_millis(10));
        h.step();
    }
}

fn open(path: &Path, size: [f32; 2]) -> AppHarness {
    let mut h = Harness::builder()
        .with_size(size)
        .build_ui_state(|ui, app: &mut AviaryApp| app.show(ui), AviaryApp::new(egui::Context::default(), None));
    h.state_mut().open_project(path.to_path_buf());
    wait_until(&mut h, "the project's frames", |a| a.session.is_some() && a.frames_ready());
    h
}

/// Clicks the one widget with this label and lets the app apply it.
fn press(h: &mut AppHarness, label: &str) {
    h.run_steps(2);
    h.get_by_label(label).click();
    h.run_steps(2);
}

/// A small synthetic aviary with video, its exact calibration, landmarks and ground truth.
fn synthetic_video_project(seed: u64) -> tempfile::TempDir {
    let dir = tempdir();
    let config = aviary::synth::SynthConfig {
        seed,
        birds: 5,
        duration_secs: 0.2,
        cameras: 3,
        width_px: 480,
        height_px: 270,
        render_video: true,
        ..aviary::synth::SynthConfig::default()
    };
    aviary::synth::generate(dir.path(), &config, &|_| {}).expect("generate");
    dir
}

/// The engine's own result for one pair and frame, with these parameters.
fn engine_pair(root: &Path, params: &EngineConfig, frame: usize, a: usize, b: usize) -> (PairMatches, MatchStats) {
    let mut project = Project::open(root).unwrap();
    project.spec.params = params.clone();
    let mut pipeline = Pipeline::new(&project, Some((a, b))).unwrap();
    let images = FrameReader::open(&project).unwrap().read(frame).unwrap();
    let result = pipeline.process(frame, &images).unwrap();
    let pair = result.pairs.into_iter().find(|p| p.camera_a == a && p.camera_b == b).expect("the pair");
    let stats = pair_stats(&pair, &|c, i| pipeline.truth_of(frame, c, i));
    (pair, stats)
}

fn shown(h: &AppHarness) -> &aviary::gui::worker::MatchOutcome {
    h.state().match_view.result.as_ref().expect("a result")
}

/// Waits for the view's answer to settle and checks every statistics line is on screen.
fn settle(h: &mut AppHarness) {
    wait_until(h, "the matches", |a| !a.match_view.busy() && a.match_view.result.is_some());
    h.run_steps(2);
    let names = h.state().session.as_ref().unwrap().camera_names();
    for line in stat_lines(shown(h), &names) {
        h.get_by_label(&line);
    }
}

#[test]
fn the_match_view_shows_the_engines_matches_and_follows_parameters_and_frames() {
    let dir = synthetic_video_project(21);
    let root = dir.path();
    let mut h = open(root, [1300.0, 800.0]);
    press(&mut h, "Matches");
    assert_eq!(h.state().state.mode, Mode::Matches);
    h.get_by_label("Choose two cameras.");
    let names = h.state().session.as_ref().unwrap().camera_names();
    press(&mut h, &format!("A: {}", names[0]));
    press(&mut h, &format!("B: {}", names[2]));
    settle(&mut h);
    let params = h.state().document().unwrap().project.spec.params.clone();
    assert!(params.matching.epipolar_rule && params.matching.landmark_rule);
    let (pair, stats) = engine_pair(root, &params, 0, 0, 2);
    let o = shown(&h);
    assert_eq!((o.frame, o.camera_a, o.camera_b), (0, 0, 2));
    assert_eq!(o.pair, pair, "the view's matches are the engine's");
    assert_eq!(o.stats, stats);
    assert!(stats.initial >= 10 && stats.kept >= 1, "a pair with matches to show: {stats:?}");
    assert!(stats.rejected_epipolar + stats.rejected_both >= 1, "some rejected by the epipolar rule: {stats:?}");
    assert!(stats.has_truth);
    // The counts on screen are the engine's.
    h.get_by_label(&format!("matches: {}", stats.initial));
    h.get_by_label(&format!("kept: {}", stats.kept));
    h.get_by_label(&format!("rejected by the epipolar rule: {}", stats.rejected_epipolar));
    h.get_by_label(&format!("rejected by the landmark rule: {}", stats.rejected_landmark));
    h.get_by_label(&format!("precision of kept matches: {:.1} %", 100.0 * stats.precision().unwrap()));
    let image = o.image_a.as_ref().expect("frame A");
    assert_eq!(image.size, [480, 270]);
    assert!(!o.keypoints_a.is_empty() && !o.keypoints_b.is_empty());
    for m in &o.pair.matches {
        assert_eq!(o.keypoints_a[m.keypoint_a], m.a_px, "match lines start at keypoint dots");
        assert_eq!(o.keypoints_b[m.keypoint_b], m.b_px);
    }

    // Turn the epipolar rule off in the parameter panel (an unsaved edit): the view follows.
    press(&mut h, "Parameters");
    press(&mut h, "epipolar rule");
    let edited = h.state().document().unwrap().project.spec.params.clone();
    assert!(!edited.matching.epipolar_rule);
    assert!(h.state().is_dirty());
    settle(&mut h);
    let (pair_off, stats_off) = engine_pair(root, &edited, 0, 0, 2);
    let o = shown(&h);
    assert_eq!(o.pair, pair_off);
    assert_eq!(o.stats, stats_off);
    assert_eq!(stats_off.rejected_epipolar + stats_off.rejected_both, 0);
    assert!(o.pair.matches.iter().all(|m| !matches!(m.fate, MatchFate::RejectedEpipolar | MatchFate::RejectedBoth)));
    assert_eq!(stats_off.initial, stats.initial, "the rules do not change the putative matches");
    assert!(stats_off.kept + stats_off.rejected_cluster >= stats.kept + stats.rejected_cluster);
    h.get_by_label("rejected by the epipolar rule: 0");
    h.get_by_label(&format!("kept: {}", stats_off.kept));

    // Another frame.
    h.state_mut().session.as_mut().unwrap().set_frame(3);
    settle(&mut h);
    let (pair3, stats3) = engine_pair(root, &edited, 3, 0, 2);
    assert_eq!(shown(&h).frame, 3);
    assert_eq!(shown(&h).pair, pair3);
    h.get_by_label(&format!("matches: {}", stats3.initial));
}

#[test]
fn snapshot_match_view() {
    let dir = synthetic_video_project(21);
    let mut h = open(dir.path(), [1300.0, 700.0]);
    press(&mut h, "Matches");
    let names = h.state().session.as_ref().unwrap().camera_names();
    press(&mut h, &format!("A: {}", names[0]));
    press(&mut h, &format!("B: {}", names[2]));
    settle(&mut h);
    h.state_mut().session.as_mut().unwrap().doc.project.spec.name = "synthetic aviary".into();
    h.remove_cursor();
    h.run_steps(3);
    h.snapshot_options("match_view", &egui_kittest::SnapshotOptions::new().max_failed_pixels(200));
}
