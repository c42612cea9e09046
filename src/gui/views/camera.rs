//! One camera view: the frame with zoom at the cursor (wheel), pan (drag), fit; overlays (points,
//! detections, PnP residuals, reprojected wireframe, chessboard corners, Voronoi cells); clicking
//! and dragging points; a magnifier loupe while placing points.
//!
//! Spaces: `image` is OpenCV pixel coordinates (pixel centres at integers, so the image covers
//! −0.5 … w−0.5), `ui` is egui points. `ui_from_image` is an `emath::RectTransform`.

use crate::calib::extrinsics::PointResidual;
use crate::detect::Detection;
use crate::project::ImagePoint;
use egui::emath::RectTransform;
use egui::{Align2, Color32, FontId, Id, Pos2, Rect, Sense, Shape, Stroke, Ui, Vec2};
use std::collections::BTreeMap;

/// Zoom and pan of one view. `zoom` 1 fits the image to the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTransform {
    pub zoom: f32,
    /// The image point shown at the centre of the view.
    pub center_px: Pos2,
}

/// Zoom limits (1 = fit).
pub const MIN_ZOOM: f32 = 0.5;
pub const MAX_ZOOM: f32 = 80.0;

/// Point names are drawn from this zoom on (UI points per image pixel).
pub const LABEL_MIN_SCALE: f32 = 0.3;

/// A pointer within this many points of a marker grabs it.
pub const GRAB_RADIUS: f32 = 10.0;

/// The nearest position on the image's pixel grid (0 … w−1, 0 … h−1): points are placed on pixels.
pub fn clamp_to_pixels(p: Pos2, size_px: Vec2) -> Pos2 {
    p.clamp(Pos2::ZERO, Pos2::new(size_px.x - 1.0, size_px.y - 1.0))
}

/// The image's extent in image coordinates.
pub fn image_rect_px(size_px: Vec2) -> Rect {
    Rect::from_min_size(Pos2::new(-0.5, -0.5), size_px)
}

impl ViewTransform {
    pub fn fit(size_px: Vec2) -> Self {
        Self { zoom: 1.0, center_px: image_rect_px(size_px).center() }
    }

    /// UI points per image pixel.
    pub fn scale(&self, view: Rect, size_px: Vec2) -> f32 {
        (view.width() / size_px.x).min(view.height() / size_px.y) * self.zoom
    }

    pub fn ui_from_image(&self, view: Rect, size_px: Vec2) -> RectTransform {
        let s = self.scale(view, size_px);
        let image = image_rect_px(size_px);
        let min = view.center() + (image.min - self.center_px) * s;
        RectTransform::from_to(image, Rect::from_min_size(min, size_px * s))
    }

    /// Zooms by `factor` keeping the image point under `cursor` where it is.
    pub fn zoom_at(&mut self, view: Rect, size_px: Vec2, cursor: Pos2, factor: f32) {
        let under_cursor = self.ui_from_image(view, size_px).inverse().transform_pos(cursor);
        self.zoom = (self.zoom * factor).clamp(MIN_ZOOM, MAX_ZOOM);
        let s = self.scale(view, size_px);
        self.center_px = under_cursor - (cursor - view.center()) / s;
        self.clamp_center(size_px);
    }

    /// Moves the image with the pointer by `delta` UI points.
    pub fn pan(&mut self, view: Rect, size_px: Vec2, delta: Vec2) {
        self.center_px -= delta / self.scale(view, size_px);
        self.clamp_center(size_px);
    }

    fn clamp_center(&mut self, size_px: Vec2) {
        let image = image_rect_px(size_px);
        self.center_px = self.center_px.clamp(image.min, image.max);
    }
}

/// Points the user edits in this view.
pub struct EditablePoints<'a> {
    pub points: Option<&'a BTreeMap<String, ImagePoint>>,
    pub selected: Option<&'a str>,
    pub color: Color32,
}

/// A Voronoi overlay in image coordinates.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoronoiOverlay {
    /// One closed polygon per cell, with its landmark name.
    pub cells: Vec<(String, Vec<[f64; 2]>)>,
    pub vertices_px: Vec<[f64; 2]>,
    pub fill: bool,
}

