//! The app's box-annotation mode driven headless through egui_kittest on a small two-camera
//! project of frame folders: boxes drawn, moved and resized by real pointer drags on a zoomed,
//! panned view land at the image pixels under the pointer; frame commands, the to-do list,
//! undo/redo, save, the recovery copy, the dataset export's labels and the trained model's
//! hand-back are checked against the boxes drawn.

use crate::common::tempdir;
use crate::gui::{harness, wait_until, AppHarness};
use approx::assert_abs_diff_eq;
use aviary::config::DetectorKind;
use aviary::detect::dataset::Annotations;
use aviary::detect::{Detection, DetectionTable};
use aviary::gui::document::load_recovery;
use aviary::gui::state::Mode;
use aviary::gui::views::annotate::{self, BoxPx};
use aviary::gui::views::camera::ViewTransform;
use aviary::gui::AviaryApp;
use aviary::project::{CameraSpec, Project, ProjectSpec};
use egui::Pos2;
use egui_kittest::kittest::Queryable;
use std::collections::BTreeMap;
use std::path::Path;

const W_PX: f64 = 320.0;
const H_PX: f64 = 240.0;
const FRAMES: usize = 12;

fn open(path: &Path, size: [f32; 2]) -> AppHarness {
    let mut h = harness(size);
    h.state_mut().open_project(path.to_path_buf());
    wait_until(&mut h, "the project's frames", |a| a.session.is_some() && a.frames_ready());
    h
}

/// Clicks the one widget with this label and lets the app apply it.
fn press(h: &mut AppHarness, label: &str) {
    h.run_steps(2);
    h.get_by_label(label).scroll_to_me();
    h.run_steps(3);
    h.get_by_label(label).click();
    h.run_steps(2);
}

fn key(h: &mut AppHarness, k: egui::Key) {
    h.key_press(k);
    h.run_steps(2);
}

/// A primary-button drag through the middle, then a step for the app to apply it.
fn drag(h: &mut AppHarness, from: Pos2, to: Pos2) {
    h.hover_at(from);
    h.drag_at(from);
    h.hover_at(from + (to - from) * 0.5);
    h.hover_at(to);
    h.drop_at(to);
    h.run_steps(2);
}

fn click(h: &mut AppHarness, at: Pos2) {
    h.hover_at(at);
    h.drag_at(at);
    h.drop_at(at);
    h.run_steps(2);
}

/// A drag between two image pixels of camera 0 (where the view shows them now).
fn drag_px(h: &mut AppHarness, from: [f64; 2], to: [f64; 2]) {
    let (a, b) = (ui(h, from[0], from[1]), ui(h, to[0], to[1]));
    drag(h, a, b);
}

fn click_px(h: &mut AppHarness, at: [f64; 2]) {
    let p = ui(h, at[0], at[1]);
    click(h, p);
}

/// Where image pixel (x, y) of camera 0 is on screen now.
fn ui(h: &AppHarness, x_px: f64, y_px: f64) -> Pos2 {
    h.state().ui_pos_of(0, x_px, y_px).expect("camera 0 drawn")
}

fn boxes(app: &AviaryApp, camera: &str, frame: usize) -> Option<Vec<BoxPx>> {
    annotate::frame_boxes(app.document().unwrap(), camera, frame).cloned()
}

fn assert_boxes(got: Option<Vec<BoxPx>>, want: &[BoxPx]) {
    let got = got.expect("the frame is annotated");
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        for k in 0..4 {
            assert_abs_diff_eq!(g[k], w[k], epsilon = 0.01);
        }
    }
}

