//! Box annotation for fine-tuning a detector (the paper annotated 120–600 frames in CVAT and
//! fine-tuned YOLOv5 on them): a layer over a camera view to draw, select, move and resize bird
//! boxes, the side panel with the frame sampler's to-do list, per-camera counts, the frame's
//! commands (copy from the previous annotated frame, no birds, accept the detector's boxes,
//! clear), the dataset export and the trained model's hand-back as the project's detector.
//!
//! Boxes are `[xmin, ymin, xmax, ymax]` in the view's `image` space (the space detections are
//! drawn in), clamped to `0 … width` × `0 … height`; frames are the camera's own frame indices
//! (as its detections), so `project frame = camera frame − offset`. Every change is one
//! [`Edit::SetAnnotation`] through the session's history (undo, dirty, save, autosave).

use super::camera::GRAB_RADIUS;
use crate::config::DetectorKind;
use crate::detect::dataset::{sample_frames, ExportOptions, ExportSummary};
use crate::detect::Detection;
use crate::gui::document::{Document, Edit};
use crate::gui::session::Session;
use crate::gui::state::State;
use crate::gui::worker::{Job, Worker};
use egui::emath::RectTransform;
use egui::{Align2, Color32, FontId, Pos2, Rect, RichText, Stroke, Ui, Vec2};
use std::path::PathBuf;

/// One box, `[xmin, ymin, xmax, ymax]` image pixels.
pub type BoxPx = [f64; 4];

/// A drawn box smaller than this (either side, image pixels) is dropped as a slip.
pub const MIN_BOX_PX: f64 = 2.0;

const BOX: Color32 = Color32::from_rgb(70, 230, 110);
const BOX_SELECTED: Color32 = Color32::from_rgb(255, 235, 80);
const MODEL_BOX: Color32 = Color32::from_rgba_premultiplied(120, 170, 200, 150);
/// Half the side of a drawn handle, points.
const HANDLE_PT: f32 = 4.0;

/// The keyboard shortcuts of the mode (shown in the help window and the tooltips).
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("drag on the image", "draw a box"),
    ("click a box", "select it"),
    ("drag a box / its handles", "move it / resize it by a corner or an edge"),
    ("right or middle drag, wheel", "pan, zoom"),
    ("Delete, Backspace", "delete the selected box"),
    ("C", "copy the boxes of this camera's previous annotated frame"),
    ("E", "mark this frame as annotated with no birds"),
    ("A", "accept the detector's boxes as this frame's annotation"),
    ("N / P", "next / previous frame of the to-do list not yet annotated"),
    ("Left / Right", "previous / next frame"),
    ("Ctrl+Z, Ctrl+Shift+Z", "undo, redo"),
    ("Ctrl+S", "save (annotations/<camera>.json)"),
    ("H", "show or hide these shortcuts"),
];

/// The keyboard-shortcut table.
pub fn help_ui(ui: &mut Ui) {
    egui::Grid::new("annotate-shortcuts").num_columns(2).striped(true).show(ui, |ui| {
        for (key, what) in SHORTCUTS {
            ui.strong(*key);
            ui.label(*what);
            ui.end_row();
        }
    });
}

/// What part of a box a drag holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handle {
    Inside,
    Left,
    Right,
    Top,
    Bottom,
    TopLeft,
    TopRight,
    BottomLeft,
    BottomRight,
}

impl Handle {
    const EDGES: [Handle; 8] = [
        Handle::TopLeft,
        Handle::TopRight,
        Handle::BottomLeft,
        Handle::BottomRight,
        Handle::Left,
        Handle::Right,
        Handle::Top,
        Handle::Bottom,
    ];

    /// Which of xmin, ymin, xmax, ymax the handle moves.
    fn moves(self) -> [bool; 4] {
        match self {
            Handle::Inside => [true; 4],
            Handle::Left => [true, false, false, false],
            Handle::Right => [false, false, true, false],
            Handle::Top => [false, true, false, false],
            Handle::Bottom => [false, false, false, true],
            Handle::TopLeft => [true, true, false, false],
            Handle::TopRight => [false, true, true, false],
            Handle::BottomLeft => [true, false, false, true],
            Handle::BottomRight => [false, false, true, true],
        }
    }

    /// Where the handle sits on a box (image pixels).
    fn position(self, b: &BoxPx) -> Pos2 {
        let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
        let (x, y) = match self {
            Handle::Inside => (cx, cy),
            Handle::Left => (b[0], cy),
            Handle::Right => (b[2], cy),
            Handle::Top => (cx, b[1]),
            Handle::Bottom => (cx, b[3]),
            Handle::TopLeft => (b[0], b[1]),
            Handle::TopRight => (b[2], b[1]),
            Handle::BottomLeft => (b[0], b[3]),
            Handle::BottomRight => (b[2], b[3]),
        };
        Pos2::new(x as f32, y as f32)
    }
}

