//! The desktop app driven headless through egui_kittest (rendered with wgpu on lavapipe for the
//! snapshots), its document/history model, the frame cache, and a smoke test of the real binary
//! in a real window under Xvfb.

use crate::common::{calib_ref, enclosure_rig, repo, tempdir};
use approx::assert_abs_diff_eq;
use aviary::calib::CalibrationSet;
use aviary::detect::DetectionTable;
use aviary::geometry::{Camera, LensModel};
use aviary::gui::document::{load_recovery, recovery_dir, Document, Edit, History, PointSet};
use aviary::gui::frame_cache::{FrameCache, FrameKey};
use aviary::gui::state::{Mode, State};
use aviary::gui::views::calibration::IntrinsicsStatus;
use aviary::gui::worker::ChessboardSource;
use aviary::gui::AviaryApp;
use aviary::landmarks::voronoi::convex_contains;
use aviary::project::points::{enclosure_corners, save_world_points, ENCLOSURE_DIMENSIONS_M};
use aviary::project::{CameraSpec, ImagePoint, ImagePoints, Project, ProjectSpec, WorldPoint};
use egui::{Modifiers, Pos2, Vec2};
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use egui_kittest::Node;
use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub(crate) type AppHarness = Harness<'static, AviaryApp>;

pub(crate) fn harness(size: [f32; 2]) -> AppHarness {
    Harness::builder()
        .with_size(size)
        .build_ui_state(|ui, app: &mut AviaryApp| app.show(ui), AviaryApp::new(egui::Context::default(), None))
}

pub(crate) fn open(path: &Path, size: [f32; 2]) -> AppHarness {
    let mut h = harness(size);
    h.state_mut().open_project(path.to_path_buf());
    wait_until(&mut h, "the project and its sources", |a| {
        a.session.as_ref().is_some_and(|s| s.cameras.iter().all(|c| c.source.is_some()))
    });
    h
}

pub(crate) fn wait_until(h: &mut AppHarness, what: &str, cond: impl Fn(&AviaryApp) -> bool) {
    let start = std::time::Instant::now();
    while !cond(h.state()) {
        assert!(start.elapsed().as_secs() < 120, "timed out waiting for {what}; messages: {:?}", h.state().messages);
        std::thread::sleep(std::time::Duration::from_millis(10));
        h.step();
    }
}

pub(crate) fn wait_idle(h: &mut AppHarness) {
    wait_until(h, "background work", |a| !a.busy());
    h.step();
}

/// A copy of `projects/encl4` (its landmarks, calibration points and clicks, detections) in a
/// temporary folder whose cameras read the repository's clips.
pub(crate) fn encl4_copy() -> (tempfile::TempDir, PathBuf) {
    let dir = tempdir();
    let src = repo().join("projects/encl4");
    let mut project = Project::open(&src).expect("encl4 opens");
    for c in &mut project.spec.cameras {
        c.source = src.join(&c.source).display().to_string();
    }
    project.root = dir.path().to_path_buf();
    project.save().expect("save the copy");
    for entry in std::fs::read_dir(&src).unwrap().flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "csv" || e == "json") {
            std::fs::copy(&path, dir.path().join(entry.file_name())).unwrap();
        }
    }
    let detections = dir.path().join("detections");
    std::fs::create_dir_all(&detections).unwrap();
    for entry in std::fs::read_dir(src.join("detections")).unwrap().flatten() {
        std::fs::copy(entry.path(), detections.join(entry.file_name())).unwrap();
    }
    let root = dir.path().to_path_buf();
    (dir, root)
}

pub(crate) fn click_at(h: &mut AppHarness, pos: Pos2) {
    h.hover_at(pos);
    h.drag_at(pos);
    h.drop_at(pos);
    h.step();
}

pub(crate) fn drag(h: &mut AppHarness, from: Pos2, to: Pos2) {
    h.hover_at(from);
    h.drag_at(from);
    h.hover_at(from + (to - from) * 0.5);
    h.hover_at(to);
    h.drop_at(to);
    h.step();
}

fn text_input<'a>(h: &'a AppHarness, placeholder: &'a str) -> Node<'a> {
    h.get_by(move |n| n.placeholder() == Some(placeholder))
}

/// The widget (not a plain label) with this text.
fn widget<'a>(h: &'a AppHarness, label: &'a str) -> Node<'a> {
    let mut found =
        h.query_all_by(move |n| n.label().as_deref() == Some(label) && n.role() != egui::accesskit::Role::Label);
    let node = found.next().unwrap_or_else(|| {
        let all: Vec<String> = h
            .query_all_by(|_| true)
            .filter_map(|n| n.accesskit_node().label())
            .filter(|l| l.contains(&label[..label.len().min(4)]))
            .collect();
        panic!("no widget labelled '{label}' among {}: {all:?}", h.query_all_by_label(label).count())
    });
    assert!(found.next().is_none(), "two widgets labelled '{label}'");
    node
}

/// Clicks the widget with this label (or plain text) once the tree is fresh, and lets the
/// app apply what the click did.
pub(crate) fn press(h: &mut AppHarness, label: &str) {
    let rect = |h: &AppHarness| match h.query_all_by_label(label).count() {
        1 => h.get_by_label(label).rect(),
        _ => widget(h, label).rect(),
    };
    // Bring it into view (a list may have scrolled to its selection) and let the layout settle.
    h.step();
    match h.query_all_by_label(label).count() {
        1 => h.get_by_label(label).scroll_to_me(),
        _ => widget(h, label).scroll_to_me(),
    }
    let mut last = rect(h);
    let mut stable = 0;
    for _ in 0..40 {
        h.step();
        let now = rect(h);
        stable = if now == last { stable + 1 } else { 0 };
        last = now;
        if stable >= 3 {
            break;
        }
    }
    match h.query_all_by_label(label).count() {
        1 => h.get_by_label(label).click(),
        _ => widget(h, label).click(),
    }
    h.step();
    h.step();
}

/// Focuses the text field with this placeholder and types into it.
fn type_into(h: &mut AppHarness, placeholder: &str, text: &str) {
    h.step();
    text_input(h, placeholder).focus();
    h.step();
    text_input(h, placeholder).type_text(text);
    h.step();
}

fn point(app: &AviaryApp, set: PointSet, camera: &str, name: &str) -> Option<ImagePoint> {
    app.document().and_then(|d| d.points(set).get(camera, name))
}

fn placed(p: Option<ImagePoint>) -> (f64, f64) {
    match p {
        Some(ImagePoint::Placed { x_px, y_px }) => (x_px, y_px),
        other => panic!("expected a placed point, found {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Frames, views

#[test]
fn opens_the_real_project_and_steps_through_frames() {
    let mut h = open(&repo().join("projects/encl4"), [1200.0, 800.0]);
    assert_eq!(h.state().frame_count(), 100);
    wait_until(&mut h, "first frames", |a| a.frames_ready());
    assert!(h.state().messages.is_empty(), "{:?}", h.state().messages);
    h.key_press(egui::Key::ArrowRight);
    h.step();
    assert_eq!(h.state().frame(), 1);
    h.key_press(egui::Key::End);
    h.step();
    assert_eq!(h.state().frame(), 99);
    wait_until(&mut h, "last frames", |a| a.frames_ready());
    press(&mut h, "Prev");
    assert_eq!(h.state().frame(), 98);
    h.key_press(egui::Key::Home);
    h.step();
    assert_eq!(h.state().frame(), 0);
    type_into(&mut h, "frame", "42");
    press(&mut h, "Go to frame");
    assert_eq!(h.state().frame(), 42);
    wait_until(&mut h, "frame 42", |a| a.frames_ready());
    // Play advances through frames as they become ready (read ahead), Pause stops.
    press(&mut h, "Play");
    wait_until(&mut h, "playback", |a| a.frame() >= 45);
    press(&mut h, "Pause");
    let stopped = h.state().frame();
    for _ in 0..5 {
        h.step();
    }
    assert_eq!(h.state().frame(), stopped);
}

#[test]
fn wheel_zooms_at_the_cursor_drag_pans_and_fit_resets() {
    let mut h = open(&repo().join("projects/encl4"), [1100.0, 700.0]);
    h.state_mut().focus(Some(1));
    h.step();
    h.step();
    let before = h.state().view_transform(1).expect("drawn");
    assert_eq!(before.zoom, 1.0);
    let cursor = h.state().ui_pos_of(1, 1400.0, 300.0).expect("drawn");
    h.hover_at(cursor);
    h.step();
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: Vec2::new(0.0, 3.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: Modifiers::NONE,
    });
    h.step();
    h.step();
    let zoomed = h.state().view_transform(1).expect("drawn");
    assert!(zoomed.zoom > 1.5, "zoom {}", zoomed.zoom);
    // The image point under the cursor stays under it.
    let under = h.state().image_px_at(1, cursor).expect("drawn");
    assert_abs_diff_eq!(under.x, 1400.0, epsilon = 0.05);
    assert_abs_diff_eq!(under.y, 300.0, epsilon = 0.05);
    // Dragging empty image (Project mode) pans: the grabbed image point follows the pointer.
    let to = cursor + Vec2::new(-120.0, 60.0);
    drag(&mut h, cursor, to);
    let under = h.state().image_px_at(1, to).expect("drawn");
    assert_abs_diff_eq!(under.x, 1400.0, epsilon = 0.5);
    assert_abs_diff_eq!(under.y, 300.0, epsilon = 0.5);
    press(&mut h, "Fit");
    h.step();
    assert_eq!(h.state().view_transform(1).expect("drawn"), before);
    // Esc goes back to the grid.
    h.key_press(egui::Key::Escape);
    h.step();
    assert_eq!(h.state().session.as_ref().and_then(|s| s.focused), None);
}

// ---------------------------------------------------------------------------------------------
// Landmarks

#[test]
fn landmarks_place_drag_undo_redo_skip_delete_rename_and_save() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1200.0, 800.0]);
    wait_until(&mut h, "first frames", |a| a.frames_ready());
    press(&mut h, "Landmarks");
    assert_eq!(h.state().state.mode, Mode::Landmarks);
    for name in ["perch-a", "perch-b"] {
        type_into(&mut h, "new landmark name", name);
        press(&mut h, "Add");
    }
    let names = &h.state().document().unwrap().project.spec.landmark_names;
    assert_eq!(names.len(), 35, "the project's 33 names and the two new ones");
    assert_eq!(&names[33..], &["perch-a", "perch-b"]);
    press(&mut h, "perch-a");

    // Place in a focused view.
    h.state_mut().focus(Some(0));
    h.step();
    h.step();
    let target = h.state().ui_pos_of(0, 600.0, 400.0).unwrap();
    click_at(&mut h, target);
    let (x, y) = placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a"));
    assert_abs_diff_eq!(x, 600.0, epsilon = 0.01);
    assert_abs_diff_eq!(y, 400.0, epsilon = 0.01);
    // The next name not yet handled in this view is selected.
    assert_eq!(h.state().session.as_ref().unwrap().selected_landmark.as_deref(), Some("perch-b"));
    assert!(h.state().is_dirty());
    h.get_by_label("unsaved changes");

    // Drag it: it follows the pointer (and becomes selected); one undo entry for the whole drag.
    let scale = h.state().ui_pos_of(0, 601.0, 400.0).unwrap().x - target.x;
    drag(&mut h, target, target + Vec2::new(40.0, 25.0));
    let (x2, y2) = placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a"));
    assert_abs_diff_eq!(x2, 600.0 + 40.0 / scale as f64, epsilon = 0.05);
    assert_abs_diff_eq!(y2, 400.0 + 25.0 / scale as f64, epsilon = 0.05);
    assert_eq!(h.state().session.as_ref().unwrap().selected_landmark.as_deref(), Some("perch-a"));

    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a")), (x, y));
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    assert_eq!(placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a")), (x2, y2));
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Y);
    h.step();
    assert_eq!(placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a")), (x2, y2));

    // Skip 'center-back3' in GoPro2 (the paper's 'x'), from the grid, pointing at that view.
    h.key_press(egui::Key::Escape);
    h.step();
    press(&mut h, "perch-b");
    let over_gopro2 = h.state().ui_pos_of(1, 960.0, 540.0).unwrap();
    h.hover_at(over_gopro2);
    h.step();
    h.key_press(egui::Key::X);
    h.step();
    assert_eq!(point(h.state(), PointSet::Landmarks, "GoPro2", "perch-b"), Some(ImagePoint::Skipped));
    // The list shows it per view.
    assert_eq!(h.query_all_by_label("x").count(), 1, "one skipped cell in the list");

    // Delete the placed one in GoPro1.
    press(&mut h, "perch-a");
    let over_gopro1 = h.state().ui_pos_of(0, 100.0, 100.0).unwrap();
    h.hover_at(over_gopro1);
    h.step();
    h.key_press(egui::Key::Delete);
    h.step();
    assert_eq!(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a"), None);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(placed(point(h.state(), PointSet::Landmarks, "GoPro1", "perch-a")), (x2, y2));

    // Rename everywhere.
    press(&mut h, "Rename");
    h.step();
    let rename = h.get_by(|n| n.value().as_deref() == Some("perch-a") && n.role() == egui::accesskit::Role::TextInput);
    rename.focus();
    h.step();
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::A);
    h.step();
    h.get_by(|n| n.role() == egui::accesskit::Role::TextInput && n.is_focused()).type_text("perch-c");
    h.step();
    press(&mut h, "Apply");
    let doc = h.state().document().unwrap();
    assert_eq!(&doc.project.spec.landmark_names[33..], ["perch-c", "perch-b"]);
    assert_eq!(placed(doc.landmarks.get("GoPro1", "perch-c")), (x2, y2));
    assert_eq!(doc.landmarks.get("GoPro1", "perch-a"), None);

    // Save: the files on disk hold what the app shows; the indicator clears.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::S);
    h.step();
    wait_idle(&mut h);
    assert!(!h.state().is_dirty());
    h.get_by_label("saved");
    let on_disk = Document::load(&root).unwrap();
    assert_eq!(&on_disk, h.state().document().unwrap());
    assert!(!recovery_dir(&root).exists());
}