/// Two cameras `A` and `B` of 12 frames (320×240 PNG folders; B starts one frame later), with a
/// few dark "birds" and camera A's detections (one below the default confidence filter).
fn project(root: &Path) {
    use opencv::core::{Mat, Point, Scalar, Size, CV_8UC3};
    let mut spec = ProjectSpec::new("annotate");
    for (name, offset) in [("A", 0i64), ("B", 1)] {
        let folder = root.join("frames").join(name);
        std::fs::create_dir_all(&folder).unwrap();
        for i in 0..FRAMES + offset as usize {
            let mut image =
                Mat::new_rows_cols_with_default(H_PX as i32, W_PX as i32, CV_8UC3, Scalar::all(150.0)).expect("image");
            for k in 0..3 {
                let c = Point::new(60 + 90 * k + 3 * i as i32, 70 + 40 * k);
                opencv::imgproc::ellipse(
                    &mut image,
                    c,
                    Size::new(14, 8),
                    15.0,
                    0.0,
                    360.0,
                    Scalar::new(40.0, 50.0, 70.0, 0.0),
                    -1,
                    opencv::imgproc::LINE_8,
                    0,
                )
                .unwrap();
            }
            let path = folder.join(format!("frame_{i:06}.png"));
            opencv::imgcodecs::imwrite(path.to_str().unwrap(), &image, &opencv::core::Vector::new()).unwrap();
        }
        spec.cameras.push(CameraSpec {
            name: name.into(),
            source: format!("frames/{name}"),
            frame_offset: offset,
            fps: 30.0,
            width: W_PX as u32,
            height: H_PX as u32,
            in_runs: true,
        });
    }
    let project = Project { root: root.to_path_buf(), spec };
    project.save().unwrap();
    let det = |x0, y0, x1, y1, confidence| Detection { xmin: x0, ymin: y0, xmax: x1, ymax: y1, confidence };
    let mut table = DetectionTable::default();
    table.frames.insert(7, vec![det(60.0, 55.0, 100.0, 85.0, 0.9), det(230.0, 130.0, 262.0, 160.0, 0.1)]);
    table.frames.insert(3, vec![det(70.0, 60.0, 98.0, 82.0, 0.8)]);
    let path = project.layout().detections("A");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    table.save(&path).unwrap();
}

/// Opens the project in annotation mode with camera A focused, zoomed 1.5× and panned so that
/// image pixel (120, 100) is at the view's centre.
fn annotating(root: &Path, size: [f32; 2]) -> AppHarness {
    let mut h = open(root, size);
    press(&mut h, "Annotate");
    assert_eq!(h.state().state.mode, Mode::Annotate);
    h.state_mut().focus(Some(0));
    h.state_mut().session.as_mut().unwrap().cameras[0].transform =
        Some(ViewTransform { zoom: 1.5, center_px: Pos2::new(120.0, 100.0) });
    h.run_steps(2);
    h
}