/// A box drag in progress; the boxes change (one edit) when it ends.
#[derive(Debug, Clone, PartialEq)]
pub enum BoxDrag {
    /// A new box from `start_px` to the pointer.
    Draw { start_px: Pos2, current_px: Pos2 },
    /// Box `index` moved or resized by `handle`.
    Reshape { index: usize, handle: Handle, original: BoxPx, grab_px: Pos2, preview: BoxPx },
}

/// A training-set export started from the panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum ExportStatus {
    #[default]
    Idle,
    Running,
    Done(ExportSummary),
    Failed(String),
}

/// The mode's runtime state (part of the session).
#[derive(Debug, Clone, Default)]
pub struct AnnotateState {
    /// The selected box: (camera index, camera frame, box index).
    pub selected: Option<(usize, usize, usize)>,
    /// A box drag in progress, in a camera view.
    pub drag: Option<(usize, BoxDrag)>,
    /// The export folder (typed, or chosen with the folder dialog).
    pub export_dir: String,
    /// Fraction of the frames exported for validation.
    pub val_fraction: f64,
    pub export: ExportStatus,
    /// The trained model typed or chosen, to use as the project's detector.
    pub model_path: String,
}

/// One frame of the to-do list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TodoItem {
    pub camera: usize,
    /// The camera's own frame index.
    pub camera_frame: usize,
    pub project_frame: usize,
    pub done: bool,
}

/// Annotation figures of one camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraCounts {
    pub frames: usize,
    pub empty_frames: usize,
    pub boxes: usize,
}

/// The boxes of a camera frame (`None`: not annotated).
pub fn frame_boxes<'a>(doc: &'a Document, camera: &str, frame: usize) -> Option<&'a Vec<BoxPx>> {
    doc.annotations.get(camera).and_then(|a| a.frames.get(&frame))
}

/// The edit that sets a camera frame's boxes (`None`: not annotated).
pub fn set_boxes(doc: &Document, camera: &str, frame: usize, after: Option<Vec<BoxPx>>) -> Edit {
    let before = frame_boxes(doc, camera, frame).cloned();
    Edit::SetAnnotation { camera: camera.to_string(), frame, before, after }
}

pub fn counts(doc: &Document, camera: &str) -> CameraCounts {
    let Some(a) = doc.annotations.get(camera) else { return CameraCounts::default() };
    CameraCounts {
        frames: a.frames.len(),
        empty_frames: a.frames.values().filter(|b| b.is_empty()).count(),
        boxes: a.frames.values().map(Vec::len).sum(),
    }
}

/// The to-do list: `per_camera` frames spread over each camera's part of the synchronized
/// frames (the sampler of `aviary detect`'s dataset module), with the frames already annotated
/// outside the sample, camera by camera.
pub fn todo_list(s: &Session, per_camera: usize) -> Vec<TodoItem> {
    let count = s.frame_count();
    let names = s.camera_names();
    let mut out = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let offset = s.spec(i).map(|c| c.frame_offset).unwrap_or(0);
        // Camera frames shown by project frames 0..count.
        let first = offset.max(0);
        let end = offset + count as i64;
        if end <= first {
            continue;
        }
        let mut frames: Vec<usize> =
            sample_frames((end - first) as usize, per_camera).into_iter().map(|f| f + first as usize).collect();
        if let Some(a) = s.doc.annotations.get(name) {
            frames.extend(a.frames.keys().copied().filter(|f| (first..end).contains(&(*f as i64))));
        }
        frames.sort_unstable();
        frames.dedup();
        out.extend(frames.into_iter().map(|f| TodoItem {
            camera: i,
            camera_frame: f,
            project_frame: (f as i64 - offset) as usize,
            done: frame_boxes(&s.doc, name, f).is_some(),
        }));
    }
    out
}

/// The camera the mode's commands act on: the view under the pointer, else the focused one,
/// else the only one.
pub fn target_camera(s: &Session) -> Option<usize> {
    s.active.or(s.focused).or((s.cameras.len() == 1).then_some(0))
}

/// The selected box's index, when it is in this camera frame and still exists.
pub fn selected_in(s: &Session, camera: usize, frame: usize) -> Option<usize> {
    let name = s.camera_names().get(camera)?.clone();
    let boxes = frame_boxes(&s.doc, &name, frame)?;
    s.annotate.selected.filter(|(c, f, i)| *c == camera && *f == frame && *i < boxes.len()).map(|(_, _, i)| i)
}

