//! The 3D view of a run's trajectories, drawn with the egui painter through a simple perspective
//! camera that orbits a target (drag to orbit, wheel to zoom, double-click to fit): the enclosure
//! wireframe (bounding box of the known 3D points), the cameras' frusta from the calibration, each
//! track's trail up to the time cursor in its own colour, and a click selects the nearest track.
//! Also the x/y/z-vs-frame plots (egui_plot) of the selected tracks.

use crate::geometry::Camera;
use crate::gui::runs::TrackSeries;
use egui::{Color32, Pos2, Rect, Sense, Shape, Stroke, Vec2};
use nalgebra::{Point2, Point3, Vector3};
use std::collections::BTreeSet;

/// A track's colour: hues spread by the golden ratio so neighbouring ids differ.
pub fn track_color(track_id: u64) -> Color32 {
    let hue = (track_id as f32 * 0.618_034).fract();
    egui::ecolor::Hsva::new(hue, 0.75, 0.95, 1.0).into()
}

/// Where the 3D view looks from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Around the world z axis (up), radians.
    pub yaw_rad: f64,
    /// Above the horizontal plane, radians.
    pub pitch_rad: f64,
    pub distance_m: f64,
    pub target_m: [f64; 3],
    /// Vertical field of view, radians.
    pub fov_rad: f64,
}

impl Default for Orbit {
    fn default() -> Self {
        Self { yaw_rad: -2.2, pitch_rad: 0.5, distance_m: 8.0, target_m: [0.0; 3], fov_rad: 50f64.to_radians() }
    }
}

/// Nearer than this to the eye a point is not drawn, metres.
const NEAR_M: f64 = 0.05;

impl Orbit {
    /// Looks at the centre of a bounding box from far enough to see all of it.
    pub fn fit(lo: [f64; 3], hi: [f64; 3]) -> Self {
        let target = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
        let radius = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt() / 2.0;
        let o = Self::default();
        Self { target_m: target, distance_m: (radius.max(0.5) / (o.fov_rad / 2.0).sin()) * 1.05, ..o }
    }

    pub fn eye_m(&self) -> Point3<f64> {
        let (cp, sp) = (self.pitch_rad.cos(), self.pitch_rad.sin());
        let t = Point3::from(self.target_m);
        t + Vector3::new(cp * self.yaw_rad.cos(), cp * self.yaw_rad.sin(), sp) * self.distance_m
    }

    /// The screen position of a world point in `rect`, or `None` behind the eye.
    pub fn project(&self, p: &Point3<f64>, rect: Rect) -> Option<Pos2> {
        let eye = self.eye_m();
        let forward = (Point3::from(self.target_m) - eye).normalize();
        let right = forward.cross(&Vector3::z()).try_normalize(1e-9).unwrap_or_else(Vector3::x);
        let up = right.cross(&forward);
        let d = p - eye;
        let z = d.dot(&forward);
        if z < NEAR_M {
            return None;
        }
        let f = 0.5 * rect.height().min(rect.width()) as f64 / (self.fov_rad / 2.0).tan();
        let c = rect.center();
        Some(Pos2::new(c.x + (f * d.dot(&right) / z) as f32, c.y - (f * d.dot(&up) / z) as f32))
    }

    /// Drag by `delta` screen points: orbit.
    pub fn drag(&mut self, delta: Vec2) {
        self.yaw_rad -= delta.x as f64 * 0.01;
        self.pitch_rad = (self.pitch_rad + delta.y as f64 * 0.01).clamp(-1.5, 1.5);
    }

    /// Wheel by `scroll` points: zoom (positive is closer).
    pub fn zoom(&mut self, scroll: f32) {
        self.distance_m = (self.distance_m * (-(scroll as f64) * 0.002).exp()).clamp(0.2, 500.0);
    }
}

/// What the 3D view shows.
pub struct Scene3d<'a> {
    pub tracks: &'a [TrackSeries],
    /// Bounds of the enclosure (the known 3D points), if any.
    pub enclosure_m: Option<([f64; 3], [f64; 3])>,
    pub cameras: &'a [Camera],
    /// The time cursor: trails end here.
    pub frame: i64,
    /// Frames of trail drawn behind the cursor.
    pub trail_frames: i64,
    pub selected: &'a BTreeSet<u64>,
}