#[test]
fn autosaved_changes_are_offered_after_a_crash() {
    let (_dir, root) = encl4_copy();
    {
        let mut h = open(&root, [1000.0, 700.0]);
        h.state_mut().state.autosave_secs = 0.0;
        press(&mut h, "Landmarks");
        type_into(&mut h, "new landmark name", "perch-top");
        press(&mut h, "Add");
        wait_until(&mut h, "the autosave", |_| root.join(".aviary-autosave/autosave.json").exists());
        // Dropped without saving: a crash.
    }
    let has_perch = |names: &[String]| names.iter().any(|n| n == "perch-top");
    assert!(!has_perch(&Project::open(&root).unwrap().spec.landmark_names));
    let recovered = load_recovery(&root).unwrap().expect("a recovery copy");
    assert!(has_perch(&recovered.doc.project.spec.landmark_names));

    let mut h = open(&root, [1000.0, 700.0]);
    assert!(h.state().recovery.is_some());
    h.step();
    press(&mut h, "Restore");
    assert!(has_perch(&h.state().document().unwrap().project.spec.landmark_names));
    assert!(h.state().is_dirty(), "restored changes are not saved yet");
    drop(h);

    // Discarding removes the copy; the saved project stays as it was.
    let mut h = open(&root, [1000.0, 700.0]);
    h.step();
    press(&mut h, "Discard");
    assert!(!has_perch(&h.state().document().unwrap().project.spec.landmark_names));
    wait_until(&mut h, "the discard", |_| !recovery_dir(&root).exists());
    assert!(!h.state().is_dirty());
}

#[test]
fn closing_with_unsaved_changes_asks_and_saves() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1000.0, 700.0]);
    press(&mut h, "Landmarks");
    type_into(&mut h, "new landmark name", "perch-close");
    press(&mut h, "Add");
    assert!(h.state().is_dirty());
    // The window's close button.
    close_window(&mut h);
    h.get_by_label("Save changes before closing?");
    press(&mut h, "Cancel");
    assert!(h.query_by_label("Save changes before closing?").is_none());
    close_window(&mut h);
    press(&mut h, "Save and close");
    wait_idle(&mut h);
    assert!(!h.state().is_dirty());
    assert!(Project::open(&root).unwrap().spec.landmark_names.iter().any(|n| n == "perch-close"));
}

// ---------------------------------------------------------------------------------------------
// Projects

#[test]
fn new_project_add_cameras_set_offsets_undo_and_save() {
    let dir = tempdir();
    let root = dir.path().join("study");
    std::fs::create_dir_all(&root).unwrap();
    let mut h = harness([1100.0, 700.0]);
    h.state_mut().create_project(root.clone(), "study");
    wait_until(&mut h, "the new project", |a| a.project().is_some());
    let clips = repo().join("projects/encl4/video");
    h.state_mut().add_camera_source(clips.join("GoPro1.mp4"));
    wait_until(&mut h, "camera 1", |a| a.project().unwrap().spec.cameras.len() == 1);
    h.state_mut().add_camera_source(clips.join("GoPro3.mp4"));
    wait_until(&mut h, "camera 2", |a| a.project().unwrap().spec.cameras.len() == 2);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    let cams = &h.state().project().unwrap().spec.cameras;
    assert_eq!((cams[0].name.as_str(), cams[1].name.as_str()), ("GoPro1", "GoPro3"));
    assert_eq!((cams[0].width, cams[0].height, cams[0].fps), (1920, 1080, 30.0));
    assert_eq!(h.state().frame_count(), 100);

    // The offset field of GoPro1: camera frame = project frame + 3, so 97 synchronized frames.
    let offset = h.get_all_by_role(egui::accesskit::Role::SpinButton).next().expect("offset field");
    offset.set_value_accesskit(3.0);
    h.step();
    h.step();
    assert_eq!(h.state().project().unwrap().spec.cameras[0].frame_offset, 3);
    wait_until(&mut h, "reopened sources", |a| a.frame_count() == 97);
    h.key_press(egui::Key::End);
    h.step();
    assert_eq!(h.state().frame(), 96);
    wait_until(&mut h, "the last frames", |a| a.frames_ready());
    press(&mut h, "Undo");
    assert_eq!(h.state().project().unwrap().spec.cameras[0].frame_offset, 0);
    wait_until(&mut h, "100 frames again", |a| a.frame_count() == 100);
    press(&mut h, "Redo");
    h.state_mut().save();
    wait_idle(&mut h);
    let saved = Project::open(&root).unwrap();
    assert_eq!(saved.spec.cameras.len(), 2);
    assert_eq!(saved.spec.cameras[0].frame_offset, 3);
    assert!(h.state().state.recent_projects.iter().any(|p| p.ends_with("study")));
}

// ---------------------------------------------------------------------------------------------
// Calibration

/// Whether a corner is safely inside a camera's view (in front, inside the image, and well
/// within the radius where the lens model is monotonic).
fn visible(cam: &Camera, p: &Point3<f64>) -> Option<[f64; 2]> {
    let pc = cam.point_in_camera(p);
    if pc.z < 0.2 || (pc.x / pc.z).hypot(pc.y / pc.z) > 1.3 {
        return None;
    }
    let q = cam.project(p)?;
    cam.contains(&q).then_some([q.x, q.y])
}

/// Cameras whose sources are folders of frames seek in their images: the Project panel says so
/// instead of "video", and neither it nor the status line asks for a seeking proxy for them.
#[test]
fn frame_folder_cameras_seek_in_their_images_and_need_no_proxy() {
    let dir = tempdir();
    rig_project(dir.path());
    let mut h = open(dir.path(), [1100.0, 700.0]);
    h.state_mut().state.mode = aviary::gui::state::Mode::Project;
    wait_until(&mut h, "frames", |a| a.frames_ready());
    h.run_steps(2);
    let s = h.state().session.as_ref().unwrap();
    assert!(s.cameras.iter().all(|c| c.info().is_some_and(|i| i.frame_folder)), "two frame folders");
    assert_eq!(h.query_all_by_label("images").count(), 2);
    assert_eq!(h.query_all_by_label("video").count(), 0);
    assert!(!h.state().status.contains("Make seeking proxies"), "{}", h.state().status);
}

/// A two-camera project of the enclosure rig: frame folders showing the true wireframe, the
/// true intrinsics with no pose, the enclosure corners and their exact projections as clicks.
fn rig_project(root: &Path) -> Vec<Camera> {
    use opencv::core::{Mat, Point, Scalar, CV_8UC3};
    let rig: Vec<Camera> = enclosure_rig(LensModel::Standard).into_iter().take(2).collect();
    let (w, l, hgt) = ENCLOSURE_DIMENSIONS_M;
    // The corners and the middles of the 12 edges.
    let mut corners = enclosure_corners(w, l, hgt);
    let n = corners.len();
    for a in 0..n {
        for b in a + 1..n {
            let (p, q) = (&corners[a], &corners[b]);
            let differ = [p.x_m != q.x_m, p.y_m != q.y_m, p.z_m != q.z_m].iter().filter(|d| **d).count();
            if differ == 1 {
                corners.push(WorldPoint {
                    name: format!("mid-{}-{}", p.name, q.name),
                    x_m: (p.x_m + q.x_m) / 2.0,
                    y_m: (p.y_m + q.y_m) / 2.0,
                    z_m: (p.z_m + q.z_m) / 2.0,
                });
            }
        }
    }
    let mut spec = ProjectSpec::new("rig");
    let mut clicks = ImagePoints::default();
    let mut calibration = CalibrationSet::default();
    for cam in &rig {
        let mut image =
            Mat::new_rows_cols_with_default(1080, 1920, CV_8UC3, Scalar::new(60.0, 60.0, 60.0, 0.0)).unwrap();
        for line in aviary::gui::views::calibration::wireframe_px(cam, &corners) {
            for pair in line.windows(2) {
                let a = Point::new(pair[0][0].round() as i32, pair[0][1].round() as i32);
                let b = Point::new(pair[1][0].round() as i32, pair[1][1].round() as i32);
                opencv::imgproc::line(
                    &mut image,
                    a,
                    b,
                    Scalar::new(40.0, 40.0, 200.0, 0.0),
                    14,
                    opencv::imgproc::LINE_8,
                    0,
                )
                .unwrap();
            }
        }
        let folder = root.join("frames").join(&cam.name);
        std::fs::create_dir_all(&folder).unwrap();
        for i in 0..2 {
            let path = folder.join(format!("frame_{i:06}.png"));
            opencv::imgcodecs::imwrite(path.to_str().unwrap(), &image, &opencv::core::Vector::new()).unwrap();
        }
        spec.cameras.push(CameraSpec {
            name: cam.name.clone(),
            source: format!("frames/{}", cam.name),
            frame_offset: 0,
            fps: 30.0,
            width: 1920,
            height: 1080,
            in_runs: true,
        });
        for c in &corners {
            if let Some([x_px, y_px]) = visible(cam, &c.position()) {
                clicks.set(&cam.name, &c.name, ImagePoint::Placed { x_px, y_px });
            }
        }
        assert!(clicks.placed(&cam.name).len() >= 8, "{} sees {:?}", cam.name, clicks.placed(&cam.name));
        let mut intrinsics = cam.clone();
        intrinsics.rvec = Vector3::zeros();
        intrinsics.tvec = Vector3::zeros();
        calibration.upsert(intrinsics);
    }
    let project = Project { root: root.to_path_buf(), spec };
    project.save().unwrap();
    let layout = project.layout();
    clicks.save(&layout.calibration_clicks).unwrap();
    save_world_points(&layout.calibration_points, &corners).unwrap();
    calibration.save(&layout.calibration).unwrap();
    rig
}