/// What is drawn over the frame (all in image coordinates).
#[derive(Default)]
pub struct Overlays<'a> {
    /// Landmarks shown read-only (when another set is being edited).
    pub landmarks: Option<&'a BTreeMap<String, ImagePoint>>,
    pub detections: Vec<Detection>,
    /// PnP residuals and the factor their vectors are drawn longer by.
    pub residuals: Option<(&'a [PointResidual], f32)>,
    /// Known 3D points projected by the camera's calibration.
    pub projected: Vec<(String, [f64; 2])>,
    pub wireframe: Vec<Vec<[f64; 2]>>,
    /// Detected chessboard corners, in board order.
    pub corners: Option<&'a [[f64; 2]]>,
    pub voronoi: Option<&'a VoronoiOverlay>,
    /// Trajectories reprojected by the camera's calibration.
    pub tracks: Vec<TrackOverlay>,
}

/// One track reprojected into a view: its trail up to the current frame and where it is now.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackOverlay {
    pub track_id: u64,
    pub color: Color32,
    pub trail_px: Vec<[f64; 2]>,
    pub current_px: Option<[f64; 2]>,
    pub selected: bool,
}

/// Everything one view shows; the narrowest context it needs.
pub struct CameraViewInput<'a> {
    pub name: &'a str,
    pub size_px: Vec2,
    pub texture: Option<&'a egui::TextureHandle>,
    /// Shown over the view when there is no current frame (decoding, missing source…).
    pub status: Option<String>,
    /// Shown in the view's corner after the camera name (RMS, frame…).
    pub caption: String,
    /// A line along the view's bottom edge, wrapped to its width (why an overlay is missing).
    pub notice: Option<String>,
    pub editing: Option<EditablePoints<'a>>,
    pub overlays: Overlays<'a>,
    /// Loupe magnification (screen points per image pixel) while editing; `None`: no loupe.
    pub loupe: Option<f32>,
    /// Draw point names (the focused view); they are drawn only once the view is zoomed in
    /// enough for them not to pile up (the selected point's name is always drawn).
    pub labels: bool,
    /// A layer drawn over the view (box annotation) handles primary-button drags and clicks
    /// through [`CameraViewOutput::response`]; the view then pans with the other buttons only.
    pub external_primary: bool,
}

/// A point drag or a pan in progress.
#[derive(Debug, Clone, PartialEq)]
pub enum DragState {
    Point {
        name: String,
        grab_offset_px: Vec2,
    },
    Pan,
    /// A primary drag handled by the layer over the view (`external_primary`).
    External,
}

/// What the user did in the view.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraViewAction {
    Place { name: String, x_px: f64, y_px: f64 },
    Move { name: String, x_px: f64, y_px: f64 },
    Select(String),
    ToggleFocus,
}

pub struct CameraViewOutput {
    pub actions: Vec<CameraViewAction>,
    pub hovered: bool,
    pub ui_from_image: RectTransform,
    /// A drag (of a point or a pan) ended this frame.
    pub drag_ended: bool,
    /// The view's pointer response (for a layer drawn over it).
    pub response: egui::Response,
}

const LANDMARK_READONLY: Color32 = Color32::from_rgb(230, 200, 60);
const PROJECTED: Color32 = Color32::from_rgb(255, 80, 255);
const RESIDUAL: Color32 = Color32::from_rgb(255, 70, 70);
const WIREFRAME: Color32 = Color32::from_rgb(80, 230, 120);
const DETECTION: Color32 = Color32::from_rgb(255, 150, 40);

fn px(p: [f64; 2]) -> Pos2 {
    Pos2::new(p[0] as f32, p[1] as f32)
}

/// The placed point nearest to `ui_pos` within the grab radius.
fn hit_point(points: &BTreeMap<String, ImagePoint>, t: &RectTransform, ui_pos: Pos2) -> Option<(String, Pos2)> {
    points
        .iter()
        .filter_map(|(name, p)| match p {
            ImagePoint::Placed { x_px, y_px } => {
                let image = Pos2::new(*x_px as f32, *y_px as f32);
                Some((name, image, t.transform_pos(image).distance(ui_pos)))
            }
            ImagePoint::Skipped => None,
        })
        .filter(|(_, _, d)| *d <= GRAB_RADIUS)
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(n, image, _)| (n.clone(), image))
}

