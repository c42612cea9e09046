//! The app's live match view driven headless through egui_kittest on a small synthetic aviary
//! with video: what it shows for a camera pair and frame must be what the engine's own
//! `Pipeline::process` finds, and it must follow parameter and frame changes.

use crate::gui::{wait_until, AppHarness};
use aviary::config::EngineConfig;
use aviary::gui::state::Mode;
use aviary::gui::views::camera::ViewTransform;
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

fn open(path: &Path, size: [f32; 2]) -> AppHarness {
    open_with_step(path, size, 0.25)
}

/// As [`open`], each step advancing the harness's clock by `step_secs`.
fn open_with_step(path: &Path, size: [f32; 2], step_secs: f32) -> AppHarness {
    let mut h = Harness::builder()
        .with_size(size)
        .with_step_dt(step_secs)
        .build_ui_state(|ui, app: &mut AviaryApp| app.show(ui), AviaryApp::new(egui::Context::default(), None));
    h.state_mut().open_project(path.to_path_buf());
    wait_until(&mut h, "the project's frames", |a| a.session.is_some() && a.frames_ready());
    h
}

/// Clicks the one widget with this label and lets the app apply it.
fn press(h: &mut AppHarness, label: &str) {
    h.run_steps(2);
    // Bring it into view (the parameter panel scrolls) and let the layout settle.
    h.get_by_label(label).scroll_to_me();
    h.run_steps(4);
    h.get_by_label(label).click();
    h.run_steps(2);
}

/// A synthetic aviary with full-HD video (3 cameras, 3 frames; birds need that size for SIFT to
/// find enough keypoints), its exact calibration, landmarks and ground truth, shared by the tests.
pub(crate) fn synthetic_video_project() -> &'static Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = crate::common::fixture_dir("gui-matches-synth");
        let config = aviary::synth::SynthConfig {
            seed: 21,
            birds: 20,
            duration_secs: 0.1,
            cameras: 3,
            render_video: true,
            ..aviary::synth::SynthConfig::default()
        };
        crate::common::generate_quick(&dir, config);
        dir
    })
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

/// The camera pair with the most putative matches in frame 0.
fn best_pair(root: &Path, params: &EngineConfig) -> (usize, usize) {
    let n = Project::open(root).unwrap().spec.cameras.len();
    let pairs = (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b)));
    pairs.max_by_key(|&(a, b)| engine_pair(root, params, 0, a, b).1.initial).unwrap()
}

fn shown(h: &AppHarness) -> &aviary::gui::worker::MatchOutcome {
    h.state().match_view.result.as_ref().expect("a result")
}

/// Waits for the view's answer to settle and checks every statistics line is on screen.
fn settle(h: &mut AppHarness) {
    // One frame for the view to notice what changed.
    h.run_steps(2);
    wait_until(h, "the matches", |a| !a.match_view.busy() && a.match_view.result.is_some());
    h.run_steps(2);
    let names = h.state().session.as_ref().unwrap().camera_names();
    for line in stat_lines(shown(h), &names) {
        h.get_by_label(&line);
    }
}