/// The 12 edges of a box.
pub fn box_edges(lo: [f64; 3], hi: [f64; 3]) -> Vec<(Point3<f64>, Point3<f64>)> {
    let corner = |i: usize| {
        Point3::new(
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        )
    };
    let mut edges = Vec::new();
    for a in 0..8usize {
        for bit in [1usize, 2, 4] {
            if a & bit == 0 {
                edges.push((corner(a), corner(a | bit)));
            }
        }
    }
    edges
}

/// A camera's frustum: its centre and the four image corners at `depth_m` in front of it.
pub fn frustum_m(camera: &Camera, depth_m: f64) -> (Point3<f64>, [Point3<f64>; 4]) {
    let (w, h) = (camera.width as f64, camera.height as f64);
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]].map(|[x, y]| {
        let (origin, direction) = camera.ray_in_world(&Point2::new(x, y));
        // The ray's direction has unit length; scale it to the depth along the optical axis.
        let axis = camera.camera_from_world_rotation().row(2).transpose();
        let cos = direction.dot(&axis).max(1e-3);
        origin + direction * (depth_m / cos)
    });
    (camera.centre_in_world(), corners)
}

/// The trail of a track up to `frame` (the last `trail_frames` frames).
pub fn trail(track: &TrackSeries, frame: i64, trail_frames: i64) -> impl Iterator<Item = Point3<f64>> + '_ {
    track
        .rows
        .iter()
        .filter(move |r| r.frame <= frame && r.frame >= frame - trail_frames)
        .map(|r| Point3::new(r.x, r.y, r.z))
}

/// Clicks within this many points of a drawn trail select its track.
pub const PICK_RADIUS_PT: f32 = 10.0;

/// The track whose drawn trail passes nearest `pos` (within [`PICK_RADIUS_PT`]).
pub fn pick_track(orbit: &Orbit, rect: Rect, scene: &Scene3d<'_>, pos: Pos2) -> Option<u64> {
    let mut best: Option<(f32, u64)> = None;
    for t in scene.tracks {
        let pts: Vec<Pos2> =
            trail(t, scene.frame, scene.trail_frames).filter_map(|p| orbit.project(&p, rect)).collect();
        let mut dist = pts.first().map(|p| p.distance(pos)).unwrap_or(f32::INFINITY);
        for w in pts.windows(2) {
            dist = dist.min(segment_distance(pos, w[0], w[1]));
        }
        if dist <= PICK_RADIUS_PT && best.is_none_or(|(d, _)| dist < d) {
            best = Some((dist, t.track_id));
        }
    }
    best.map(|(_, id)| id)
}