// ---- The layer over a camera view ----

/// What the box layer shows.
pub struct BoxLayerInput<'a> {
    /// The frame's annotation (`None`: not annotated).
    pub boxes: Option<&'a [BoxPx]>,
    /// The detector's boxes, drawn faintly.
    pub model_boxes: &'a [Detection],
    pub selected: Option<usize>,
    pub size_px: Vec2,
}

/// What the user did on the layer.
#[derive(Debug, Clone, PartialEq)]
pub enum BoxAction {
    Select(Option<usize>),
    /// The frame's new boxes (and the box to select).
    SetBoxes {
        boxes: Vec<BoxPx>,
        select: Option<usize>,
    },
}

fn clamp_box(b: BoxPx, size_px: Vec2) -> BoxPx {
    let (w, h) = (size_px.x as f64, size_px.y as f64);
    let (x0, x1) = (b[0].min(b[2]).clamp(0.0, w), b[0].max(b[2]).clamp(0.0, w));
    let (y0, y1) = (b[1].min(b[3]).clamp(0.0, h), b[1].max(b[3]).clamp(0.0, h));
    [x0, y0, x1, y1]
}

/// `original` dragged by `handle` by `delta_px`: moved (kept whole inside the image) or resized.
pub fn reshape(original: BoxPx, handle: Handle, delta_px: Vec2, size_px: Vec2) -> BoxPx {
    let (dx, dy) = (delta_px.x as f64, delta_px.y as f64);
    if handle == Handle::Inside {
        let (w, h) = (size_px.x as f64, size_px.y as f64);
        let dx = dx.clamp(-original[0], w - original[2]);
        let dy = dy.clamp(-original[1], h - original[3]);
        return [original[0] + dx, original[1] + dy, original[2] + dx, original[3] + dy];
    }
    let m = handle.moves();
    let d = [dx, dy, dx, dy];
    let mut b = original;
    for k in 0..4 {
        if m[k] {
            b[k] += d[k];
        }
    }
    clamp_box(b, size_px)
}

fn ui_rect(t: &RectTransform, b: &BoxPx) -> Rect {
    Rect::from_min_max(
        t.transform_pos(Pos2::new(b[0] as f32, b[1] as f32)),
        t.transform_pos(Pos2::new(b[2] as f32, b[3] as f32)),
    )
}

/// The box and part under `ui_pos`: the selected box's handles first, then any box's handles,
/// then the smallest box containing it.
fn hit(boxes: &[BoxPx], selected: Option<usize>, t: &RectTransform, ui_pos: Pos2) -> Option<(usize, Handle)> {
    let order: Vec<usize> = selected.into_iter().chain((0..boxes.len()).filter(|i| Some(*i) != selected)).collect();
    for &i in &order {
        let near = Handle::EDGES
            .iter()
            .map(|h| (*h, t.transform_pos(h.position(&boxes[i])).distance(ui_pos)))
            .filter(|(_, d)| *d <= GRAB_RADIUS)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((h, _)) = near {
            return Some((i, h));
        }
    }
    (0..boxes.len())
        .filter(|i| ui_rect(t, &boxes[*i]).contains(ui_pos))
        .min_by(|a, b| ui_rect(t, &boxes[*a]).area().total_cmp(&ui_rect(t, &boxes[*b]).area()))
        .map(|i| (i, Handle::Inside))
}