#[test]
fn the_match_view_shows_the_engines_matches_and_follows_parameters_and_frames() {
    let root = synthetic_video_project();
    // Its parameter edits leave a recovery copy in the project a few seconds later: in a copy of
    // its own, so the other tests that open the shared project are not asked to restore it.
    let copy = crate::common::tempdir();
    crate::common::copy_dir(root, copy.path());
    let mut h = open(copy.path(), [1300.0, 800.0]);
    press(&mut h, "Matches");
    assert_eq!(h.state().state.mode, Mode::Matches);
    h.get_by_label("Choose two cameras.");
    let params = h.state().document().unwrap().project.spec.params.clone();
    assert!(params.matching.epipolar_rule && params.matching.landmark_rule);
    // The pair with the most putative matches in frame 0 (chosen from the engine's own results).
    let (a, b) = best_pair(root, &params);
    let names = h.state().session.as_ref().unwrap().camera_names();
    press(&mut h, &format!("A: {}", names[a]));
    press(&mut h, &format!("B: {}", names[b]));
    settle(&mut h);
    let (pair, stats) = engine_pair(root, &params, 0, a, b);
    eprintln!("pair {a},{b} frame 0: {stats:?}");
    let o = shown(&h);
    assert_eq!((o.frame, o.camera_a, o.camera_b), (0, a, b));
    assert_eq!(o.pair, pair, "the view's matches are the engine's");
    assert_eq!(o.stats, stats);
    assert!(stats.initial >= 10, "a pair with matches to show: {stats:?}");
    assert!(stats.rejected_epipolar >= 1, "some rejected by the epipolar rule alone: {stats:?}");
    assert!(stats.has_truth);
    // The counts on screen are the engine's.
    h.get_by_label(&format!("matches: {}", stats.initial));
    h.get_by_label(&format!("kept: {}", stats.kept));
    h.get_by_label(&format!("rejected by the epipolar rule: {}", stats.rejected_epipolar));
    h.get_by_label(&format!("rejected by the landmark rule: {}", stats.rejected_landmark));
    h.get_by_label(&format!("rejected by both rules: {}", stats.rejected_both));
    h.get_by_label(&format!("precision before the rules: {:.1} %", 100.0 * stats.initial_precision().unwrap()));
    if let Some(p) = stats.precision() {
        h.get_by_label(&format!("precision of kept matches: {:.1} %", 100.0 * p));
    }
    let image = o.image_a.as_ref().expect("frame A");
    assert_eq!(image.size, [1920, 1080]);
    assert!(!o.keypoints_a.is_empty() && !o.keypoints_b.is_empty());
    for m in &o.pair.matches {
        assert_eq!(o.keypoints_a[m.keypoint_a], m.a_px, "match lines start at keypoint dots");
        assert_eq!(o.keypoints_b[m.keypoint_b], m.b_px);
    }
    // The masks drawn are the Canny fill the features ran in: their union is the engine's frame
    // mask of the same boxes, pixel for pixel.
    {
        use opencv::core::MatTraitConst;
        let project = Project::open(root).unwrap();
        let mut pipeline = Pipeline::new(&project, Some((a, b))).unwrap();
        let images = FrameReader::open(&project).unwrap().read(0).unwrap();
        let result = pipeline.process(0, &images).unwrap();
        let grey = aviary::features::FeatureExtractor::grey(images[a].as_ref().unwrap()).unwrap();
        let f = &params.features;
        let mask = aviary::features::mask::frame_mask(&grey, &result.boxes[a], f.canny_low, f.canny_high).unwrap();
        assert_eq!(o.masks_a.len(), result.boxes[a].len());
        let (w, h_px) = (mask.cols() as usize, mask.rows() as usize);
        let mut union = vec![false; w * h_px];
        for patch in &o.masks_a {
            let [pw, ph] = patch.image.size;
            for y in 0..ph {
                for x in 0..pw {
                    if patch.image.pixels[y * pw + x].a() > 0 {
                        union[(patch.origin_px[1] + y) * w + patch.origin_px[0] + x] = true;
                    }
                }
            }
        }
        let mut on = 0;
        for y in 0..h_px {
            for x in 0..w {
                let m = *mask.at_2d::<u8>(y as i32, x as i32).unwrap() > 0;
                assert_eq!(union[y * w + x], m, "mask pixel ({x}, {y})");
                on += m as usize;
            }
        }
        assert!(on > 100, "a mask to show: {on} pixels");
    }

    // Turn the epipolar rule off in the parameter panel (an unsaved edit): the view follows.
    press(&mut h, "Parameters");
    press(&mut h, "epipolar rule");
    let edited = h.state().document().unwrap().project.spec.params.clone();
    assert!(!edited.matching.epipolar_rule);
    assert!(h.state().is_dirty());
    settle(&mut h);
    let (pair_off, stats_off) = engine_pair(root, &edited, 0, a, b);
    let o = shown(&h);
    assert_eq!(o.pair, pair_off);
    assert_eq!(o.stats, stats_off);
    assert_eq!(stats_off.rejected_epipolar + stats_off.rejected_both, 0);
    assert!(o.pair.matches.iter().all(|m| !matches!(m.fate, MatchFate::RejectedEpipolar | MatchFate::RejectedBoth)));
    assert_eq!(stats_off.initial, stats.initial, "the rules do not change the putative matches");
    // What only the epipolar rule rejected now passes the rules; what both rejected is the
    // landmark rule's alone.
    assert_eq!(
        stats_off.kept + stats_off.rejected_cluster,
        stats.kept + stats.rejected_cluster + stats.rejected_epipolar
    );
    assert_eq!(stats_off.rejected_landmark, stats.rejected_landmark + stats.rejected_both);
    h.get_by_label("rejected by the epipolar rule: 0");
    h.get_by_label(&format!("kept: {}", stats_off.kept));

    // Another frame.
    h.state_mut().session.as_mut().unwrap().set_frame(2);
    settle(&mut h);
    let (pair2, stats2) = engine_pair(root, &edited, 2, a, b);
    assert_eq!(shown(&h).frame, 2);
    assert_eq!(shown(&h).pair, pair2);
    h.get_by_label(&format!("matches: {}", stats2.initial));
}

#[test]
fn snapshot_match_view() {
    let mut h = open(synthetic_video_project(), [1300.0, 700.0]);
    press(&mut h, "Matches");
    let names = h.state().session.as_ref().unwrap().camera_names();
    let params = h.state().document().unwrap().project.spec.params.clone();
    let (a, b) = best_pair(synthetic_video_project(), &params);
    press(&mut h, &format!("A: {}", names[a]));
    press(&mut h, &format!("B: {}", names[b]));
    settle(&mut h);
    // Nothing that names the temporary folder.
    h.state_mut().session.as_mut().unwrap().doc.project.spec.name = "synthetic aviary".into();
    h.state_mut().status = "opened project 'synthetic aviary' (3 cameras)".into();
    h.remove_cursor();
    h.run_steps(3);
    h.snapshot_options("match_view", &egui_kittest::SnapshotOptions::new().max_failed_pixels(200));
}