#[test]
fn boxes_are_drawn_moved_resized_selected_deleted_and_undone_with_the_pointer() {
    let dir = tempdir();
    project(dir.path());
    let mut h = annotating(dir.path(), [1200.0, 760.0]);
    let view_scale = ui(&h, 1.0, 0.0).x - ui(&h, 0.0, 0.0).x;
    assert!(view_scale > 3.0, "the view is zoomed in: {view_scale} points per pixel");
    assert_eq!(h.state().frame(), 0);
    assert!(!h.state().is_dirty());

    // A right-button drag pans (the image follows the pointer by 10 px) and draws nothing.
    let before = h.state().view_transform(0).unwrap().center_px;
    let (a, b) = (ui(&h, 120.0, 100.0), ui(&h, 130.0, 100.0));
    let button = |pos, pressed| egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Secondary,
        pressed,
        modifiers: egui::Modifiers::NONE,
    };
    h.hover_at(a);
    h.event(button(a, true));
    h.hover_at(a + (b - a) * 0.5);
    h.hover_at(b);
    h.event(button(b, false));
    h.run_steps(2);
    let after = h.state().view_transform(0).unwrap().center_px;
    assert_abs_diff_eq!(after.x, before.x - 10.0, epsilon = 0.01);
    assert_abs_diff_eq!(after.y, before.y, epsilon = 0.01);
    assert!(h.state().document().unwrap().annotations.is_empty());

    // Draw: a drag on empty image makes a box from the press to the release, in image pixels.
    drag_px(&mut h, [100.0, 80.0], [140.0, 120.0]);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 80.0, 140.0, 120.0]]);
    assert!(h.state().is_dirty());
    assert_eq!(h.state().session.as_ref().unwrap().annotate.selected, Some((0, 0, 0)));
    // Dragged from bottom-right to top-left gives the same box shape.
    drag_px(&mut h, [60.0, 70.0], [40.0, 55.5]);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 80.0, 140.0, 120.0], [40.0, 55.5, 60.0, 70.0]]);

    // Move: drag the inside of box 1 by (+10, −5).
    drag_px(&mut h, [125.0, 95.0], [135.0, 90.0]);
    assert_boxes(boxes(h.state(), "A", 0), &[[110.0, 75.0, 150.0, 115.0], [40.0, 55.5, 60.0, 70.0]]);
    // Resize by the bottom-right corner, then by the left edge's handle.
    drag_px(&mut h, [150.0, 115.0], [170.0, 130.0]);
    assert_boxes(boxes(h.state(), "A", 0), &[[110.0, 75.0, 170.0, 130.0], [40.0, 55.5, 60.0, 70.0]]);
    drag_px(&mut h, [110.0, 102.5], [100.0, 140.0]);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 75.0, 170.0, 130.0], [40.0, 55.5, 60.0, 70.0]]);

    // A drag beyond the image is clamped to it.
    let zoomed_out = ViewTransform { zoom: 1.0, center_px: Pos2::new(159.5, 119.5) };
    h.state_mut().session.as_mut().unwrap().cameras[0].transform = Some(zoomed_out);
    h.run_steps(2);
    drag_px(&mut h, [300.0, 200.0], [340.0, 260.0]);
    let frame0 = boxes(h.state(), "A", 0).unwrap();
    assert_eq!(frame0.len(), 3);
    assert_boxes(Some(vec![frame0[2]]), &[[300.0, 200.0, W_PX, H_PX]]);

    // Select by clicking (smallest box under the pointer), delete with the key.
    click_px(&mut h, [50.0, 62.0]);
    assert_eq!(h.state().session.as_ref().unwrap().annotate.selected, Some((0, 0, 1)));
    key(&mut h, egui::Key::Delete);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 75.0, 170.0, 130.0], [300.0, 200.0, W_PX, H_PX]]);
    // A click on empty image selects nothing and adds no box; Backspace then deletes nothing.
    click_px(&mut h, [20.0, 150.0]);
    assert_eq!(h.state().session.as_ref().unwrap().annotate.selected, None);
    key(&mut h, egui::Key::Backspace);
    assert_eq!(boxes(h.state(), "A", 0).unwrap().len(), 2);

    // Every change is one undo step: undo the delete, then the last box; redo both.
    let label = h.state().session.as_ref().unwrap().history.undo_label().unwrap();
    assert_eq!(label, "delete a box of A frame 0");
    h.state_mut().undo();
    h.run_steps(1);
    assert_eq!(boxes(h.state(), "A", 0).unwrap().len(), 3);
    assert_boxes(Some(vec![boxes(h.state(), "A", 0).unwrap()[1]]), &[[40.0, 55.5, 60.0, 70.0]]);
    h.state_mut().undo();
    h.run_steps(1);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 75.0, 170.0, 130.0], [40.0, 55.5, 60.0, 70.0]]);
    h.state_mut().redo();
    h.state_mut().redo();
    h.run_steps(1);
    assert_boxes(boxes(h.state(), "A", 0), &[[100.0, 75.0, 170.0, 130.0], [300.0, 200.0, W_PX, H_PX]]);
    // 7 edits (3 boxes drawn, a move, 2 resizes, a delete): undoing them all leaves frame 0 not
    // annotated and the project clean.
    for _ in 0..7 {
        assert!(h.state_mut().session.as_ref().unwrap().history.undo_label().is_some());
        h.state_mut().undo();
    }
    h.run_steps(1);
    assert_eq!(h.state().session.as_ref().unwrap().history.undo_label(), None);
    assert_eq!(boxes(h.state(), "A", 0), None);
    assert!(h.state().document().unwrap().annotations.is_empty());
    assert!(!h.state().is_dirty());
}