/// Handles the primary-button input of a camera view in this mode and draws the boxes over it.
pub fn box_layer_ui(
    ui: &Ui,
    rect: Rect,
    response: &egui::Response,
    t: &RectTransform,
    drag: &mut Option<BoxDrag>,
    input: &BoxLayerInput<'_>,
) -> Vec<BoxAction> {
    let mut actions = Vec::new();
    let image_from_ui = t.inverse();
    let boxes = input.boxes.unwrap_or(&[]);
    let size = input.size_px;
    let to_image = |p: Pos2| {
        let q = image_from_ui.transform_pos(p);
        Pos2::new(q.x.clamp(0.0, size.x), q.y.clamp(0.0, size.y))
    };
    if response.drag_started_by(egui::PointerButton::Primary) {
        let origin = ui.input(|i| i.pointer.press_origin()).or(response.interact_pointer_pos());
        if let Some(origin) = origin {
            *drag = match hit(boxes, input.selected, t, origin) {
                Some((index, handle)) => {
                    actions.push(BoxAction::Select(Some(index)));
                    Some(BoxDrag::Reshape {
                        index,
                        handle,
                        original: boxes[index],
                        grab_px: image_from_ui.transform_pos(origin),
                        preview: boxes[index],
                    })
                }
                None => {
                    let p = to_image(origin);
                    Some(BoxDrag::Draw { start_px: p, current_px: p })
                }
            };
        }
    }
    if let (Some(d), Some(pos)) = (drag.as_mut(), response.interact_pointer_pos()) {
        if response.dragged_by(egui::PointerButton::Primary) || response.drag_stopped() {
            match d {
                BoxDrag::Draw { current_px, .. } => *current_px = to_image(pos),
                BoxDrag::Reshape { handle, original, grab_px, preview, .. } => {
                    *preview = reshape(*original, *handle, image_from_ui.transform_pos(pos) - *grab_px, size);
                }
            }
        }
    }
    if response.drag_stopped() {
        match drag.take() {
            Some(BoxDrag::Draw { start_px, current_px }) => {
                let b =
                    clamp_box([start_px.x as f64, start_px.y as f64, current_px.x as f64, current_px.y as f64], size);
                if b[2] - b[0] >= MIN_BOX_PX && b[3] - b[1] >= MIN_BOX_PX {
                    let mut after = boxes.to_vec();
                    after.push(b);
                    actions.push(BoxAction::SetBoxes { select: Some(after.len() - 1), boxes: after });
                }
            }
            Some(BoxDrag::Reshape { index, original, preview, .. }) if preview != original && index < boxes.len() => {
                let mut after = boxes.to_vec();
                after[index] = preview;
                actions.push(BoxAction::SetBoxes { boxes: after, select: Some(index) });
            }
            Some(BoxDrag::Reshape { .. }) | None => {}
        }
    }
    if response.clicked_by(egui::PointerButton::Primary) {
        let picked = response.interact_pointer_pos().and_then(|p| hit(boxes, input.selected, t, p)).map(|(i, _)| i);
        actions.push(BoxAction::Select(picked));
    }
    paint(ui, rect, t, drag.as_ref(), input);
    actions
}

fn paint(ui: &Ui, rect: Rect, t: &RectTransform, drag: Option<&BoxDrag>, input: &BoxLayerInput<'_>) {
    let painter = ui.painter_at(rect);
    let shadow = Stroke::new(4.0, Color32::from_black_alpha(150));
    for d in input.model_boxes {
        let r = ui_rect(t, &[d.xmin, d.ymin, d.xmax, d.ymax]);
        let dash = egui::Shape::dashed_line(
            &[r.left_top(), r.right_top(), r.right_bottom(), r.left_bottom(), r.left_top()],
            Stroke::new(1.0, MODEL_BOX),
            4.0,
            3.0,
        );
        painter.extend(dash);
    }
    let boxes = input.boxes.unwrap_or(&[]);
    for (i, b) in boxes.iter().enumerate() {
        let shown = match drag {
            Some(BoxDrag::Reshape { index, preview, .. }) if *index == i => *preview,
            _ => *b,
        };
        let r = ui_rect(t, &shown);
        let selected = input.selected == Some(i);
        let color = if selected { BOX_SELECTED } else { BOX };
        painter.rect_stroke(r, 0.0, shadow, egui::StrokeKind::Middle);
        painter.rect_stroke(r, 0.0, Stroke::new(if selected { 2.0 } else { 1.5 }, color), egui::StrokeKind::Middle);
        let handles: &[Handle] = if selected { &Handle::EDGES } else { &Handle::EDGES[..4] };
        let half = if selected { HANDLE_PT } else { HANDLE_PT - 1.5 };
        for h in handles {
            let q = t.transform_pos(h.position(&shown));
            let square = Rect::from_center_size(q, Vec2::splat(2.0 * half));
            painter.rect_filled(square.expand(1.0), 0.0, Color32::from_black_alpha(180));
            painter.rect_filled(square, 0.0, color);
        }
        painter.text(
            r.left_top() + Vec2::new(2.0, -2.0),
            Align2::LEFT_BOTTOM,
            (i + 1).to_string(),
            FontId::proportional(11.0),
            color,
        );
    }
    if let Some(BoxDrag::Draw { start_px, current_px }) = drag {
        let r = Rect::from_two_pos(t.transform_pos(*start_px), t.transform_pos(*current_px));
        painter.rect_stroke(r, 0.0, shadow, egui::StrokeKind::Middle);
        painter.rect_stroke(r, 0.0, Stroke::new(1.5, BOX_SELECTED), egui::StrokeKind::Middle);
    }
    // What this frame is, at the bottom of the view.
    let (text, color) = match input.boxes {
        None => (
            "not annotated: drag to draw a box, E: no birds, A: accept the detector's boxes, C: copy the previous frame"
                .to_string(),
            Color32::from_rgb(255, 190, 90),
        ),
        Some([]) => ("annotated: no birds".to_string(), BOX),
        Some(b) => (format!("annotated: {} box(es)", b.len()), BOX),
    };
    let galley = painter.layout(text, FontId::proportional(13.0), color, rect.width() - 16.0);
    let at = rect.left_bottom() + Vec2::new(6.0, -galley.size().y - 6.0);
    let backing = Rect::from_min_size(at - Vec2::new(4.0, 2.0), galley.size() + Vec2::new(8.0, 4.0));
    painter.rect_filled(backing, 2.0, Color32::from_black_alpha(170));
    painter.galley(at, galley, color);
}