fn solution_rms(app: &AviaryApp, camera: &str) -> f64 {
    let status = &app.session.as_ref().unwrap().solves[camera];
    match status.result.as_ref().expect("solved") {
        Ok(sol) => sol.rms_px,
        Err(e) => panic!("solve of {camera} failed: {e}"),
    }
}

fn assert_pose(app: &AviaryApp, truth: &Camera, tolerance: f64) {
    let cam = app.document().unwrap().calibration.camera(&truth.name).unwrap();
    for k in 0..3 {
        assert_abs_diff_eq!(cam.rvec[k], truth.rvec[k], epsilon = tolerance);
        assert_abs_diff_eq!(cam.tvec[k], truth.tvec[k], epsilon = tolerance);
    }
}

#[test]
fn calibration_solve_drag_live_update_undo_and_refine() {
    let dir = tempdir();
    let truth = rig_project(dir.path());
    let mut h = open(dir.path(), [1200.0, 1000.0]);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    press(&mut h, "Calibration");
    press(&mut h, "Solve all");
    wait_idle(&mut h);
    for cam in &truth {
        assert!(solution_rms(h.state(), &cam.name) < 1e-6, "{}", solution_rms(h.state(), &cam.name));
        assert_pose(h.state(), cam, 1e-6);
    }
    assert!(h.state().is_dirty(), "a solved pose is an unsaved change");

    // Drag one click of cam1 by 30 points: the pose is re-solved live and the residuals grow.
    h.state_mut().focus(Some(0));
    h.step();
    h.step();
    let (name, (x, y)) = {
        let doc = h.state().document().unwrap();
        let (n, x, y) = doc.calibration_clicks.placed("cam1").into_iter().next().unwrap();
        (n, (x, y))
    };
    let from = h.state().ui_pos_of(0, x, y).unwrap();
    let scale = (h.state().ui_pos_of(0, x + 1.0, y).unwrap().x - from.x) as f64;
    drag(&mut h, from, from + Vec2::new(30.0, 0.0));
    wait_idle(&mut h);
    let (x2, y2) = placed(point(h.state(), PointSet::CalibrationClicks, "cam1", &name));
    assert_abs_diff_eq!(x2, x + 30.0 / scale, epsilon = 0.05);
    assert_abs_diff_eq!(y2, y, epsilon = 0.05);
    let moved_rms = solution_rms(h.state(), "cam1");
    assert!(moved_rms > 1.0, "RMS after moving a click by {:.1} px: {moved_rms}", 30.0 / scale);
    let cam1 = h.state().document().unwrap().calibration.camera("cam1").unwrap().clone();
    assert!((cam1.tvec - truth[0].tvec).norm() > 1e-4, "the pose followed the moved click");
    // The other view is untouched.
    assert!(solution_rms(h.state(), "cam2") < 1e-6);

    // Undo restores the click; the live solve restores the pose.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    wait_idle(&mut h);
    assert_eq!(placed(point(h.state(), PointSet::CalibrationClicks, "cam1", &name)), (x, y));
    assert!(solution_rms(h.state(), "cam1") < 1e-6);
    assert_pose(h.state(), &truth[0], 1e-6);

    // Multi-view refinement keeps the exact poses (their clicks are exact).
    press(&mut h, "Refine all cameras");
    h.run_steps(4);
    press(&mut h, "Refine");
    wait_idle(&mut h);
    for cam in &truth {
        assert_pose(h.state(), cam, 1e-5);
    }
    // Saving writes the solved calibration.
    h.state_mut().save();
    wait_idle(&mut h);
    let saved = CalibrationSet::load(&dir.path().join("calibration.json")).unwrap();
    for cam in &truth {
        let c = saved.camera(&cam.name).unwrap();
        assert!((c.tvec - cam.tvec).norm() < 1e-5 && (c.rvec - cam.rvec).norm() < 1e-5);
    }
}

#[test]
fn calibration_points_table_edits_rename_clicks_and_the_preset_restores() {
    let dir = tempdir();
    rig_project(dir.path());
    let mut h = open(dir.path(), [1200.0, 800.0]);
    press(&mut h, "Calibration");
    let before = h.state().document().unwrap().clone();
    let (first, _, _) = before.calibration_clicks.placed("cam1").into_iter().next().unwrap();
    // Editing a coordinate, then renaming a point: its clicks follow the new name.
    let mut points = before.world_points.clone();
    points[0].z_m += 0.5;
    let i = points.iter().position(|p| p.name == first).unwrap();
    points[i].name = "renamed".into();
    let edit = before.set_world_points(points.clone()).unwrap();
    let mut doc = before.clone();
    let mut history = History::new();
    assert!(history.apply(&mut doc, edit));
    assert_eq!(doc.world_points, points);
    assert!(doc.calibration_clicks.get("cam1", "renamed").is_some());
    assert!(doc.calibration_clicks.get("cam1", &first).is_none());
    history.undo(&mut doc);
    assert_eq!(doc, before);
    // Through the panel: delete a row, then replace the table with the preset corners; undo
    // restores the table and the clicks.
    h.get_all_by_label("del").next().unwrap().click();
    h.run_steps(2);
    assert_eq!(h.state().document().unwrap().world_points.len(), before.world_points.len() - 1);
    press(&mut h, "Use enclosure corners");
    let (w, l, hgt) = ENCLOSURE_DIMENSIONS_M;
    assert_eq!(h.state().document().unwrap().world_points, enclosure_corners(w, l, hgt));
    // The clicks of the edge middles went with them.
    assert!(h
        .state()
        .document()
        .unwrap()
        .calibration_clicks
        .placed("cam1")
        .iter()
        .all(|(n, _, _)| !n.starts_with("mid-")));
    press(&mut h, "Undo");
    press(&mut h, "Undo");
    assert_eq!(h.state().document().unwrap(), &before);
}

/// A project with one 640×480 camera whose frames are OpenCV's 13 chessboard samples.
fn chessboard_project(root: &Path) -> PathBuf {
    let images = calib_ref().join("images");
    let frames = root.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&images)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    files.sort();
    for (i, f) in files.iter().enumerate() {
        std::fs::copy(f, frames.join(format!("frame_{i:06}.jpg"))).unwrap();
    }
    let mut spec = ProjectSpec::new("board");
    spec.cameras.push(CameraSpec {
        name: "left".into(),
        source: "frames".into(),
        frame_offset: 0,
        fps: 30.0,
        width: 640,
        height: 480,
        in_runs: true,
    });
    Project { root: root.to_path_buf(), spec }.save().unwrap();
    images
}

fn intrinsics_done(app: &AviaryApp) -> Option<&aviary::gui::worker::IntrinsicsOutcome> {
    match &app.session.as_ref()?.intrinsics {
        IntrinsicsStatus::Done(o) => Some(o),
        IntrinsicsStatus::Failed(e) => panic!("chessboard calibration failed: {e}"),
        _ => None,
    }
}

#[test]
fn chessboard_intrinsics_from_an_image_folder_and_a_video_segment_match_opencv() {
    let dir = tempdir();
    let images = chessboard_project(dir.path());
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(calib_ref().join("expected/opencv_left_calibration.json")).unwrap(),
    )
    .unwrap();
    let k_ref = &expected["left_calibrateCamera_flags0"]["K"];
    let mut h = open(dir.path(), [1200.0, 900.0]);
    press(&mut h, "Calibration");
    press(&mut h, "Chessboard intrinsics");
    h.state_mut().set_chessboard_folder(images.clone());
    press(&mut h, "Detect board and calibrate");
    wait_until(&mut h, "the chessboard calibration", |a| intrinsics_done(a).is_some());
    let folder = intrinsics_done(h.state()).unwrap().result.clone();
    assert_eq!(folder.views_used.len(), 13);
    assert!((folder.rms_px - 0.4087).abs() < 0.01, "RMS {}", folder.rms_px);
    for (r, c) in [(0, 0), (1, 1), (0, 2), (1, 2)] {
        let want = k_ref[r][c].as_f64().unwrap();
        assert!((folder.k[r][c] - want).abs() < 0.5, "K[{r}][{c}] = {} vs {want}", folder.k[r][c]);
    }
    // A view of the list shows that image with its 54 detected corners.
    h.step();
    h.get_by_label_contains("left01.jpg").click();
    wait_until(&mut h, "the preview", |a| a.board_preview().is_some_and(|(_, _, size)| size.is_some()));
    let (path, corners, size) = h.state().board_preview().unwrap();
    assert_eq!((path, corners, size), (images.join("left01.jpg"), 54, Some([640, 480])));
    press(&mut h, "Use for left");
    let cam = h.state().document().unwrap().calibration.camera("left").unwrap().clone();
    assert_eq!(cam.k[(0, 0)], folder.k[0][0]);
    assert_eq!(cam.dist, folder.dist);

    // The same images as a video segment of the camera: the same calibration, and the corners
    // of the frame shown are drawn on the view.
    press(&mut h, "Video segment");
    press(&mut h, "Detect board and calibrate");
    wait_until(&mut h, "the video calibration", |a| {
        intrinsics_done(a).is_some_and(|o| matches!(o.source, ChessboardSource::Video { .. }))
    });
    let video = intrinsics_done(h.state()).unwrap().result.clone();
    assert_eq!(video.views_used.len(), 13);
    assert_abs_diff_eq!(video.rms_px, folder.rms_px, epsilon = 1e-9);
    h.step();
    h.get_by_label_contains("frame 4 ").click();
    h.run_steps(2);
    assert_eq!(h.state().frame(), 4);
    let s = h.state().session.as_ref().unwrap();
    assert_eq!(s.focused, Some(0));
    assert_eq!(s.board_corners(0).map(|c| c.len()), Some(54));
}

#[test]
fn calibration_export_and_import_by_extension_are_undoable() {
    let dir = tempdir();
    let truth = rig_project(dir.path());
    let mut h = open(dir.path(), [1100.0, 700.0]);
    let before = h.state().document().unwrap().calibration.clone();
    // Export as Anipose TOML, then import a file with the true poses and an unknown camera.
    let exported = dir.path().join("out.toml");
    h.state_mut().export_calibration_file(exported.clone(), before.clone());
    wait_until(&mut h, "the export", |_| exported.exists());
    assert_eq!(CalibrationSet::load(&exported).unwrap().cameras.len(), 2);
    let mut incoming = CalibrationSet { cameras: truth.clone() };
    let mut stranger = truth[0].clone();
    stranger.name = "cam9".into();
    incoming.cameras.push(stranger);
    let file = dir.path().join("truth.json");
    incoming.save(&file).unwrap();
    h.state_mut().import_calibration_file(file);
    wait_until(&mut h, "the import", |a| a.document().unwrap().calibration != before);
    for cam in &truth {
        assert_eq!(h.state().document().unwrap().calibration.camera(&cam.name), Some(cam));
    }
    assert!(h.state().messages.iter().any(|m| m.contains("not in this project: cam9")), "{:?}", h.state().messages);
    h.state_mut().undo();
    assert_eq!(h.state().document().unwrap().calibration, before);
}