/// The YOLO label lines of a box: `0 cx cy w h`, normalised.
fn yolo_line(b: &BoxPx) -> [f64; 4] {
    [(b[0] + b[2]) / 2.0 / W_PX, (b[1] + b[3]) / 2.0 / H_PX, (b[2] - b[0]) / W_PX, (b[3] - b[1]) / H_PX]
}

#[test]
fn frame_commands_to_do_list_save_recovery_export_and_the_trained_model() {
    let dir = tempdir();
    project(dir.path());
    let root = dir.path();
    let mut h = annotating(root, [1200.0, 760.0]);
    h.state_mut().state.annotate_sample_per_camera = 3;

    // Frame 2: two boxes drawn.
    h.state_mut().session.as_mut().unwrap().set_frame(2);
    h.run_steps(2);
    drag_px(&mut h, [100.0, 80.0], [130.0, 110.0]);
    drag_px(&mut h, [140.0, 90.0], [150.0, 104.0]);
    let frame2 = vec![[100.0, 80.0, 130.0, 110.0], [140.0, 90.0, 150.0, 104.0]];
    assert_boxes(boxes(h.state(), "A", 2), &frame2);
    // Frame 5: C copies the previous annotated frame's boxes.
    h.state_mut().session.as_mut().unwrap().set_frame(5);
    h.run_steps(2);
    key(&mut h, egui::Key::C);
    assert_boxes(boxes(h.state(), "A", 5), &frame2);
    // Frame 6: "No birds" (button) marks an annotated empty frame.
    key(&mut h, egui::Key::ArrowRight);
    assert_eq!(h.state().frame(), 6);
    press(&mut h, "No birds");
    assert_eq!(boxes(h.state(), "A", 6), Some(vec![]));
    // Frame 7: A accepts the detections above the confidence filter (0.25) as the annotation.
    key(&mut h, egui::Key::ArrowRight);
    key(&mut h, egui::Key::A);
    assert_boxes(boxes(h.state(), "A", 7), &[[60.0, 55.0, 100.0, 85.0]]);
    // Clearing forgets it; undo brings it back.
    press(&mut h, "Clear frame");
    assert_eq!(boxes(h.state(), "A", 7), None);
    h.state_mut().undo();
    h.run_steps(1);
    assert_boxes(boxes(h.state(), "A", 7), &[[60.0, 55.0, 100.0, 85.0]]);
    // C on frame 0 has nothing earlier to copy and changes nothing.
    h.state_mut().session.as_mut().unwrap().set_frame(0);
    h.run_steps(2);
    key(&mut h, egui::Key::C);
    assert_eq!(boxes(h.state(), "A", 0), None);
    assert!(h.state().status.contains("no annotated frame before"), "{}", h.state().status);

    // The to-do list: 3 frames spread over each camera (sample_frames(12, 3) = 2, 6, 10), and the
    // other annotated frames (A 5, 7). B's camera frames are project frame + 1.
    let list = annotate::todo_list(h.state().session.as_ref().unwrap(), 3);
    let shown: Vec<(usize, usize, bool)> = list.iter().map(|t| (t.camera, t.camera_frame, t.done)).collect();
    assert_eq!(
        shown,
        vec![
            (0, 2, true),
            (0, 5, true),
            (0, 6, true),
            (0, 7, true),
            (0, 10, false),
            (1, 3, false),
            (1, 7, false),
            (1, 11, false)
        ]
    );
    assert_eq!(list[5].project_frame, 2);
    assert!(h.query_by_label("4 of 8 done").is_some(), "the panel's progress line");
    // N walks the frames not yet annotated, across cameras; P goes back.
    key(&mut h, egui::Key::N);
    assert_eq!((h.state().session.as_ref().unwrap().focused, h.state().frame()), (Some(0), 10));
    press(&mut h, "Next >");
    assert_eq!((h.state().session.as_ref().unwrap().focused, h.state().frame()), (Some(1), 2));
    key(&mut h, egui::Key::E);
    assert_eq!(boxes(h.state(), "B", 3), Some(vec![]), "B's own frame index");
    key(&mut h, egui::Key::N);
    assert_eq!((h.state().session.as_ref().unwrap().focused, h.state().frame()), (Some(1), 6));
    key(&mut h, egui::Key::P);
    assert_eq!((h.state().session.as_ref().unwrap().focused, h.state().frame()), (Some(0), 10));
    // A click in the list jumps there.
    press(&mut h, "[x] A frame 5  2 box(es)");
    assert_eq!((h.state().session.as_ref().unwrap().focused, h.state().frame()), (Some(0), 5));
    assert_eq!(
        annotate::counts(h.state().document().unwrap(), "A"),
        annotate::CameraCounts { frames: 4, empty_frames: 1, boxes: 5 }
    );
    // The shortcuts window.
    key(&mut h, egui::Key::H);
    assert!(h.state().show_help);
    assert!(h.query_by_label("Keyboard shortcuts: box annotation").is_some());
    key(&mut h, egui::Key::H);

    // The recovery copy holds the annotations.
    let want: BTreeMap<String, Annotations> = h.state().document().unwrap().annotations.clone();
    assert_eq!(want.len(), 2);
    // (An earlier autosave may have written an older copy: wait for this one.)
    h.state_mut().autosave_now();
    let holds = |want: &BTreeMap<String, Annotations>| {
        load_recovery(root).ok().flatten().is_some_and(|r| &r.doc.annotations == want)
    };
    wait_until(&mut h, "the recovery copy of the annotations", |_| holds(&want));

    // Save writes annotations/<camera>.json; reopening reads them back.
    h.state_mut().save();
    wait_until(&mut h, "the save", |a| !a.is_dirty() && !a.busy());
    for (camera, a) in &want {
        let on_disk = Annotations::load(&root.join("annotations").join(format!("{camera}.json"))).unwrap();
        assert_eq!(&on_disk, a);
    }
    assert!(!root.join(".aviary-autosave").exists(), "a save removes the recovery copy");
    drop(h);
    let mut h = annotating(root, [1200.0, 760.0]);
    assert_eq!(h.state().document().unwrap().annotations, want);

    // Export: typed folder, worker job, labels = the boxes drawn, normalised.
    let out = root.join("yolo-set");
    let field = "export folder (default: PROJECT/dataset)";
    h.get_by(|n| n.placeholder() == Some(field)).focus();
    h.run_steps(1);
    h.get_by(|n| n.placeholder() == Some(field)).type_text(out.to_str().unwrap());
    h.run_steps(1);
    h.key_press(egui::Key::Escape);
    h.run_steps(1);
    press(&mut h, "Export dataset...");
    wait_until(&mut h, "the export", |a| !a.busy());
    let summary = match &h.state().session.as_ref().unwrap().annotate.export {
        annotate::ExportStatus::Done(s) => s.clone(),
        other => panic!("export: {other:?}; {:?}", h.state().messages),
    };
    assert_eq!(summary.train_images + summary.val_images, 5, "A 2, 5, 6, 7 and B 3");
    assert_eq!(summary.boxes, 5);
    let message = h.state().messages.last().unwrap().clone();
    assert!(message.contains("exported 5 images and 5 label files") && message.contains("data.yaml"), "{message}");
    assert!(out.join("data.yaml").exists());
    for (camera, a) in &want {
        for (frame, drawn) in &a.frames {
            let stem = format!("{camera}_{frame:06}");
            let label = ["train", "val"]
                .iter()
                .map(|s| out.join("labels").join(s).join(format!("{stem}.txt")))
                .find(|p| p.exists())
                .unwrap_or_else(|| panic!("a label file for {stem}"));
            let image = label.to_string_lossy().replace("/labels/", "/images/").replace(".txt", ".jpg");
            assert!(Path::new(&image).exists(), "{image}");
            let lines: Vec<Vec<f64>> = std::fs::read_to_string(&label)
                .unwrap()
                .lines()
                .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
                .collect();
            assert_eq!(lines.len(), drawn.len(), "{stem}");
            for (line, b) in lines.iter().zip(drawn) {
                assert_eq!(line[0], 0.0, "class bird");
                let want = yolo_line(b);
                for k in 0..4 {
                    assert_abs_diff_eq!(line[k + 1], want[k], epsilon = 1e-6);
                }
            }
        }
    }
    assert!(h.query_by_label_contains("yolo train data=").is_some(), "the training hint");

    // The trained model becomes the project's detector (one class), undoably.
    std::fs::write(root.join("best.onnx"), b"not a real model").unwrap();
    h.get_by(|n| n.placeholder() == Some("best.onnx")).focus();
    h.run_steps(1);
    h.get_by(|n| n.placeholder() == Some("best.onnx")).type_text("best.onnx");
    h.run_steps(1);
    h.key_press(egui::Key::Escape);
    h.run_steps(1);
    press(&mut h, "Use as detector");
    let detector = h.state().project().unwrap().spec.detector.clone();
    assert_eq!(detector.kind, DetectorKind::Onnx);
    assert_eq!(detector.onnx.model, "best.onnx");
    assert_eq!(detector.onnx.classes, vec![0]);
    h.state_mut().undo();
    assert_eq!(h.state().project().unwrap().spec.detector.kind, DetectorKind::Bgsub);

    // After a crash, reopening offers the autosaved annotations and "Restore" brings them back.
    h.state_mut().session.as_mut().unwrap().set_frame(9);
    h.run_steps(2);
    drag_px(&mut h, [100.0, 80.0], [120.0, 96.0]);
    h.state_mut().autosave_now();
    let unsaved = h.state().document().unwrap().annotations.clone();
    wait_until(&mut h, "the recovery copy of the new box", |_| holds(&unsaved));
    drop(h);
    let mut h = open(root, [1200.0, 760.0]);
    assert!(h.state().recovery.is_some(), "the recovery copy is offered");
    assert_eq!(h.state().document().unwrap().annotations, want, "the saved state until restored");
    press(&mut h, "Restore");
    assert_eq!(h.state().document().unwrap().annotations, unsaved);
    assert_boxes(boxes(h.state(), "A", 9), &[[100.0, 80.0, 120.0, 96.0]]);
    assert!(h.state().is_dirty());
}

#[test]
fn snapshot_annotation_mode() {
    let dir = tempdir();
    project(dir.path());
    let mut h = annotating(dir.path(), [1100.0, 700.0]);
    h.state_mut().state.annotate_sample_per_camera = 4;
    h.state_mut().session.as_mut().unwrap().set_frame(7);
    h.state_mut().session.as_mut().unwrap().cameras[0].transform =
        Some(ViewTransform { zoom: 1.6, center_px: Pos2::new(150.0, 110.0) });
    // Frame 7 decoded before anything is drawn on it (a loaded machine may still be decoding).
    let decoded = |a: &aviary::gui::app::AviaryApp| a.session.as_ref().unwrap().frames_ready();
    wait_until(&mut h, "frame 7 decoded", decoded);
    h.run_steps(3);
    drag_px(&mut h, [66.0, 62.0], [98.0, 86.0]);
    drag_px(&mut h, [156.0, 100.0], [186.0, 122.0]);
    let away = ui(&h, 200.0, 200.0);
    h.hover_at(away);
    wait_until(&mut h, "frame 7 still shown", decoded);
    h.run_steps(3);
    h.snapshot("annotate_mode");
}