/// Wheel zoom factor of this frame (raw wheel events, so one notch gives the same zoom each time).
pub fn wheel_zoom_factor(ui: &Ui, view_height: f32) -> f32 {
    ui.input(|i| {
        let pinch = i.zoom_delta();
        if pinch != 1.0 {
            return pinch;
        }
        let dy: f32 = i
            .events
            .iter()
            .filter_map(|e| match e {
                egui::Event::MouseWheel { unit, delta, modifiers, .. } if !modifiers.command => Some(match unit {
                    egui::MouseWheelUnit::Point => delta.y,
                    egui::MouseWheelUnit::Line => delta.y * 40.0,
                    egui::MouseWheelUnit::Page => delta.y * view_height,
                }),
                _ => None,
            })
            .sum();
        (dy * 0.004).exp()
    })
}

/// Draws the view into `rect` and handles its pointer input.
pub fn camera_view_ui(
    ui: &mut Ui,
    rect: Rect,
    id: Id,
    transform: &mut ViewTransform,
    drag: &mut Option<DragState>,
    input: &CameraViewInput<'_>,
) -> CameraViewOutput {
    let response = ui.interact(rect, id, Sense::click_and_drag());
    let mut actions = Vec::new();
    let size = input.size_px;

    if response.hovered() {
        let factor = wheel_zoom_factor(ui, rect.height());
        if let Some(cursor) = response.hover_pos() {
            if (factor - 1.0).abs() > 1e-4 {
                transform.zoom_at(rect, size, cursor, factor);
            }
        }
    }
    let mut t = transform.ui_from_image(rect, size);
    let image_from_ui = t.inverse();
    let editable = input.editing.as_ref().and_then(|e| e.points);

    if response.drag_started() {
        let origin = ui.input(|i| i.pointer.press_origin()).or(response.interact_pointer_pos());
        let primary = response.dragged_by(egui::PointerButton::Primary);
        *drag = match (primary, origin, editable) {
            (true, _, _) if input.external_primary => Some(DragState::External),
            (true, Some(origin), Some(points)) => match hit_point(points, &t, origin) {
                Some((name, image)) => {
                    actions.push(CameraViewAction::Select(name.clone()));
                    Some(DragState::Point { name, grab_offset_px: image - image_from_ui.transform_pos(origin) })
                }
                None => Some(DragState::Pan),
            },
            _ => Some(DragState::Pan),
        };
    }
    if response.dragged() {
        match drag.clone() {
            Some(DragState::Point { name, grab_offset_px }) => {
                if let Some(pos) = response.interact_pointer_pos() {
                    let p = image_from_ui.transform_pos(pos) + grab_offset_px;
                    let p = clamp_to_pixels(p, size);
                    actions.push(CameraViewAction::Move { name, x_px: p.x as f64, y_px: p.y as f64 });
                }
            }
            Some(DragState::External) => {}
            Some(DragState::Pan) | None => {
                transform.pan(rect, size, response.drag_delta());
                t = transform.ui_from_image(rect, size);
            }
        }
    }
    let drag_ended = response.drag_stopped();
    if drag_ended {
        *drag = None;
    }
    if response.clicked() {
        if let (Some(editing), Some(pos)) = (&input.editing, response.interact_pointer_pos()) {
            let p = image_from_ui.transform_pos(pos);
            let inside = image_rect_px(size).contains(p);
            let p = clamp_to_pixels(p, size);
            match (editing.selected, editing.points.and_then(|pts| hit_point(pts, &t, pos))) {
                (Some(name), _) if inside => {
                    actions.push(CameraViewAction::Place { name: name.to_string(), x_px: p.x as f64, y_px: p.y as f64 })
                }
                (None, Some((hit, _))) => actions.push(CameraViewAction::Select(hit)),
                _ => {}
            }
        }
    }
    if response.double_clicked() && input.editing.is_none() && !input.external_primary {
        actions.push(CameraViewAction::ToggleFocus);
    }

    paint(ui, rect, &t, input);
    let pointer = response.hover_pos();
    if let (Some(loupe), Some(tex), Some(cursor)) = (input.loupe, input.texture, pointer) {
        let panning = matches!(drag, Some(DragState::Pan));
        if input.editing.is_some() && !panning && rect.contains(cursor) {
            loupe_ui(ui, rect, &t, tex, cursor, loupe, input);
        }
    }
    CameraViewOutput { actions, hovered: response.hovered(), ui_from_image: t, drag_ended, response }
}