#[test]
fn a_synthetic_aviary_opens_and_its_exact_clicks_solve_every_camera() {
    let dir = tempdir();
    let config = aviary::synth::SynthConfig {
        seed: 3,
        birds: 4,
        duration_secs: 0.2,
        cameras: 3,
        width_px: 480,
        height_px: 270,
        ..aviary::synth::SynthConfig::default()
    };
    aviary::synth::generate(dir.path(), &config, &|_| {}).expect("generate");
    let truth = CalibrationSet::load(&dir.path().join("calibration.json")).unwrap();
    let mut h = open(dir.path(), [1200.0, 900.0]);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    assert!(h.state().messages.is_empty(), "{:?}", h.state().messages);
    assert_eq!(h.state().frame_count(), 6);
    // Forget the poses, keep the intrinsics: the clicks must bring them back.
    let before = h.state().document().unwrap().clone();
    let mut edits = Vec::new();
    for cam in &truth.cameras {
        let mut c = cam.clone();
        c.rvec = Vector3::zeros();
        c.tvec = Vector3::zeros();
        edits.push(before.set_calibration(c));
    }
    h.state_mut().session.as_mut().unwrap().apply(Edit::Batch { label: "forget poses".into(), edits }, 0.0);
    press(&mut h, "Calibration");
    press(&mut h, "Solve all");
    wait_idle(&mut h);
    for cam in &truth.cameras {
        let rms = solution_rms(h.state(), &cam.name);
        assert!(rms < 1e-3, "{}: RMS {rms}", cam.name);
        assert_pose(h.state(), cam, 1e-4);
    }
    // Every view's landmarks give a Voronoi diagram.
    let s = h.state_mut().session.as_mut().unwrap();
    for i in 0..3 {
        assert!(s.voronoi(i).is_ok_and(|v| v.cells.len() >= 3), "camera {i}");
    }
}

// ---------------------------------------------------------------------------------------------
// Parameters and detections

#[test]
fn parameter_edits_are_undoable_and_saved() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1200.0, 800.0]);
    press(&mut h, "Parameters");
    press(&mut h, "refine intrinsics");
    assert!(h.state().document().unwrap().project.spec.params.calibration.refine_intrinsics);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(!h.state().document().unwrap().project.spec.params.calibration.refine_intrinsics);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Y);
    h.step();
    h.state_mut().save();
    wait_idle(&mut h);
    assert!(Project::open(&root).unwrap().spec.params.calibration.refine_intrinsics);
}

/// Leaf values of a TOML table.
fn toml_leaves(v: &toml::Value) -> usize {
    match v {
        toml::Value::Table(t) => t.values().map(toml_leaves).sum(),
        _ => 1,
    }
}

#[test]
fn the_parameter_panel_edits_every_engine_parameter() {
    let mut config = aviary::config::EngineConfig::default();
    let mut h = Harness::builder().with_size([500.0, 4000.0]).build_ui(|ui| {
        aviary::gui::views::params::params_ui(ui, &mut config);
    });
    h.run_steps(3);
    use egui::accesskit::Role;
    let fields = h
        .query_all_by(|n| matches!(n.role(), Role::SpinButton | Role::CheckBox | Role::ComboBox | Role::TextInput))
        .count();
    drop(h);
    let leaves = toml_leaves(&toml::Value::try_from(aviary::config::EngineConfig::default()).unwrap());
    assert_eq!(
        fields, leaves,
        "one widget per field of EngineConfig (add a new field to its section in views/params.rs)"
    );
}

#[test]
fn detections_load_per_camera_and_a_bad_file_is_reported_with_its_line() {
    let (_dir, root) = encl4_copy();
    let det_dir = root.join("detections");
    std::fs::write(det_dir.join("GoPro2.csv"), "frame,xmin,ymin,xmax,ymax,confidence\n0,100,200,90,240,0.9\n").unwrap();
    let expected = DetectionTable::load(&det_dir.join("GoPro3.csv")).unwrap();
    let h = open(&root, [1000.0, 700.0]);
    let s = h.state().session.as_ref().unwrap();
    assert_eq!(s.detections["GoPro3"], expected);
    assert!(s.detections.contains_key("GoPro4"));
    assert!(!s.detections.contains_key("GoPro2"));
    assert!(
        h.state().messages.iter().any(|m| m.contains("GoPro2.csv") && m.contains("line 2")),
        "{:?}",
        h.state().messages
    );
}

// ---------------------------------------------------------------------------------------------
// Model: history, document files, frame cache

fn empty_doc(root: &Path) -> Document {
    Document {
        project: Project { root: root.to_path_buf(), spec: ProjectSpec::new("t") },
        landmarks: ImagePoints::default(),
        calibration_clicks: ImagePoints::default(),
        world_points: Vec::new(),
        calibration: CalibrationSet::default(),
        corrections: Default::default(),
        reviewed: Default::default(),
        annotations: Default::default(),
    }
}

#[test]
fn history_merges_a_drag_tracks_the_saved_state_and_renames_points() {
    let dir = tempdir();
    let mut doc = empty_doc(dir.path());
    let mut h = History::new();
    assert!(!h.is_dirty());
    let at = |x| Some(ImagePoint::Placed { x_px: x, y_px: 1.0 });
    let e = doc.set_point(PointSet::Landmarks, "c", "a", at(1.0));
    h.apply(&mut doc, e);
    h.seal();
    // A drag: many moves, one entry.
    for x in [2.0, 3.0, 4.0] {
        let e = doc.set_point(PointSet::Landmarks, "c", "a", at(x));
        h.apply(&mut doc, e);
    }
    h.seal();
    assert_eq!(h.undo_len(), 2);
    assert!(h.is_dirty());
    h.mark_saved(h.current());
    assert!(!h.is_dirty());
    h.undo(&mut doc);
    assert_eq!(doc.landmarks.get("c", "a"), at(1.0));
    assert!(h.is_dirty());
    h.redo(&mut doc);
    assert!(!h.is_dirty(), "back at the saved state");
    // A no-op is not recorded.
    let e = doc.set_point(PointSet::Landmarks, "c", "a", at(4.0));
    assert!(!h.apply(&mut doc, e));
    // Names: add, rename (moves the points), delete (removes them); each undoes as one.
    let e = doc.add_landmark_name("a").unwrap();
    h.apply(&mut doc, e);
    assert!(doc.add_landmark_name("a").is_err());
    assert!(doc.add_landmark_name("  ").is_err());
    let e = doc.rename_landmark("a", "b").unwrap();
    h.apply(&mut doc, e);
    assert_eq!(doc.landmarks.get("c", "b"), at(4.0));
    assert_eq!(doc.landmarks.get("c", "a"), None);
    let e = doc.delete_landmark("b");
    h.apply(&mut doc, e);
    assert!(doc.landmarks.by_camera.is_empty() && doc.project.spec.landmark_names.is_empty());
    h.undo(&mut doc);
    h.undo(&mut doc);
    assert_eq!(doc.landmarks.get("c", "a"), at(4.0));
    assert_eq!(doc.project.spec.landmark_names, ["a"]);
    // Inverse of a batch undoes in reverse order.
    let batch = Edit::Batch {
        label: "two".into(),
        edits: vec![
            doc.set_point(PointSet::Landmarks, "c", "a", at(9.0)),
            Edit::SetPoint {
                set: PointSet::Landmarks,
                camera: "c".into(),
                name: "a".into(),
                before: at(9.0),
                after: None,
            },
        ],
    };
    let snapshot = doc.clone();
    batch.apply(&mut doc);
    assert_eq!(doc.landmarks.get("c", "a"), None);
    batch.inverse().apply(&mut doc);
    assert_eq!(doc, snapshot);
}

#[test]
fn document_saves_atomically_and_its_recovery_round_trips() {
    let dir = tempdir();
    let mut doc = empty_doc(dir.path());
    doc.project.save().unwrap();
    // An untouched project gains no empty files.
    doc.save().unwrap();
    assert!(!dir.path().join("landmarks.csv").exists());
    doc.landmarks.set("c", "a", ImagePoint::Placed { x_px: 3.5, y_px: 4.25 });
    doc.landmarks.set("c", "b", ImagePoint::Skipped);
    doc.world_points = enclosure_corners(1.0, 2.0, 3.0);
    doc.save_recovery().unwrap();
    let r = load_recovery(dir.path()).unwrap().expect("recovery");
    assert_eq!(r.doc, doc);
    assert!(Document::load(dir.path()).unwrap().landmarks.by_camera.is_empty(), "the project itself is untouched");
    doc.save().unwrap();
    assert_eq!(Document::load(dir.path()).unwrap(), doc);
    aviary::gui::document::discard_recovery(dir.path()).unwrap();
    assert!(load_recovery(dir.path()).unwrap().is_none());
    // A half-written recovery (no metadata) is ignored.
    doc.save_recovery().unwrap();
    std::fs::remove_file(recovery_dir(dir.path()).join("autosave.json")).unwrap();
    assert!(load_recovery(dir.path()).unwrap().is_none());
    // A damaged landmarks file refuses the open, naming the file and line.
    std::fs::write(dir.path().join("landmarks.csv"), "camera,name,x_px,y_px,state\nc,a,1,2,placed\nc,a,1,2,placed\n")
        .unwrap();
    let err = format!("{:#}", Document::load(dir.path()).unwrap_err());
    assert!(err.contains("landmarks.csv") && err.contains("line 3"), "{err}");
}

#[test]
fn frame_cache_evicts_least_recently_used_within_its_budget() {
    let frame = |v: u8| Arc::new(egui::ColorImage::new([10, 10], vec![egui::Color32::from_gray(v); 100]));
    let key = |i| FrameKey { source: "s".into(), index: i };
    let mut cache = FrameCache::new(3 * 400);
    for i in 0..3 {
        cache.insert(key(i), frame(i as u8));
    }
    assert_eq!(cache.len(), 3);
    assert!(cache.get(&key(0)).is_some()); // 0 is now the most recent
    cache.insert(key(3), frame(3));
    assert_eq!(cache.len(), 3);
    assert!(!cache.contains(&key(1)), "the least recently used frame goes first");
    assert!(cache.contains(&key(0)) && cache.contains(&key(2)) && cache.contains(&key(3)));
    assert_eq!(cache.used_bytes(), 1200);
    cache.remove_source("s");
    assert!(cache.is_empty());
    assert_eq!(cache.used_bytes(), 0);
    cache.set_budget(100);
    cache.insert(key(9), frame(9));
    assert!(cache.is_empty(), "a frame larger than the budget is not kept");
}