/// The UI position of image pixel `p` on side `k` of the match view, as last drawn.
fn side_pos(h: &AppHarness, k: usize, p: [f64; 2]) -> egui::Pos2 {
    let map = h.state().match_view.ui_from_image[k].expect("side drawn");
    map.transform_pos(egui::Pos2::new(p[0] as f32, p[1] as f32))
}

fn wheel(h: &mut AppHarness, at: egui::Pos2, notches: f32) {
    h.hover_at(at);
    h.step();
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: egui::Vec2::new(0.0, notches),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(2);
}

#[test]
fn the_match_view_zooms_and_pans_each_side_and_details_the_hovered_match() {
    use aviary::gui::views::matches::{distance_to_segment, match_details, HOVER_RADIUS};
    let root = synthetic_video_project();
    let mut h = open_with_step(root, [1300.0, 800.0], 0.02);
    press(&mut h, "Matches");
    let params = h.state().document().unwrap().project.spec.params.clone();
    let (a, b) = best_pair(root, &params);
    let names = h.state().session.as_ref().unwrap().camera_names();
    press(&mut h, &format!("A: {}", names[a]));
    press(&mut h, &format!("B: {}", names[b]));
    settle(&mut h);
    h.run_steps(2);
    let o = shown(&h).clone();
    assert!(!o.pair.matches.is_empty());
    // Point at the middle of the first kept match's line: that match (or one as close) is
    // hovered and its details are shown, its numbers the engine's.
    let pick = o.pair.matches.iter().position(|m| m.fate == MatchFate::Kept).unwrap_or(0);
    let hover_check = |h: &mut AppHarness, i: usize| {
        let (pa, pb) = (side_pos(h, 0, o.pair.matches[i].a_px), side_pos(h, 1, o.pair.matches[i].b_px));
        let at = pa + (pb - pa) * 0.5;
        h.hover_at(at);
        h.run_steps(2);
        let hovered = h.state().match_view.hovered.expect("a match under the pointer");
        let m = &o.pair.matches[hovered];
        let d = distance_to_segment(at, side_pos(h, 0, m.a_px), side_pos(h, 1, m.b_px));
        assert!(d <= HOVER_RADIUS && d <= 0.01 + distance_to_segment(at, pa, pb), "hovered {hovered} at {d}");
        let details = match_details(&o, hovered, &names);
        assert!(details.contains(&format!("descriptor distance: {:.1}", m.descriptor_distance)), "{details:?}");
        assert!(details.contains(&format!("ratio: {:.3} (test: below {:.2})", m.ratio, params.matching.ratio)));
        assert!(m.descriptor_distance > 0.0 && m.ratio < params.matching.ratio);
        for line in &details {
            h.get_by_label(line);
        }
    };
    hover_check(&mut h, pick);
    // The wheel zooms the left side at the cursor: the pixel under it stays there.
    let kp = o.pair.matches[pick].a_px;
    let cursor = side_pos(&h, 0, kp);
    let before = h.state().match_view.transforms[0].unwrap();
    wheel(&mut h, cursor, 3.0);
    let zoomed = h.state().match_view.transforms[0].unwrap();
    assert!(zoomed.zoom > before.zoom * 1.5, "zoom {} from {}", zoomed.zoom, before.zoom);
    let after = side_pos(&h, 0, kp);
    assert!((after - cursor).length() < 0.1, "{after:?} vs {cursor:?}");
    assert_eq!(h.state().match_view.transforms[1].unwrap(), ViewTransform::fit(egui::Vec2::new(1920.0, 1080.0)));
    // Dragging pans it: the grabbed pixel follows the pointer.
    let to = cursor + egui::Vec2::new(-40.0, 30.0);
    h.hover_at(cursor);
    h.drag_at(cursor);
    h.hover_at(cursor + (to - cursor) * 0.5);
    h.hover_at(to);
    h.drop_at(to);
    h.run_steps(2);
    assert!((side_pos(&h, 0, kp) - to).length() < 0.5, "{:?} vs {to:?}", side_pos(&h, 0, kp));
    // Lines follow the zoom: hovering works at the new scale.
    hover_check(&mut h, pick);
    // Double-click fits the side again.
    let inside = h.state().match_view.ui_from_image[0].unwrap().to().center();
    h.hover_at(inside);
    h.run_steps(1);
    // Two clicks in quick succession (this harness's steps are 20 ms).
    for pressed in [true, false, true, false] {
        h.event(egui::Event::PointerButton {
            pos: inside,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
        h.step();
    }
    h.run_steps(2);
    assert_eq!(h.state().match_view.transforms[0].unwrap(), ViewTransform::fit(egui::Vec2::new(1920.0, 1080.0)));
}