// ---- Commands ----

/// A command of the mode (panel button or key).
#[derive(Debug, Clone, PartialEq)]
pub enum AnnotateAction {
    DeleteSelected,
    CopyPrevious,
    MarkEmpty,
    Clear,
    AcceptDetections,
    NextTodo,
    PreviousTodo,
    /// Show this camera frame.
    Jump(TodoItem),
    ChooseExportFolder,
    Export,
    ChooseModel,
    UseModel,
    ToggleHelp,
}

const NO_VIEW: &str = "point at a camera view first (or focus one)";

/// Applies one edit as its own history entry.
fn apply_alone(s: &mut Session, edit: Edit, now_secs: f64) -> bool {
    s.history.seal();
    let applied = s.apply(edit, now_secs);
    s.history.seal();
    applied
}

/// A box-layer action of camera `camera` in its current frame; returns what an edit did.
pub fn box_action(s: &mut Session, camera: usize, action: BoxAction, now_secs: f64) -> Option<String> {
    let frame = usize::try_from(s.camera_frame(camera)).ok()?;
    match action {
        BoxAction::Select(index) => {
            s.annotate.selected = index.map(|i| (camera, frame, i));
            None
        }
        BoxAction::SetBoxes { boxes, select } => {
            let name = s.camera_names()[camera].clone();
            let edit = set_boxes(&s.doc, &name, frame, Some(boxes));
            let label = edit.label();
            apply_alone(s, edit, now_secs);
            s.annotate.selected = select.map(|i| (camera, frame, i));
            Some(label)
        }
    }
}