#[test]
fn interface_preferences_and_recent_projects_persist() {
    let config = tempdir();
    let mut state = State::default();
    for p in ["/a", "/b", "/a"] {
        state.remember_project(Path::new(p));
    }
    assert_eq!(state.recent_projects, [PathBuf::from("/a"), PathBuf::from("/b")], "most recent first, no duplicates");
    {
        let mut h = Harness::builder().with_size([600.0, 400.0]).build_ui_state(
            |ui, app: &mut AviaryApp| app.show(ui),
            AviaryApp::new(egui::Context::default(), Some(config.path().to_path_buf())),
        );
        h.state_mut().state = state.clone();
        h.state_mut().state.loupe_points_per_px = 7.0;
        h.state_mut().save_state_now();
    }
    let app = AviaryApp::new(egui::Context::default(), Some(config.path().to_path_buf()));
    assert_eq!(app.state.recent_projects, state.recent_projects);
    assert_eq!(app.state.loupe_points_per_px, 7.0);
    // Fields missing from an older file take their defaults; a broken file resets with a message.
    std::fs::write(config.path().join("state.json"), r#"{"loupe": false}"#).unwrap();
    let app = AviaryApp::new(egui::Context::default(), Some(config.path().to_path_buf()));
    assert!(!app.state.loupe);
    assert_eq!(app.state.residual_scale, State::default().residual_scale);
    std::fs::write(config.path().join("state.json"), "{ not json").unwrap();
    let app = AviaryApp::new(egui::Context::default(), Some(config.path().to_path_buf()));
    assert_eq!(app.state, State::default());
    assert!(app.messages.iter().any(|m| m.contains("state.json") && m.contains("line 1")), "{:?}", app.messages);
}

// ---------------------------------------------------------------------------------------------
// Snapshots (look at them: tests/snapshots/*.png)

#[test]
fn snapshot_welcome_screen() {
    let mut h = harness([760.0, 460.0]);
    h.state_mut().state.recent_projects = vec![PathBuf::from("/data/aviary/encl4"), PathBuf::from("/data/aviary/demo")];
    h.run_steps(2);
    h.snapshot("welcome");
}

#[test]
fn voronoi_overlay_toggles_per_view_and_follows_a_dragged_landmark() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1100.0, 700.0]);
    press(&mut h, "Landmarks");
    h.state_mut().focus(Some(2));
    h.run_steps(2);
    press(&mut h, "Voronoi");
    assert_eq!(h.state().state.voronoi.get("GoPro3"), Some(&true));
    assert!(h.state().state.voronoi.iter().filter(|(_, on)| **on).count() == 1, "only this view");
    let cell_of = |app: &mut AviaryApp, name: &str| -> Vec<[f64; 2]> {
        let overlay = app.session.as_mut().unwrap().voronoi(2).expect("a diagram");
        assert_eq!(overlay.cells.len(), 8, "one cell per placed landmark of GoPro3");
        overlay.cells.iter().find(|(n, _)| n == name).map(|(_, p)| p.clone()).expect("its cell")
    };
    let before = cell_of(h.state_mut(), "left-bottom2");
    assert!(convex_contains(&before, [1343.0, 453.0]));
    // Drag the landmark 100 px to the right: its cell follows within the same frame.
    let from = h.state().ui_pos_of(2, 1343.0, 453.0).unwrap();
    let scale = h.state().ui_pos_of(2, 1344.0, 453.0).unwrap().x - from.x;
    drag(&mut h, from, from + Vec2::new(100.0 * scale, 0.0));
    let (x, y) = placed(point(h.state(), PointSet::Landmarks, "GoPro3", "left-bottom2"));
    assert_abs_diff_eq!(x, 1443.0, epsilon = 0.05);
    assert_abs_diff_eq!(y, 453.0, epsilon = 0.05);
    let after = cell_of(h.state_mut(), "left-bottom2");
    assert_ne!(after, before);
    assert!(convex_contains(&after, [1443.0, 453.0]));
    // Turning it off hides it in that view.
    press(&mut h, "Voronoi");
    assert_eq!(h.state().state.voronoi.get("GoPro3"), Some(&false));
}

#[test]
fn snapshot_landmarks_voronoi_detections_and_loupe() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1000.0, 620.0]);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    press(&mut h, "Landmarks");
    h.state_mut().state.voronoi_fill = true;
    h.state_mut().focus(Some(2));
    h.run_steps(2);
    press(&mut h, "Voronoi");
    press(&mut h, "right-bottom2");
    // The loupe beside the cursor, next to the selected landmark.
    let p = h.state().ui_pos_of(2, 660.0, 480.0).unwrap();
    h.hover_at(p);
    h.run_steps(2);
    h.snapshot("landmarks_voronoi_loupe");
}

#[test]
fn snapshot_calibration_residuals_and_wireframe() {
    let dir = tempdir();
    rig_project(dir.path());
    let mut h = open(dir.path(), [1000.0, 620.0]);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    press(&mut h, "Calibration");
    h.state_mut().focus(Some(0));
    h.step();
    h.step();
    // Move one click so residual vectors show, then solve.
    let (_, x, y) = h.state().document().unwrap().calibration_clicks.placed("cam1")[0].clone();
    let from = h.state().ui_pos_of(0, x, y).unwrap();
    drag(&mut h, from, from + Vec2::new(12.0, -8.0));
    press(&mut h, "Solve all");
    wait_idle(&mut h);
    h.remove_cursor();
    h.run_steps(2);
    h.snapshot("calibration_residuals");
}

// ---------------------------------------------------------------------------------------------
// The real binary in a real window

/// Runs `aviary gui ARGS…` in a real window under xvfb-run, with its runtime and configuration
/// folders in `dir`; returns its exit status and stdout + stderr, or `None` (after saying so)
/// when xvfb-run is not installed.
fn gui_under_xvfb(test: &str, dir: &Path, args: &[&std::ffi::OsStr]) -> Option<(std::process::ExitStatus, String)> {
    let has_xvfb = std::process::Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_xvfb {
        eprintln!("SKIPPED {test}: xvfb-run is not installed (apt-get install xvfb xauth mesa-vulkan-drivers)");
        return None;
    }
    let runtime = dir.join("xdg");
    std::fs::create_dir_all(&runtime).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&runtime, std::fs::Permissions::from_mode(0o700)).unwrap();
    }
    let output = std::process::Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24"])
        .arg(env!("CARGO_BIN_EXE_aviary"))
        .arg("gui")
        .args(args)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env("AVIARY_CONFIG_DIR", dir.join("config"))
        .output()
        .expect("run xvfb-run");
    let log = format!("{}\n{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    Some((output.status, log))
}

#[test]
fn smoke_test_the_binary_in_a_real_window_under_xvfb() {
    let dir = tempdir();
    let shot = dir.path().join("shot.png");
    let project = repo().join("projects/encl4");
    let args =
        [project.as_os_str(), "--screenshot".as_ref(), shot.as_os_str(), "--exit-after-frames".as_ref(), "5".as_ref()];
    let Some((status, log)) = gui_under_xvfb("smoke_test_the_binary_in_a_real_window_under_xvfb", dir.path(), &args)
    else {
        return;
    };
    assert!(status.success(), "the app did not exit cleanly:\n{log}");
    let image = image::open(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}):\n{log}")).to_rgba8();
    let [w, h] = aviary::gui::WINDOW_SIZE;
    assert_eq!((image.width(), image.height()), (w as u32, h as u32));
    // Not blank: the video frames make it varied.
    let lum: Vec<f64> =
        image.pixels().map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let std = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    let distinct: std::collections::HashSet<[u8; 4]> = image.pixels().map(|p| p.0).collect();
    assert!(
        std > 20.0 && distinct.len() > 5000,
        "the screenshot looks blank: std {std:.1}, {} colours",
        distinct.len()
    );
}

/// `aviary gui --play`: the real window plays encl4's five clips from the first frame to the
/// last, samples its resident memory every 30 frames into the CSV, takes the screenshot asked
/// for at the last frame, and exits.
#[test]
fn the_binary_plays_a_project_through_in_a_real_window_and_samples_its_memory() {
    let dir = tempdir();
    let csv = dir.path().join("rss.csv");
    let shot = dir.path().join("last.png");
    let project = repo().join("projects/encl4");
    let args = [
        project.as_os_str(),
        "--play".as_ref(),
        "--rss-csv".as_ref(),
        csv.as_os_str(),
        "--screenshot".as_ref(),
        shot.as_os_str(),
    ];
    let test = "the_binary_plays_a_project_through_in_a_real_window_and_samples_its_memory";
    let Some((status, log)) = gui_under_xvfb(test, dir.path(), &args) else {
        return;
    };
    assert!(status.success(), "the app did not exit cleanly:\n{log}");
    // encl4's clips have 100 frames: played to frame 99, one sample every 30 frames played.
    assert!(log.contains("played frames 0..100"), "{log}");
    let text = std::fs::read_to_string(&csv).unwrap_or_else(|e| panic!("no memory CSV ({e}):\n{log}"));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("frame,rss_mib"));
    let samples: Vec<(usize, f64)> = lines
        .map(|l| {
            let (f, m) = l.split_once(',').unwrap();
            (f.parse().unwrap(), m.parse().unwrap())
        })
        .collect();
    assert_eq!(samples.len(), 4, "{text}");
    for (k, (frame, mib)) in samples.iter().enumerate() {
        assert!((30 * k..30 * k + 30).contains(frame), "sample {k} at frame {frame}: {text}");
        assert!(*mib > 10.0 && mib.is_finite(), "{text}");
    }
    let image = image::open(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}):\n{log}"));
    let [w, h] = aviary::gui::WINDOW_SIZE;
    assert_eq!((image.width(), image.height()), (w as u32, h as u32));
}

// ---------------------------------------------------------------------------------------------
// Runs, trajectories, ID-switch review

/// A small synthetic aviary of detections only (no video), with its exact calibration.
pub(crate) fn synthetic_detections_project(seed: u64, birds: usize, secs: f64) -> tempfile::TempDir {
    let dir = tempdir();
    let config = aviary::synth::SynthConfig {
        seed,
        birds,
        duration_secs: secs,
        render_video: false,
        ..aviary::synth::SynthConfig::default()
    };
    aviary::synth::generate(dir.path(), &config, &|_| {}).expect("generate");
    dir
}