fn paint(ui: &Ui, rect: Rect, t: &RectTransform, input: &CameraViewInput<'_>) {
    let view_painter = ui.painter_at(rect);
    view_painter.rect_filled(rect, 0.0, Color32::from_gray(24));
    let shown = t.transform_rect(image_rect_px(input.size_px));
    // Overlays stay on the image.
    let painter = view_painter.with_clip_rect(rect.intersect(shown.expand(8.0)));
    match input.texture {
        Some(tex) => {
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            painter.image(tex.id(), shown, uv, Color32::WHITE);
        }
        None => {
            painter.rect_filled(shown, 0.0, Color32::from_gray(40));
        }
    }
    let labels = input.labels && t.scale().x >= LABEL_MIN_SCALE;
    let tp = |p: [f64; 2]| t.transform_pos(px(p));
    let o = &input.overlays;
    if let Some(v) = o.voronoi {
        paint_voronoi(&painter, t, v);
    }
    for line in &o.wireframe {
        let points: Vec<Pos2> = line.iter().map(|p| tp(*p)).collect();
        painter.add(Shape::line(points, Stroke::new(1.5, WIREFRAME)));
    }
    for track in &o.tracks {
        let points: Vec<Pos2> = track.trail_px.iter().map(|p| tp(*p)).collect();
        let width = if track.selected { 2.5 } else { 1.0 };
        if points.len() >= 2 {
            painter.add(Shape::line(points, Stroke::new(width, track.color)));
        }
        if let Some(p) = track.current_px {
            let q = tp(p);
            painter.circle_stroke(q, if track.selected { 7.0 } else { 4.0 }, Stroke::new(width + 0.5, track.color));
            painter.text(
                q + Vec2::new(7.0, -7.0),
                Align2::LEFT_BOTTOM,
                track.track_id.to_string(),
                FontId::proportional(12.0),
                track.color,
            );
        }
    }
    for d in &o.detections {
        let r = Rect::from_min_max(tp([d.xmin, d.ymin]), tp([d.xmax, d.ymax]));
        painter.rect_stroke(r, 0.0, Stroke::new(1.5, DETECTION), egui::StrokeKind::Outside);
        painter.text(
            r.left_top(),
            Align2::LEFT_BOTTOM,
            format!("{:.2}", d.confidence),
            FontId::proportional(11.0),
            DETECTION,
        );
    }
    if let Some(corners) = o.corners {
        let points: Vec<Pos2> = corners.iter().map(|p| tp(*p)).collect();
        painter.add(Shape::line(points.clone(), Stroke::new(1.0, Color32::from_rgb(90, 160, 255))));
        let n = points.len().max(2) as f32 - 1.0;
        for (i, p) in points.iter().enumerate() {
            let f = i as f32 / n;
            let c = Color32::from_rgb((255.0 * f) as u8, (255.0 * (1.0 - f)) as u8, 200);
            painter.circle_stroke(*p, 4.0, Stroke::new(1.5, c));
        }
    }
    for (_, p) in &o.projected {
        let q = tp(*p);
        let s = 4.0;
        painter.line_segment([q - Vec2::splat(s), q + Vec2::splat(s)], Stroke::new(1.5, PROJECTED));
        painter.line_segment([q + Vec2::new(-s, s), q + Vec2::new(s, -s)], Stroke::new(1.5, PROJECTED));
    }
    if let Some((residuals, scale)) = o.residuals {
        for r in residuals {
            let obs = tp(r.observed_px);
            let end = tp([
                r.observed_px[0] + r.residual_px[0] * scale as f64,
                r.observed_px[1] + r.residual_px[1] * scale as f64,
            ]);
            painter.line_segment([obs, end], Stroke::new(2.0, RESIDUAL));
            painter.circle_filled(end, 2.5, RESIDUAL);
            if labels && r.error_px >= 1.0 {
                painter.text(
                    obs + Vec2::new(6.0, 6.0),
                    Align2::LEFT_TOP,
                    format!("{:.1} px", r.error_px),
                    FontId::proportional(11.0),
                    RESIDUAL,
                );
            }
        }
    }
    if let Some(points) = o.landmarks {
        paint_points(&painter, t, points, None, LANDMARK_READONLY, labels, 3.0);
    }
    if let Some(e) = &input.editing {
        if let Some(points) = e.points {
            paint_points(&painter, t, points, e.selected, e.color, labels, 5.0);
        }
    }
    // Caption.
    let caption =
        if input.caption.is_empty() { input.name.to_string() } else { format!("{}  {}", input.name, input.caption) };
    let painter = view_painter;
    let galley = painter.layout_no_wrap(caption, FontId::proportional(14.0), Color32::WHITE);
    let caption_rect = Rect::from_min_size(rect.left_top(), galley.size() + Vec2::new(12.0, 6.0));
    painter.rect_filled(caption_rect, 0.0, Color32::from_black_alpha(160));
    painter.galley(rect.left_top() + Vec2::new(6.0, 3.0), galley, Color32::WHITE);
    if let Some(status) = &input.status {
        painter.text(rect.center(), Align2::CENTER_CENTER, status, FontId::proportional(14.0), Color32::LIGHT_GRAY);
    }
    if let Some(notice) = &input.notice {
        let galley = painter.layout(
            notice.clone(),
            FontId::proportional(13.0),
            Color32::from_rgb(255, 200, 120),
            (rect.width() - 12.0).max(40.0),
        );
        let min = rect.left_bottom() - Vec2::new(0.0, galley.size().y + 6.0);
        painter.rect_filled(
            Rect::from_min_size(min, Vec2::new(rect.width(), galley.size().y + 6.0)),
            0.0,
            Color32::from_black_alpha(170),
        );
        painter.galley(min + Vec2::new(6.0, 3.0), galley, Color32::WHITE);
    }
}