/// Does one command; returns what to tell the user.
pub fn annotate_action(
    s: &mut Session,
    state: &State,
    worker: &Worker,
    action: AnnotateAction,
    now_secs: f64,
) -> Option<String> {
    let current = target_camera(s).and_then(|c| usize::try_from(s.camera_frame(c)).ok().map(|f| (c, f)));
    let frame_edit = |s: &mut Session, after: Option<Vec<BoxPx>>, done: &str| -> Option<String> {
        let Some((camera, frame)) = current else {
            return Some(NO_VIEW.into());
        };
        let name = s.camera_names()[camera].clone();
        let edit = set_boxes(&s.doc, &name, frame, after);
        let label = edit.label();
        if !apply_alone(s, edit, now_secs) {
            return Some(format!("{name} frame {frame}: nothing to {done}"));
        }
        Some(label)
    };
    match action {
        AnnotateAction::DeleteSelected => {
            let Some((camera, frame)) = current else { return Some(NO_VIEW.into()) };
            let Some(index) = selected_in(s, camera, frame) else {
                return Some("click a box to select it first".into());
            };
            let name = s.camera_names()[camera].clone();
            let mut boxes = frame_boxes(&s.doc, &name, frame).cloned().unwrap_or_default();
            boxes.remove(index);
            s.annotate.selected = None;
            frame_edit(s, Some(boxes), "delete")
        }
        AnnotateAction::CopyPrevious => {
            let Some((camera, frame)) = current else { return Some(NO_VIEW.into()) };
            let name = s.camera_names()[camera].clone();
            let previous = s
                .doc
                .annotations
                .get(&name)
                .and_then(|a| a.frames.range(..frame).next_back())
                .map(|(f, b)| (*f, b.clone()));
            match previous {
                Some((from, boxes)) => {
                    let n = boxes.len();
                    frame_edit(s, Some(boxes), "copy").map(|m| format!("{m} (copied {n} box(es) from frame {from})"))
                }
                None => Some(format!("{name} has no annotated frame before frame {frame}")),
            }
        }
        AnnotateAction::MarkEmpty => frame_edit(s, Some(Vec::new()), "mark"),
        AnnotateAction::Clear => {
            s.annotate.selected = None;
            frame_edit(s, None, "clear")
        }
        AnnotateAction::AcceptDetections => {
            let Some((camera, frame)) = current else { return Some(NO_VIEW.into()) };
            let name = s.camera_names()[camera].clone();
            let Some(table) = s.detections.get(&name) else {
                return Some(format!("{name} has no detections (run `aviary detect` or import them first)"));
            };
            let boxes: Vec<BoxPx> = table
                .frame(frame)
                .iter()
                .filter(|d| d.confidence >= state.min_detection_confidence as f64)
                .map(|d| clamp_box([d.xmin, d.ymin, d.xmax, d.ymax], s.image_size(camera)))
                .filter(|b| b[2] - b[0] > 0.0 && b[3] - b[1] > 0.0)
                .collect();
            frame_edit(s, Some(boxes), "accept")
        }
        AnnotateAction::NextTodo | AnnotateAction::PreviousTodo => {
            let list = todo_list(s, state.annotate_sample_per_camera);
            let open: Vec<TodoItem> = list.iter().copied().filter(|t| !t.done).collect();
            let key = |t: &TodoItem| (t.camera, t.camera_frame);
            // After (before) the current camera frame in the list's order, wrapping around.
            let found = if action == AnnotateAction::NextTodo {
                open.iter().find(|t| current.is_some_and(|c| key(t) > c)).or(open.first())
            } else {
                open.iter().rev().find(|t| current.is_some_and(|c| key(t) < c)).or(open.last())
            }
            .copied();
            match found {
                Some(item) => {
                    jump(s, item);
                    let left = list.iter().filter(|t| !t.done).count();
                    Some(format!("{left} frame(s) of the to-do list left"))
                }
                None => Some("every frame of the to-do list is annotated".into()),
            }
        }
        AnnotateAction::Jump(item) => {
            jump(s, item);
            None
        }
        AnnotateAction::ChooseExportFolder => {
            match rfd::FileDialog::new()
                .set_title("Folder for the training set")
                .set_directory(&s.doc.project.root)
                .pick_folder()
            {
                Some(dir) => {
                    s.annotate.export_dir = dir.display().to_string();
                    None
                }
                None => Some("no folder chosen: type the folder into the field instead".into()),
            }
        }
        AnnotateAction::Export => {
            let out_dir = export_dir(s);
            let total: usize = s.camera_names().iter().map(|c| counts(&s.doc, c).frames).sum();
            if total == 0 {
                return Some("nothing to export yet: annotate some frames first".into());
            }
            // The export reads the saved annotation files; a save sent first runs first.
            if s.is_dirty() {
                s.save(worker);
            }
            s.annotate.export = ExportStatus::Running;
            let options = ExportOptions { val_fraction: s.annotate.val_fraction, ..ExportOptions::default() };
            worker.job(Job::ExportDataset {
                project: Box::new(s.doc.project.clone()),
                out_dir: out_dir.clone(),
                options,
            });
            Some(format!("exporting the training set to {} ...", out_dir.display()))
        }
        AnnotateAction::ChooseModel => {
            match rfd::FileDialog::new()
                .set_title("The trained model (best.onnx)")
                .add_filter("ONNX model", &["onnx"])
                .set_directory(&s.doc.project.root)
                .pick_file()
            {
                Some(p) => {
                    s.annotate.model_path = p.display().to_string();
                    None
                }
                None => Some("no file chosen: type the model's path into the field instead".into()),
            }
        }
        AnnotateAction::UseModel => {
            let typed = s.annotate.model_path.trim().to_string();
            if typed.is_empty() {
                return Some("type or choose the trained model (.onnx) first".into());
            }
            let root = &s.doc.project.root;
            let path = PathBuf::from(&typed);
            let absolute = if path.is_absolute() { path.clone() } else { root.join(&path) };
            if !absolute.is_file() {
                return Some(format!("no model file at {}", absolute.display()));
            }
            let relative = absolute.strip_prefix(root).map(|p| p.to_path_buf()).unwrap_or(absolute);
            let before = Box::new(s.doc.project.spec.detector.clone());
            let mut after = before.clone();
            after.kind = DetectorKind::Onnx;
            after.onnx.model = relative.display().to_string();
            // A model trained on the export has one class, "bird" = 0.
            after.onnx.classes = vec![0];
            apply_alone(s, Edit::SetDetector { before, after }, now_secs);
            Some(format!(
                "the project's detector is now the ONNX model {} (class 0); `aviary detect` uses it once saved",
                relative.display()
            ))
        }
        AnnotateAction::ToggleHelp => None,
    }
}

/// The export folder: the typed one, else `PROJECT/dataset`.
pub fn export_dir(s: &Session) -> PathBuf {
    let typed = s.annotate.export_dir.trim();
    if typed.is_empty() {
        return s.doc.project.root.join("dataset");
    }
    let p = PathBuf::from(typed);
    if p.is_absolute() {
        p
    } else {
        s.doc.project.root.join(p)
    }
}