#[test]
fn a_run_from_the_run_panel_loads_its_results_and_past_runs_reopen() {
    let dir = synthetic_detections_project(7, 4, 2.0);
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    assert_eq!(h.state().state.mode, Mode::Tracks);
    h.get_by_label("No runs yet.");
    // Without video the frames are those with detections (2 s at 30 fps).
    assert_eq!(h.state().frame_count(), 60);
    assert_eq!(h.state().run_form.end_frame, 60);
    h.state_mut().run_form.first_frame = 10;
    h.state_mut().run_form.end_frame = 40;
    press(&mut h, "Box centres only (fast: no SIFT, no video decoding)");
    assert!(h.state().run_form.fast);
    press(&mut h, "Start run");
    wait_until(&mut h, "the run's results", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    wait_until(&mut h, "the run list", |a| a.session.as_ref().is_some_and(|s| s.runs.len() == 1));
    let s = h.state().session.as_ref().unwrap();
    let run = s.run.as_ref().unwrap();
    assert!(matches!(&s.run_status, aviary::gui::runs::RunStatus::Finished(d) if *d == run.layout.dir));
    // What the app shows is what the engine wrote.
    let on_disk = aviary::track::read_trajectories(&run.layout.trajectories).unwrap();
    assert_eq!(run.rows.len(), on_disk.len());
    assert!(!run.rows.is_empty());
    assert!(run.rows.iter().all(|r| (10..40).contains(&r.frame)));
    assert_eq!(run.summary["frames"], serde_json::json!([10, 40]));
    let candidates = aviary::track::output::read_switch_candidates(&run.layout.id_switch_candidates).unwrap();
    assert_eq!(run.candidates.len(), candidates.len());
    // Worst first: by review event (the events by their worst candidate), then by score.
    assert!(run.candidates.windows(2).all(|w| (w[0].event, -w[0].score) <= (w[1].event, -w[1].score)), "worst first");
    assert!(run.candidates.iter().all(|c| c.event >= 1), "every candidate is in an event");
    assert!(run.events.windows(2).all(|w| w[0].score >= w[1].score), "events worst first");
    assert_eq!(run.events.iter().map(|e| e.candidates).sum::<usize>(), run.candidates.len());
    assert_eq!(run.summary["tracking"]["id_switch_events"].as_u64(), Some(run.events.len() as u64));
    assert!(run.layout.dir.starts_with(dir.path().join("runs")));
    let run_dir = run.layout.dir.clone();
    assert!(s.runs[0].complete && s.runs[0].frames == Some([10, 40]));
    // Forget it, then open it again from the list of past runs.
    h.state_mut().session.as_mut().unwrap().run = None;
    let label = s_run_label(&h);
    press(&mut h, &label);
    wait_until(&mut h, "the reopened run", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    assert_eq!(h.state().session.as_ref().unwrap().run.as_ref().unwrap().layout.dir, run_dir);
}

/// A local batch from the Run panel: the project in overlapping chunks, stitched; the stitched
/// run opens in the app and its ID-switch review works on it (a swap lands in its corrections).
#[test]
fn a_local_batch_from_the_run_panel_opens_its_stitched_run_for_review() {
    let dir = synthetic_detections_project(7, 4, 3.0);
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    press(&mut h, "Box centres only (fast: no SIFT, no video decoding)");
    press(&mut h, "As a batch of chunks (whole project, stitched)");
    assert!(h.state().run_form.batch);
    h.state_mut().run_form.chunk_secs = 1.0;
    h.state_mut().run_form.overlap_secs = 0.5;
    press(&mut h, "Start run");
    wait_until(&mut h, "the stitched run", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    let s = h.state().session.as_ref().unwrap();
    let run = s.run.as_ref().unwrap();
    assert!(matches!(&s.run_status, aviary::gui::runs::RunStatus::Finished(d) if *d == run.layout.dir));
    let batch_dir = run.layout.dir.parent().unwrap().to_path_buf();
    assert!(run.layout.dir.ends_with("stitched") && batch_dir.starts_with(dir.path().join("runs")));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(batch_dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["chunks"].as_array().unwrap().len(), 3);
    // The stitched run is listed among the project's runs (to reopen it later).
    let stitched = run.layout.dir.clone();
    wait_until(&mut h, "the run list", |a| {
        a.session.as_ref().is_some_and(|s| s.runs.iter().any(|r| r.dir == stitched && r.complete))
    });
    let s = h.state().session.as_ref().unwrap();
    let run = s.run.as_ref().unwrap();
    // What the app shows is what the stitch wrote, over every frame of the project.
    let on_disk = aviary::track::read_trajectories(&run.layout.trajectories).unwrap();
    assert_eq!(run.rows.len(), on_disk.len());
    assert!(run.rows.iter().any(|r| r.frame < 15) && run.rows.iter().any(|r| r.frame >= 75));
    // Review: select two tracks at a frame, swap them; the correction is kept for this run.
    let mut ids: Vec<u64> = run.tracks.iter().map(|t| t.track_id).collect();
    ids.truncate(2);
    assert_eq!(ids.len(), 2, "the stitched run has at least two tracks");
    let dir_of_run = run.layout.dir.clone();
    h.state_mut().session.as_mut().unwrap().set_frame(45);
    for (k, id) in ids.iter().enumerate() {
        h.state_mut().select_track(Some(*id), k > 0);
    }
    h.state_mut().review_action(aviary::gui::views::review::ReviewAction::Swap);
    let corrections = h.state().session.as_ref().unwrap().doc.corrections.get(&dir_of_run).cloned().unwrap_or_default();
    assert_eq!(
        corrections,
        vec![aviary::track::corrections::Correction::Swap { frame: 45, track_a: ids[0], track_b: ids[1] }]
    );
}

/// The label of the first past run's button.
fn s_run_label(h: &AppHarness) -> String {
    let run = &h.state().session.as_ref().unwrap().runs[0];
    let [a, b] = run.frames.unwrap();
    format!("{}  frames {a}..{b}  {} tracks", run.id, run.tracks.unwrap())
}

#[test]
fn a_failed_run_shows_its_error_in_the_panel() {
    let dir = synthetic_detections_project(8, 2, 0.5);
    std::fs::remove_file(dir.path().join("calibration.json")).unwrap();
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    press(&mut h, "Start run");
    wait_until(&mut h, "the run to fail", |a| {
        a.session.as_ref().is_some_and(|s| matches!(s.run_status, aviary::gui::runs::RunStatus::Failed(_)))
    });
    h.step();
    h.get_by_label_contains("The run failed: calibration: cameras without calibration: cam1, cam2");
    assert!(h.state().messages.iter().any(|m| m.contains("cameras without calibration")));
    assert!(h.state().session.as_ref().unwrap().run.is_none());
}

/// Opens the project, runs the engine's fast path over all frames from the app and waits for
/// its results, in the Runs & tracks mode.
pub(crate) fn open_and_run(dir: &Path) -> AppHarness {
    let mut h = open(dir, [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    h.state_mut().run_form.fast = true;
    h.state_mut().start_run();
    wait_until(&mut h, "the run's results", |a| a.session.as_ref().is_some_and(|s| s.run.is_some()));
    h.step();
    h.step();
    h
}

#[test]
fn the_3d_view_orbits_zooms_picks_a_track_and_reprojects_it_onto_every_camera() {
    use aviary::gui::views::tracks3d::Orbit;
    // The projection: the target is drawn at the centre, up is up, behind the eye is not drawn.
    let orbit = Orbit::fit([0.0; 3], [2.0, 4.0, 2.0]);
    let rect = egui::Rect::from_min_size(Pos2::new(100.0, 50.0), Vec2::new(400.0, 300.0));
    let c = orbit.project(&Point3::new(1.0, 2.0, 1.0), rect).unwrap();
    assert!((c - rect.center()).length() < 1e-3, "{c:?}");
    assert!(orbit.project(&Point3::new(1.0, 2.0, 1.5), rect).unwrap().y < c.y);
    let behind = orbit.eye_m() + (orbit.eye_m() - Point3::new(1.0, 2.0, 1.0));
    assert!(orbit.project(&behind, rect).is_none());

    let dir = synthetic_detections_project(11, 5, 3.0);
    let mut h = open_and_run(dir.path());
    let tracks = h.state().session.as_ref().unwrap().run.as_ref().unwrap().tracks.clone();
    let s = h.state().session.as_ref().unwrap();
    let (orbit, rect) = (s.orbit.unwrap(), s.view3d_rect.unwrap());
    let trail_frames = h.state().state.trail_frames as i64;
    // A track and frame where no other track's drawn trail comes within the pick radius.
    let alone = |track: &aviary::gui::runs::TrackSeries, frame: i64| -> Option<Pos2> {
        let r = track.at(frame)?;
        let pos = orbit.project(&Point3::new(r.x, r.y, r.z), rect).filter(|p| rect.shrink(30.0).contains(*p))?;
        let others: Vec<_> = tracks.iter().filter(|t| t.track_id != track.track_id).cloned().collect();
        let none = std::collections::BTreeSet::new();
        let scene = aviary::gui::views::tracks3d::Scene3d {
            tracks: &others,
            enclosure_m: None,
            cameras: &[],
            frame,
            trail_frames,
            selected: &none,
        };
        aviary::gui::views::tracks3d::pick_track(&orbit, rect, &scene, pos).is_none().then_some(pos)
    };
    let (track, frame, pos) = tracks
        .iter()
        .flat_map(|t| t.rows.iter().skip(10).step_by(5).map(move |r| (t, r.frame)))
        .find_map(|(t, f)| alone(t, f).map(|p| (t.clone(), f, p)))
        .expect("a track drawn apart from the others");
    h.state_mut().session.as_mut().unwrap().set_frame(frame);
    h.step();
    h.step();
    click_at(&mut h, pos);
    h.step();
    let selected: Vec<u64> = h.state().session.as_ref().unwrap().selected_tracks.iter().copied().collect();
    assert_eq!(selected, vec![track.track_id]);
    // Reprojected onto every camera as the engine's own 2D tracks say.
    let s = h.state().session.as_ref().unwrap();
    let run = s.run.as_ref().unwrap();
    for (i, name) in s.camera_names().iter().enumerate() {
        let overlays = aviary::gui::app::track_overlays(s, i, 30);
        let rows: Vec<(i64, u64, f64, f64)> = aviary::io::read_csv(&run.layout.tracks_2d(name)).unwrap();
        let expected = rows.iter().find(|r| r.0 == frame && r.1 == track.track_id);
        let shown = overlays.iter().find(|o| o.track_id == track.track_id);
        match (expected, shown) {
            (Some(e), Some(o)) => {
                let q = o.current_px.unwrap();
                assert_abs_diff_eq!(q[0], e.2, epsilon = 1e-6);
                assert_abs_diff_eq!(q[1], e.3, epsilon = 1e-6);
                assert!(o.selected && o.trail_px.len() > 1, "{name}: the selected track has a trail");
            }
            // The engine writes only points inside the image; the overlay may draw one just outside.
            (None, _) => {}
            (Some(_), None) => panic!("{name}: track {} not drawn", track.track_id),
        }
    }
    // Drag orbits, the wheel zooms, a click on nothing clears the selection.
    let before = h.state().session.as_ref().unwrap().orbit.unwrap();
    let empty = rect.left_top() + Vec2::new(20.0, 20.0);
    drag(&mut h, empty, empty + Vec2::new(50.0, 20.0));
    let after = h.state().session.as_ref().unwrap().orbit.unwrap();
    assert_abs_diff_eq!(after.yaw_rad, before.yaw_rad - 0.5, epsilon = 1e-3);
    assert_abs_diff_eq!(after.pitch_rad, before.pitch_rad + 0.2, epsilon = 1e-3);
    h.hover_at(rect.center());
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: Vec2::new(0.0, 3.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: Modifiers::NONE,
    });
    for _ in 0..20 {
        h.step();
    }
    assert!(h.state().session.as_ref().unwrap().orbit.unwrap().distance_m < after.distance_m * 0.9);
    click_at(&mut h, empty);
    h.step();
    assert!(h.state().session.as_ref().unwrap().selected_tracks.is_empty());
}

/// The window's close button, and two frames for the app to answer it.
pub(crate) fn close_window(h: &mut AppHarness) {
    h.input_mut().viewports.entry(egui::ViewportId::ROOT).or_default().events.push(egui::ViewportEvent::Close);
    h.step();
    h.step();
}

pub(crate) fn press_key(h: &mut AppHarness, key: egui::Key) {
    h.key_press(key);
    h.step();
    h.step();
}

pub(crate) fn run_state(h: &AppHarness) -> &aviary::gui::runs::LoadedRun {
    h.state().session.as_ref().unwrap().run.as_ref().unwrap()
}

pub(crate) fn corrections_of(h: &AppHarness) -> Vec<aviary::track::corrections::Correction> {
    let s = h.state().session.as_ref().unwrap();
    s.doc.corrections.get(&s.run.as_ref().unwrap().layout.dir).cloned().unwrap_or_default()
}

#[test]
fn id_switch_review_jumps_to_candidates_swaps_splits_deletes_undoes_saves_and_exports() {
    use aviary::gui::runs::group_tracks;
    use aviary::gui::views::review::{event_label, lane_pos};
    use aviary::track::corrections::{apply_corrections, load_corrections, Correction};
    let dir = synthetic_detections_project(5, 10, 4.0);
    let mut h = open_and_run(dir.path());
    let run = run_state(&h).clone();
    assert!(run.events.iter().any(|e| e.track_b.is_some()), "the scene has two-track events");
    // The worst two-track event: selecting it jumps to its worst candidate's frame and selects
    // both tracks.
    let (i, c) = run.events.iter().enumerate().find(|(_, e)| e.track_b.is_some()).unwrap();
    let c = c.clone();
    let head = run.candidates.iter().find(|k| k.frame == c.frame && k.track_a == c.track_a && k.track_b == c.track_b);
    assert!(head.is_some_and(|k| k.score == c.score), "the event is listed at its worst candidate");
    press(&mut h, &event_label(&c));
    let s = h.state().session.as_ref().unwrap();
    assert_eq!(s.frame as i64, c.frame);
    assert_eq!(s.review_candidate, Some(i));
    assert_eq!(s.selected_tracks.iter().copied().collect::<Vec<_>>(), {
        let mut v = vec![c.track_a, c.track_b.unwrap()];
        v.sort();
        v
    });
    // S swaps their identities from this frame on; the shown tracks follow.
    press_key(&mut h, egui::Key::S);
    let swap = Correction::Swap {
        frame: c.frame,
        track_a: c.track_a.min(c.track_b.unwrap()),
        track_b: c.track_a.max(c.track_b.unwrap()),
    };
    assert_eq!(corrections_of(&h), vec![swap.clone()]);
    assert_eq!(run_state(&h).tracks, group_tracks(&apply_corrections(&run.rows, std::slice::from_ref(&swap))));
    assert!(h.state().is_dirty());
    // Undo and redo through the history.
    h.state_mut().undo();
    h.step();
    assert!(corrections_of(&h).is_empty());
    assert_eq!(run_state(&h).tracks, run.tracks);
    h.state_mut().redo();
    h.step();
    assert_eq!(corrections_of(&h), vec![swap.clone()]);
    // Click the first track's lane a few frames later: it alone is selected, the frame follows.
    press(&mut h, "Track lanes");
    let lanes = h.state().session.as_ref().unwrap().lanes_rect.expect("lanes drawn");
    let count = h.state().frame_count() as i64;
    let lane_track = run_state(&h).tracks[0].clone();
    let at = lane_track.rows[lane_track.rows.len() / 2].frame;
    click_at(&mut h, lane_pos(lanes, 0, at, count));
    h.step();
    let s = h.state().session.as_ref().unwrap();
    assert_eq!(s.selected_tracks.iter().copied().collect::<Vec<_>>(), vec![lane_track.track_id]);
    assert!((s.frame as i64 - at).abs() <= 1, "frame {} for {at}", s.frame);
    let split_frame = s.frame as i64;
    // K splits it here into a new track; B..D deletes a segment of the new track.
    press_key(&mut h, egui::Key::K);
    let new_track = run.rows.iter().map(|r| r.track_id).max().unwrap() + 1;
    let split = Correction::Split { track: lane_track.track_id, frame: split_frame, new_track };
    assert_eq!(corrections_of(&h), vec![swap.clone(), split.clone()]);
    assert_eq!(run_state(&h).track(new_track).unwrap().first_frame(), split_frame);
    h.state_mut().select_track(Some(new_track), false);
    press_key(&mut h, egui::Key::B);
    h.state_mut().session.as_mut().unwrap().set_frame(split_frame + 3);
    h.step();
    press_key(&mut h, egui::Key::D);
    let delete = Correction::DeleteSegment { track: new_track, first_frame: split_frame, last_frame: split_frame + 3 };
    let all = vec![swap.clone(), split.clone(), delete.clone()];
    assert_eq!(corrections_of(&h), all);
    let expected = group_tracks(&apply_corrections(&run.rows, &all));
    assert_eq!(run_state(&h).tracks, expected);
    assert!(run_state(&h).track(new_track).is_none_or(|t| t.first_frame() > split_frame + 3));
    // Saving writes them with the run; exporting writes the corrected trajectories.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::S);
    h.step();
    wait_idle(&mut h);
    assert!(!h.state().is_dirty());
    let layout = run.layout.clone();
    let saved = load_corrections(&aviary::track::corrections::corrections_path(&layout)).unwrap();
    assert_eq!(saved, all);
    press(&mut h, "Export corrected trajectories");
    let exported = aviary::track::corrections::corrected_trajectories_path(&layout);
    wait_until(&mut h, "the export", |_| exported.exists());
    let rows: Vec<aviary::track::output::TrajectoryRow> = aviary::io::read_csv(&exported).unwrap();
    assert_eq!(rows, apply_corrections(&run.rows, &all));
    // The engine's own file is untouched.
    assert_eq!(aviary::io::read_csv::<aviary::track::output::TrajectoryRow>(&layout.trajectories).unwrap(), run.rows);
    // Reopening the run brings its corrections back.
    h.state_mut().open_run(layout.dir.clone());
    wait_idle(&mut h);
    assert_eq!(corrections_of(&h), all);
    assert_eq!(run_state(&h).tracks, expected);
    // N / P walk the review events; H shows the shortcuts.
    press_key(&mut h, egui::Key::N);
    assert_eq!(h.state().session.as_ref().unwrap().review_candidate, Some(0));
    press_key(&mut h, egui::Key::P);
    assert_eq!(h.state().session.as_ref().unwrap().review_candidate, Some(run.events.len() - 1));
    press_key(&mut h, egui::Key::H);
    assert!(h.state().show_help);
    h.get_by_label("Keyboard shortcuts: ID-switch review");
    // It says what every kind of candidate means.
    for kind in aviary::track::SwitchKind::ALL {
        h.get_by_label(kind.name());
        h.get_by_label(kind.description());
    }
}

/// R marks the current review event reviewed (the list says so); N and P then skip
/// it; the mark is undoable, saved with Ctrl+S as `RUN/reviewed.json` and back when the run is
/// opened again; once every event is reviewed N walks all of them.
#[test]
fn reviewed_events_are_skipped_undoable_saved_and_restored() {
    use aviary::gui::views::review::event_label;
    use aviary::track::corrections::{load_reviewed, reviewed_path};
    let dir = synthetic_detections_project(5, 10, 4.0);
    let mut h = open_and_run(dir.path());
    let run = run_state(&h).clone();
    let n = run.events.len();
    assert!(n >= 3, "the scene has review events: {n}");
    let current = |h: &AppHarness| h.state().session.as_ref().unwrap().review_candidate;
    let reviewed = |h: &AppHarness| {
        let s = h.state().session.as_ref().unwrap();
        s.doc.reviewed.get(&run.layout.dir).cloned().unwrap_or_default()
    };
    // R with no event picked says what to do and marks nothing.
    press_key(&mut h, egui::Key::R);
    assert!(reviewed(&h).is_empty());
    press_key(&mut h, egui::Key::N);
    assert_eq!(current(&h), Some(0));
    press_key(&mut h, egui::Key::R);
    assert_eq!(reviewed(&h).into_iter().collect::<Vec<_>>(), [run.events[0].key()]);
    assert!(h.state().is_dirty());
    h.get_by_label(&format!("[reviewed] {}", event_label(&run.events[0])));
    h.get_by_label_contains("; 1 reviewed.");
    // N goes on to event 1; P from there skips the reviewed event 0 and wraps to the last.
    press_key(&mut h, egui::Key::N);
    assert_eq!(current(&h), Some(1));
    press_key(&mut h, egui::Key::P);
    assert_eq!(current(&h), Some(n - 1));
    // The button does what R does: mark the last one too, then take it back.
    press(&mut h, "Mark reviewed");
    assert_eq!(reviewed(&h).len(), 2);
    press(&mut h, "Mark not reviewed");
    assert_eq!(reviewed(&h).len(), 1);
    // Undo and redo.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(reviewed(&h).len(), 2);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(reviewed(&h).is_empty());
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    assert_eq!(reviewed(&h).into_iter().collect::<Vec<_>>(), [run.events[0].key()]);
    // Saved with the run, and back when it is opened again.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::S);
    h.step();
    wait_idle(&mut h);
    assert!(!h.state().is_dirty());
    let path = reviewed_path(&run.layout);
    assert_eq!(load_reviewed(&path).unwrap().into_iter().collect::<Vec<_>>(), [run.events[0].key()]);
    h.state_mut().session.as_mut().unwrap().doc.reviewed.clear();
    h.state_mut().open_run(run.layout.dir.clone());
    wait_idle(&mut h);
    assert_eq!(reviewed(&h).into_iter().collect::<Vec<_>>(), [run.events[0].key()]);
    // Every event reviewed: N walks them all again.
    for i in 0..n {
        h.state_mut().review_action(aviary::gui::views::review::ReviewAction::Jump(i));
        if !reviewed(&h).contains(&run.events[i].key()) {
            press_key(&mut h, egui::Key::R);
        }
    }
    assert_eq!(reviewed(&h).len(), n);
    h.state_mut().review_action(aviary::gui::views::review::ReviewAction::Jump(0));
    press_key(&mut h, egui::Key::N);
    assert_eq!(current(&h), Some(1));
    assert!(h.state().status.starts_with(&format!("all {n} review events are reviewed")), "{}", h.state().status);
    // A damaged file is refused with its name when the run is opened.
    std::fs::write(&path, "{ not json").unwrap();
    let Err(err) = aviary::gui::runs::load_run(&run.layout.dir) else { panic!("a damaged reviewed.json was read") };
    let err = err.to_string();
    assert!(err.contains("reviewed.json"), "{err}");
}

#[test]
fn the_review_list_shows_one_kind_of_event_and_hides_reviewed_ones() {
    use aviary::gui::views::review::event_label;
    use aviary::track::SwitchKind;
    let dir = synthetic_detections_project(5, 10, 4.0);
    let mut h = open_and_run(dir.path());
    let run = run_state(&h).clone();
    let n = run.events.len();
    let current = |h: &AppHarness| h.state().session.as_ref().unwrap().review_candidate;
    // The kind held by the most events but not by all, so that choosing it leaves others out.
    let of = |k: SwitchKind| (0..n).filter(|&i| run.events[i].kinds.contains(&k)).collect::<Vec<_>>();
    let kind =
        SwitchKind::ALL.iter().copied().filter(|&k| !of(k).is_empty() && of(k).len() < n).max_by_key(|&k| of(k).len());
    let kind = kind.unwrap_or_else(|| panic!("no kind held by some of the {n} events but not all"));
    let chosen = of(kind);
    let m = chosen.len();
    // Every event is listed at first.
    for e in &run.events {
        assert!(h.query_by_label(&event_label(e)).is_some(), "listed: {}", event_label(e));
    }
    // Choose the kind in the list's menu: only its events are listed.
    h.get_by_value(&format!("every kind ({n})")).click();
    h.run();
    h.get_by_label(&format!("{} ({m})", kind.name())).click();
    h.run();
    assert_eq!(h.state().session.as_ref().unwrap().review_filter.kind, Some(kind));
    h.get_by_label_contains(&format!("; 0 reviewed, {m} shown."));
    for (i, e) in run.events.iter().enumerate() {
        assert_eq!(h.query_by_label(&event_label(e)).is_some(), chosen.contains(&i), "{}", event_label(e));
    }
    // N and P step through that kind's events only, wrapping.
    press_key(&mut h, egui::Key::N);
    assert_eq!(current(&h), Some(chosen[0]));
    press_key(&mut h, egui::Key::N);
    assert_eq!(current(&h), Some(chosen[1 % m]));
    press_key(&mut h, egui::Key::P);
    press_key(&mut h, egui::Key::P);
    assert_eq!(current(&h), Some(chosen[m - 1]));
    // Hide reviewed: the event marked reviewed leaves the list; once all of the kind are, the list
    // says so.
    press_key(&mut h, egui::Key::R);
    let done = &run.events[*chosen.last().unwrap()];
    h.get_by_label(&format!("[reviewed] {}", event_label(done)));
    h.get_by_label("hide reviewed").click();
    h.run();
    assert!(h.query_by_label_contains(&event_label(done)).is_none(), "a reviewed event is hidden");
    assert!(h.query_by_label(&event_label(&run.events[chosen[0]])).is_some());
    for &i in &chosen {
        if i != *chosen.last().unwrap() {
            h.state_mut().review_action(aviary::gui::views::review::ReviewAction::Jump(i));
            press_key(&mut h, egui::Key::R);
        }
    }
    h.get_by_label_contains("no event left to show");
    // All of that kind reviewed: N says so and still walks them.
    press_key(&mut h, egui::Key::N);
    assert!(chosen.contains(&current(&h).unwrap()));
    assert!(
        h.state().status.starts_with(&format!(
            "all {} review events with a {} candidate are reviewed",
            chosen.len(),
            kind.name()
        )),
        "{}",
        h.state().status
    );
    // Back to every kind: the other events are listed again, the reviewed ones still hidden.
    h.get_by_value(&format!("{} ({m})", kind.name())).click();
    h.run();
    h.get_by_label(&format!("every kind ({n})")).click();
    h.run();
    let filter = h.state().session.as_ref().unwrap().review_filter;
    assert_eq!((filter.kind, filter.hide_reviewed), (None, true));
    for (i, e) in run.events.iter().enumerate() {
        assert_eq!(h.query_by_label_contains(&event_label(e)).is_some(), !chosen.contains(&i), "{}", event_label(e));
    }
}

#[test]
fn snapshot_tracks_3d_view_lanes_and_review() {
    let dir = tempdir();
    let config = aviary::synth::SynthConfig {
        seed: 9,
        birds: 6,
        duration_secs: 1.0,
        cameras: 4,
        width_px: 480,
        height_px: 270,
        ..aviary::synth::SynthConfig::default()
    };
    aviary::synth::generate(dir.path(), &config, &|_| {}).expect("generate");
    // A run folder with a fixed name (the app names its runs by the clock).
    let mut project = Project::open(dir.path()).unwrap();
    project.spec.params.matching.box_centre_association = true;
    let run_dir = dir.path().join("runs/run-snapshot");
    let never = std::sync::atomic::AtomicBool::new(false);
    aviary::pipeline::run::run_engine(&project, None, Some(run_dir.clone()), &mut |_| {}, &never).unwrap();
    let mut h = open(dir.path(), [1400.0, 900.0]);
    press(&mut h, "Runs & tracks");
    h.state_mut().open_run(run_dir);
    wait_until(&mut h, "the run", |a| a.session.as_ref().is_some_and(|s| s.run.is_some() && s.runs.len() == 1));
    let track = run_state(&h).tracks.iter().max_by_key(|t| t.rows.len()).unwrap().track_id;
    h.state_mut().select_track(Some(track), false);
    h.state_mut().session.as_mut().unwrap().set_frame(20);
    wait_until(&mut h, "frames", |a| a.frames_ready());
    // Nothing that names the temporary folder.
    h.state_mut().session.as_mut().unwrap().doc.project.spec.name = "synthetic aviary".into();
    h.state_mut().status = "opened run run-snapshot".into();
    h.remove_cursor();
    h.run_steps(3);
    // Some pixels in the camera views were seen to differ between runs (24 of 1.26 M alone, 633
    // and once 4 136 with the whole suite loading both cores, all inside one camera image and
    // faint: 17 differed by more than 30 of 765 summed RGB levels); a change of the layout, the 3D
    // view or the lanes moves tens of thousands of strong pixels. So faint differences (below
    // threshold 5, where that run had 850 failing pixels) do not count.
    h.snapshot_options(
        "tracks_3d_lanes_review",
        &egui_kittest::SnapshotOptions::new().threshold(5.0).max_failed_pixels(3000),
    );
}

#[test]
fn the_run_report_shows_the_summary_metrics_and_a_reprojection_histogram() {
    use aviary::gui::views::report::{number, reprojection_histogram, HISTOGRAM_BIN_PX};
    let dir = synthetic_detections_project(12, 5, 2.0);
    let mut h = open_and_run(dir.path());
    press(&mut h, "Report");
    let run = run_state(&h).clone();
    let idf1 = number(&run.summary, "evaluation/identity/idf1").expect("the synthetic project has ground truth");
    let mota = number(&run.summary, "evaluation/motmetrics/mota").unwrap();
    h.get_by_label("IDF1");
    h.get_by_label("MOTA");
    assert!(h.query_all_by_label(&format!("{idf1:.3}")).count() >= 1, "IDF1 {idf1:.3} shown");
    assert!(h.query_all_by_label(&format!("{mota:.3}")).count() >= 1, "MOTA {mota:.3} shown");
    let tracks = number(&run.summary, "tracking/tracks").unwrap();
    assert_eq!(tracks as usize, run.tracks.len());
    // A box-centre run has no SIFT matches: the report says so instead of a table of zeros.
    assert_eq!(number(&run.summary, "matching/all_pairs/counts/initial"), Some(0.0));
    h.get_by_label_contains("no SIFT matches in this run (box centres only)");
    assert_eq!(h.query_all_by_label("all pairs").count(), 0);
    // The histogram counts every point with a reprojection error, each in its bin.
    let bins = reprojection_histogram(&run.rows, HISTOGRAM_BIN_PX);
    let with_error: Vec<f64> = run.rows.iter().filter_map(|r| r.reproj_px).collect();
    assert!(!with_error.is_empty());
    assert_eq!(bins.iter().map(|b| b.1).sum::<usize>(), with_error.len());
    let first = with_error[0];
    let bin = bins.iter().find(|(x, _)| first >= *x && first < x + HISTOGRAM_BIN_PX).expect("its bin");
    assert!(bin.1 >= 1);
}

/// encl4 without a chessboard: the Focal button estimates a view's focal length with its pose
/// from its six clicked floor points (as `aviary calibrate extrinsics --estimate-focal`); the
/// Run panel's camera boxes leave the uncalibrated cameras out of runs (an undoable project
/// edit), and a run that cannot start says why in the panel.
#[test]
fn encl4_focal_from_clicks_and_cameras_left_out_of_runs() {
    let (_dir, root) = encl4_copy();
    std::fs::remove_file(root.join("calibration.json")).unwrap();
    let mut h = open(&root, [1400.0, 1000.0]);
    wait_until(&mut h, "first frames", |a| a.frames_ready());
    press(&mut h, "Calibration");
    assert!(h.state().document().unwrap().calibration.camera("GoPro3").is_none());
    // One Focal button per view, in camera order; GoPro1 (4 clicks) and GoPro2 (2) have too few.
    let buttons: Vec<bool> = h.query_all_by_label("Focal").map(|n| !n.accesskit_node().is_disabled()).collect();
    assert_eq!(buttons, [false, false, true, false, true]);
    for index in [2, 4] {
        h.query_all_by_label("Focal").nth(index).unwrap().click();
        h.step();
        h.step();
        wait_idle(&mut h);
    }
    let project = Project::open(&root).unwrap();
    for (camera, rms) in [("GoPro3", 15.20), ("GoPro5", 14.17)] {
        let clicks = aviary::cli::calibrate::correspondences(&project, camera).unwrap();
        let (expected, _) = aviary::calib::extrinsics::estimate_focal_and_pose(camera, 1920, 1080, &clicks).unwrap();
        let cam = h.state().document().unwrap().calibration.camera(camera).unwrap().clone();
        assert!((cam.k - expected.k).abs().max() < 1e-6, "{camera} K");
        assert!((cam.centre_in_world() - expected.centre_in_world()).norm() < 1e-4, "{camera} pose");
        // Its pose now follows its clicks (the live PnP with the estimated focal length).
        assert_abs_diff_eq!(solution_rms(h.state(), camera), rms, epsilon = 0.01);
    }
    // The panel shows each estimate beside its view.
    h.step();
    h.get_by_label("1293 px");
    h.get_by_label("1268 px");
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(h.state().document().unwrap().calibration.camera("GoPro5").is_none(), "undo takes the estimate back");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    assert!(h.state().document().unwrap().calibration.camera("GoPro5").is_some());

    press(&mut h, "Runs & tracks");
    h.get_by_label_contains("Not calibrated yet: GoPro1, GoPro2, GoPro4");
    let in_runs = |h: &AppHarness| -> Vec<bool> {
        h.state().document().unwrap().project.spec.cameras.iter().map(|c| c.in_runs).collect()
    };
    assert_eq!(in_runs(&h), [true; 5]);
    for camera in ["GoPro1", "GoPro2", "GoPro4"] {
        h.query_all_by(|n| n.label().as_deref() == Some(camera) && n.role() == egui::accesskit::Role::CheckBox)
            .next()
            .unwrap_or_else(|| panic!("a {camera} box in the Run panel"))
            .click();
        h.step();
        h.step();
    }
    assert_eq!(in_runs(&h), [false, false, true, false, true]);
    assert!(h.query_all_by_label_contains("Not calibrated yet").next().is_none());
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(in_runs(&h), [false, false, true, true, true], "undo puts GoPro4 back in runs");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    assert_eq!(in_runs(&h), [false, false, true, false, true]);
    // The two calibrated views are in; GoPro5 has no detector boxes in this project: the panel
    // says so before a run, and a run stops at once and says so too.
    h.get_by_label_contains("No detector boxes yet: GoPro5.");
    press(&mut h, "Start run");
    wait_until(&mut h, "the run's end", |a| {
        a.session.as_ref().is_some_and(|s| matches!(s.run_status, aviary::gui::runs::RunStatus::Failed(_)))
    });
    let aviary::gui::runs::RunStatus::Failed(e) = &h.state().session.as_ref().unwrap().run_status else {
        unreachable!()
    };
    assert!(e.contains("GoPro5") && e.contains("no detections"), "{e}");
    h.step();
    assert!(h.query_all_by_label_contains("no detections").count() >= 1, "the error is on screen");
    // The Project panel shows the same flags, one "in runs" box per camera, and edits them too.
    h.state_mut().state.mode = Mode::Project;
    h.step();
    h.step();
    let boxes: Vec<bool> = h
        .query_all_by(|n| n.label().as_deref() == Some("in runs") && n.role() == egui::accesskit::Role::CheckBox)
        .map(|n| n.accesskit_node().toggled() == Some(egui::accesskit::Toggled::True))
        .collect();
    assert_eq!(boxes, [false, false, true, false, true]);
    h.query_all_by(|n| n.label().as_deref() == Some("in runs") && n.role() == egui::accesskit::Role::CheckBox)
        .nth(3)
        .unwrap()
        .click();
    h.step();
    h.step();
    assert_eq!(in_runs(&h), [false, false, true, true, true]);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(in_runs(&h), [false, false, true, false, true]);
    // Saved: project.toml keeps the three cameras out of runs.
    h.state_mut().save();
    wait_idle(&mut h);
    assert_eq!(Project::open(&root).unwrap().cameras_out_of_runs(), ["GoPro1", "GoPro2", "GoPro4"]);
}