fn paint_points(
    painter: &egui::Painter,
    t: &RectTransform,
    points: &BTreeMap<String, ImagePoint>,
    selected: Option<&str>,
    color: Color32,
    labels: bool,
    radius: f32,
) {
    for (name, p) in points {
        let ImagePoint::Placed { x_px, y_px } = p else { continue };
        let q = t.transform_pos(Pos2::new(*x_px as f32, *y_px as f32));
        let is_selected = selected == Some(name.as_str());
        let (c, r) = if is_selected { (Color32::WHITE, radius + 3.0) } else { (color, radius) };
        painter.circle_stroke(q, r + 1.0, Stroke::new(3.0, Color32::from_black_alpha(140)));
        painter.circle_stroke(q, r, Stroke::new(1.5, c));
        painter.line_segment([q - Vec2::new(2.0, 0.0), q + Vec2::new(2.0, 0.0)], Stroke::new(1.0, c));
        painter.line_segment([q - Vec2::new(0.0, 2.0), q + Vec2::new(0.0, 2.0)], Stroke::new(1.0, c));
        if labels || is_selected {
            painter.text(q + Vec2::new(r + 3.0, -r - 1.0), Align2::LEFT_BOTTOM, name, FontId::proportional(12.0), c);
        }
    }
}

/// A colour per cell, stable for a name.
fn cell_color(name: &str) -> Color32 {
    let h = name.bytes().fold(2166136261u32, |h, b| (h ^ b as u32).wrapping_mul(16777619));
    let hue = (h % 360) as f32 / 360.0;
    egui::ecolor::Hsva::new(hue, 0.7, 0.9, 1.0).into()
}