/// Shows a camera frame of the to-do list, alone.
pub fn jump(s: &mut Session, item: TodoItem) {
    s.set_frame(item.project_frame as i64);
    s.focused = Some(item.camera);
    s.active = Some(item.camera);
    s.annotate.selected = None;
}

// ---- Side panel ----

/// Draws the mode's panel; returns the commands chosen.
pub fn annotate_panel_ui(ui: &mut Ui, s: &mut Session, state: &mut State) -> Vec<AnnotateAction> {
    let mut actions = Vec::new();
    let names = s.camera_names();
    let current = target_camera(s).and_then(|c| usize::try_from(s.camera_frame(c)).ok().map(|f| (c, f)));
    ui.heading("Box annotation");
    ui.label(
        RichText::new(
            "Draw a box around every bird in the frames of the to-do list (drag on the image; drag a box or \
             its handles to move or resize it; right-drag pans, the wheel zooms), or mark a frame as having \
             none; then export them to fine-tune YOLO on your birds.",
        )
        .weak(),
    );
    ui.separator();
    match current {
        Some((c, f)) => {
            let state_text = match frame_boxes(&s.doc, &names[c], f) {
                None => "not annotated".to_string(),
                Some(b) if b.is_empty() => "annotated, no birds".to_string(),
                Some(b) => format!("{} box(es)", b.len()),
            };
            ui.label(RichText::new(format!("{} frame {f}: {state_text}", names[c])).strong());
        }
        None => {
            ui.label("Point at a camera view (or focus one) to annotate it.");
        }
    }
    let has_selection = current.is_some_and(|(c, f)| selected_in(s, c, f).is_some());
    ui.horizontal_wrapped(|ui| {
        if ui
            .button("Copy previous")
            .on_hover_text("copy the boxes of this camera's previous annotated frame (C)")
            .clicked()
        {
            actions.push(AnnotateAction::CopyPrevious);
        }
        if ui.button("No birds").on_hover_text("mark this frame as annotated with no birds (E)").clicked() {
            actions.push(AnnotateAction::MarkEmpty);
        }
        let has_detections = current.is_some_and(|(c, _)| s.detections.contains_key(&names[c]));
        if ui
            .add_enabled(has_detections, egui::Button::new("Accept detections"))
            .on_hover_text("use the detector's boxes (drawn dashed) as this frame's annotation (A)")
            .on_disabled_hover_text("this camera has no detections (detections/<camera>.csv)")
            .clicked()
        {
            actions.push(AnnotateAction::AcceptDetections);
        }
        if ui
            .add_enabled(has_selection, egui::Button::new("Delete box"))
            .on_hover_text("delete the selected box (Delete, Backspace)")
            .clicked()
        {
            actions.push(AnnotateAction::DeleteSelected);
        }
        if ui.button("Clear frame").on_hover_text("forget this frame's annotation (it is then not annotated)").clicked()
        {
            actions.push(AnnotateAction::Clear);
        }
    });
    ui.horizontal(|ui| {
        ui.checkbox(&mut state.show_detections, "Show the detector's boxes")
            .on_hover_text("dashed: the detector's boxes of this frame, to accept or correct");
        if ui.small_button("Shortcuts").on_hover_text("keyboard shortcuts (H)").clicked() {
            actions.push(AnnotateAction::ToggleHelp);
        }
    });
    ui.separator();

    // Per-camera counts.
    ui.strong("Annotated");
    egui::Grid::new("annotate-counts").num_columns(4).striped(true).show(ui, |ui| {
        ui.label("camera");
        ui.label("frames");
        ui.label("no birds");
        ui.label("boxes");
        ui.end_row();
        let mut total = CameraCounts::default();
        for name in &names {
            let c = counts(&s.doc, name);
            ui.label(name);
            ui.label(c.frames.to_string());
            ui.label(c.empty_frames.to_string());
            ui.label(c.boxes.to_string());
            ui.end_row();
            total.frames += c.frames;
            total.empty_frames += c.empty_frames;
            total.boxes += c.boxes;
        }
        ui.strong("all");
        ui.strong(total.frames.to_string());
        ui.strong(total.empty_frames.to_string());
        ui.strong(total.boxes.to_string());
        ui.end_row();
    });
    ui.separator();

    // The to-do list.
    let list = todo_list(s, state.annotate_sample_per_camera);
    let done = list.iter().filter(|t| t.done).count();
    ui.horizontal(|ui| {
        ui.strong("To do");
        ui.label(format!("{done} of {} done", list.len()));
    });
    ui.horizontal(|ui| {
        ui.add(egui::DragValue::new(&mut state.annotate_sample_per_camera).range(1..=2000).suffix(" per camera"))
            .on_hover_text("frames spread evenly over each camera's video (the paper annotated 120 to 600 in all)");
        if ui.button("< Previous").on_hover_text("previous frame not yet annotated (P)").clicked() {
            actions.push(AnnotateAction::PreviousTodo);
        }
        if ui.button("Next >").on_hover_text("next frame not yet annotated (N)").clicked() {
            actions.push(AnnotateAction::NextTodo);
        }
    });
    egui::ScrollArea::vertical().id_salt("annotate-todo").max_height(220.0).show(ui, |ui| {
        for item in &list {
            let name = &names[item.camera];
            let here = current == Some((item.camera, item.camera_frame));
            let mark = if item.done { "[x]" } else { "[  ]" };
            let detail = match frame_boxes(&s.doc, name, item.camera_frame) {
                None => String::new(),
                Some(b) if b.is_empty() => "  no birds".into(),
                Some(b) => format!("  {} box(es)", b.len()),
            };
            let text = RichText::new(format!("{mark} {name} frame {}{detail}", item.camera_frame));
            let text = if item.done { text.color(Color32::from_rgb(110, 200, 120)) } else { text };
            let r = ui.selectable_label(here, text);
            if here && r.gained_focus() {
                r.scroll_to_me(None);
            }
            if r.clicked() {
                actions.push(AnnotateAction::Jump(*item));
            }
        }
    });
    ui.separator();

    // Export.
    ui.strong("Training set (Ultralytics / YOLOv5)");
    ui.horizontal(|ui| {
        ui.add(
            egui::TextEdit::singleline(&mut s.annotate.export_dir)
                .hint_text("export folder (default: PROJECT/dataset)")
                .desired_width(200.0),
        );
        if ui.button("Choose...").on_hover_text("choose the export folder").clicked() {
            actions.push(AnnotateAction::ChooseExportFolder);
        }
    });
    ui.horizontal(|ui| {
        if s.annotate.val_fraction <= 0.0 {
            s.annotate.val_fraction = ExportOptions::default().val_fraction;
        }
        ui.add(egui::Slider::new(&mut s.annotate.val_fraction, 0.05..=0.5).text("validation share"));
    });
    let running = s.annotate.export == ExportStatus::Running;
    if ui
        .add_enabled(!running, egui::Button::new("Export dataset..."))
        .on_hover_text("save, then write images/, labels/ and data.yaml for `yolo train`")
        .clicked()
    {
        actions.push(AnnotateAction::Export);
    }
    match &s.annotate.export {
        ExportStatus::Idle => {}
        ExportStatus::Running => {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("exporting ...");
            });
        }
        ExportStatus::Failed(e) => {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
        ExportStatus::Done(summary) => {
            let yaml = summary.out_dir.join("data.yaml");
            ui.label(export_message(summary));
            ui.label(RichText::new("Train it (Ultralytics), then export the best weights to ONNX:").weak());
            let commands = format!(
                "yolo train data={} model=yolov8n.pt imgsz=640 epochs=100\nyolo export model=runs/detect/train/weights/best.pt format=onnx",
                yaml.display()
            );
            ui.add(egui::Label::new(RichText::new(commands).monospace().small()).selectable(true));
        }
    }
    ui.separator();

    // The trained model as the project's detector.
    ui.strong("Use the trained model");
    let detector = &s.doc.project.spec.detector;
    let now = match detector.kind {
        DetectorKind::Onnx if !detector.onnx.model.is_empty() => format!("detector: ONNX {}", detector.onnx.model),
        DetectorKind::Onnx => "detector: ONNX (no model set)".to_string(),
        DetectorKind::Bgsub => "detector: background subtraction".to_string(),
        DetectorKind::Csv => "detector: imported detections".to_string(),
    };
    ui.label(RichText::new(now).weak());
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut s.annotate.model_path).hint_text("best.onnx").desired_width(200.0));
        if ui.button("Choose model...").on_hover_text("choose the exported best.onnx").clicked() {
            actions.push(AnnotateAction::ChooseModel);
        }
    });
    if ui
        .button("Use as detector")
        .on_hover_text("the project's detector becomes this ONNX model (one class: bird = 0); undoable")
        .clicked()
    {
        actions.push(AnnotateAction::UseModel);
    }
    actions
}

/// The result line of an export.
pub fn export_message(summary: &ExportSummary) -> String {
    let n = summary.train_images + summary.val_images;
    format!(
        "exported {n} images and {n} label files ({} boxes): {} train, {} val; dataset: {}",
        summary.boxes,
        summary.train_images,
        summary.val_images,
        summary.out_dir.join("data.yaml").display()
    )
}