fn segment_distance(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let len2 = ab.length_sq();
    let t = if len2 > 0.0 { ((p - a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + ab * t)
}

/// What the user did in the 3D view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View3dAction {
    /// Clicked on a track (`None`: on nothing).
    Pick(Option<u64>),
}

/// Draws the scene into `rect`; drag orbits, wheel zooms.
pub fn view3d_ui(ui: &mut egui::Ui, rect: Rect, orbit: &mut Orbit, scene: &Scene3d<'_>) -> Option<View3dAction> {
    let response = ui.interact(rect, ui.scope_id().with("view3d"), Sense::click_and_drag());
    if response.dragged() {
        orbit.drag(response.drag_delta());
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            orbit.zoom(scroll);
        }
    }
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, Color32::from_gray(18));
    let line = |a: &Point3<f64>, b: &Point3<f64>, stroke: Stroke| {
        if let (Some(p), Some(q)) = (orbit.project(a, rect), orbit.project(b, rect)) {
            painter.line_segment([p, q], stroke);
        }
    };
    // Floor axes at the world origin: x red, y green, z blue, 0.5 m.
    let o = Point3::origin();
    for (axis, color) in [
        (Vector3::x(), Color32::from_rgb(220, 70, 70)),
        (Vector3::y(), Color32::from_rgb(70, 200, 70)),
        (Vector3::z(), Color32::from_rgb(80, 120, 255)),
    ] {
        line(&o, &(o + axis * 0.5), Stroke::new(2.0, color));
    }
    if let Some((lo, hi)) = scene.enclosure_m {
        for (a, b) in box_edges(lo, hi) {
            line(&a, &b, Stroke::new(1.0, Color32::from_gray(150)));
        }
    }
    for cam in scene.cameras {
        let (c, corners) = frustum_m(cam, 0.25);
        let stroke = Stroke::new(1.0, Color32::from_rgb(240, 200, 80));
        for k in 0..4 {
            line(&c, &corners[k], stroke);
            line(&corners[k], &corners[(k + 1) % 4], stroke);
        }
        if let Some(p) = orbit.project(&c, rect) {
            painter.text(p, egui::Align2::LEFT_BOTTOM, &cam.name, egui::FontId::proportional(11.0), stroke.color);
        }
    }
    let any_selected = !scene.selected.is_empty();
    for t in scene.tracks {
        let selected = scene.selected.contains(&t.track_id);
        let mut color = track_color(t.track_id);
        if any_selected && !selected {
            color = color.gamma_multiply(0.35);
        }
        let pts: Vec<Pos2> =
            trail(t, scene.frame, scene.trail_frames).filter_map(|p| orbit.project(&p, rect)).collect();
        if pts.len() >= 2 {
            painter.add(Shape::line(pts.clone(), Stroke::new(if selected { 3.0 } else { 1.5 }, color)));
        }
        if let Some(r) = t.at(scene.frame) {
            if let Some(p) = orbit.project(&Point3::new(r.x, r.y, r.z), rect) {
                painter.circle_filled(p, if selected { 6.0 } else { 4.0 }, color);
                painter.text(
                    p + Vec2::new(6.0, -6.0),
                    egui::Align2::LEFT_BOTTOM,
                    t.track_id.to_string(),
                    egui::FontId::proportional(12.0),
                    color,
                );
            }
        }
    }
    painter.text(
        rect.left_bottom() + Vec2::new(6.0, -6.0),
        egui::Align2::LEFT_BOTTOM,
        "drag: orbit   wheel: zoom   double-click: fit   click a track: select",
        egui::FontId::proportional(11.0),
        Color32::GRAY,
    );
    if response.clicked() {
        let pos = response
            .interact_pointer_pos()
            .or(response.hover_pos())
            .or_else(|| ui.input(|i| i.pointer.latest_pos()))?;
        return Some(View3dAction::Pick(pick_track(orbit, rect, scene, pos)));
    }
    None
}

/// The x, y and z of the given tracks against frame, one plot each, with the time cursor;
/// returns a frame clicked on.
pub fn position_plots_ui(ui: &mut egui::Ui, tracks: &[&TrackSeries], frame: i64) -> Option<i64> {
    use egui_plot::{Line, Plot, PlotPoints, VLine};
    let mut clicked = None;
    // Three plots and the spacing between them fill the panel exactly (more would grow it).
    let spacing = ui.spacing().item_spacing.y;
    let height = ((ui.available_height() - 3.0 * spacing) / 3.0).floor().max(40.0);
    let link = ui.scope_id().with("xyz-link");
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let response = Plot::new(("xyz", axis))
            .height(height)
            .link_axis(link, [true, false])
            .y_axis_label(format!("{name} (m)"))
            .allow_scroll(false)
            .show(ui, |plot| {
                for t in tracks {
                    let pts: PlotPoints<'_> = t
                        .rows
                        .iter()
                        .map(|r| [r.frame as f64, [r.x, r.y, r.z][axis]])
                        .collect::<Vec<[f64; 2]>>()
                        .into();
                    plot.line(Line::new(format!("track {}", t.track_id), pts).color(track_color(t.track_id)));
                }
                plot.vline(VLine::new("frame", frame as f64).color(Color32::WHITE));
                plot.pointer_coordinate()
            });
        if response.response.clicked() {
            if let Some(p) = response.inner {
                clicked = Some(p.x.round() as i64);
            }
        }
    }
    clicked
}