fn paint_voronoi(painter: &egui::Painter, t: &RectTransform, v: &VoronoiOverlay) {
    let edge = Stroke::new(1.2, Color32::from_rgb(120, 220, 255));
    for (name, polygon) in &v.cells {
        let points: Vec<Pos2> = polygon.iter().map(|p| t.transform_pos(px(*p))).collect();
        if points.len() < 3 {
            continue;
        }
        if v.fill {
            painter.add(Shape::convex_polygon(points.clone(), cell_color(name).gamma_multiply(0.25), Stroke::NONE));
        }
        painter.add(Shape::closed_line(points, edge));
    }
    for p in &v.vertices_px {
        painter.circle_filled(t.transform_pos(px(*p)), 2.5, Color32::from_rgb(120, 220, 255));
    }
}

/// Side of the loupe, points (at most half the view's smaller side).
const LOUPE_MAX_SIDE: f32 = 168.0;

fn loupe_ui(
    ui: &Ui,
    view: Rect,
    t: &RectTransform,
    tex: &egui::TextureHandle,
    cursor: Pos2,
    points_per_px: f32,
    input: &CameraViewInput<'_>,
) {
    let side = LOUPE_MAX_SIDE.min(0.5 * view.width().min(view.height()));
    let centre_px = t.inverse().transform_pos(cursor);
    let half_px = side / 2.0 / points_per_px;
    let source = Rect::from_center_size(centre_px, Vec2::splat(2.0 * half_px));
    // Beside the cursor (up-right first), in the first corner where it fits inside the view.
    let gap = 24.0;
    let candidates = [
        cursor + Vec2::new(gap, -gap - side),
        cursor + Vec2::new(-gap - side, -gap - side),
        cursor + Vec2::new(gap, gap),
        cursor + Vec2::new(-gap - side, gap),
    ];
    let fits = |min: &Pos2| view.contains_rect(Rect::from_min_size(*min, Vec2::splat(side)));
    let min = candidates.iter().copied().find(fits).unwrap_or_else(|| {
        let max = (view.max - Vec2::splat(side)).max(view.min);
        candidates[0].clamp(view.min, max)
    });
    let loupe = Rect::from_min_size(min, Vec2::splat(side));
    let painter =
        ui.painter_at(view).with_layer_id(egui::LayerId::new(egui::Order::Foreground, ui.scope_id().with("loupe")));
    let size = input.size_px;
    let image = image_rect_px(size);
    let uv = Rect::from_min_max(
        Pos2::new((source.min.x - image.min.x) / size.x, (source.min.y - image.min.y) / size.y),
        Pos2::new((source.max.x - image.min.x) / size.x, (source.max.y - image.min.y) / size.y),
    );
    painter.rect_filled(loupe, 0.0, Color32::BLACK);
    painter.image(tex.id(), loupe, uv, Color32::WHITE);
    let loupe_from_image = RectTransform::from_to(source, loupe);
    if let Some(e) = &input.editing {
        if let Some(points) = e.points {
            let clipped = painter.with_clip_rect(loupe);
            paint_points(&clipped, &loupe_from_image, points, e.selected, e.color, false, 6.0);
        }
    }
    let c = loupe.center();
    let cross = Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 255, 255, 200));
    painter.line_segment([Pos2::new(loupe.min.x, c.y), Pos2::new(c.x - 4.0, c.y)], cross);
    painter.line_segment([Pos2::new(c.x + 4.0, c.y), Pos2::new(loupe.max.x, c.y)], cross);
    painter.line_segment([Pos2::new(c.x, loupe.min.y), Pos2::new(c.x, c.y - 4.0)], cross);
    painter.line_segment([Pos2::new(c.x, c.y + 4.0), Pos2::new(c.x, loupe.max.y)], cross);
    painter.rect_stroke(loupe, 0.0, Stroke::new(1.5, Color32::WHITE), egui::StrokeKind::Outside);
    painter.text(
        loupe.left_bottom() + Vec2::new(4.0, -3.0),
        Align2::LEFT_BOTTOM,
        format!("x {:.1}  y {:.1}", centre_px.x, centre_px.y),
        FontId::monospace(11.0),
        Color32::WHITE,
    );
}
