//! The live match view: two cameras' frames side by side with the engine's putative matches of
//! that pair drawn as lines coloured by fate (kept, rejected by the landmark rule, by the
//! epipolar rule, by both, by the box clustering), keypoints as dots, and the frame's counts.
//! Each side zooms (wheel, at the cursor) and pans (drag) on its own, double-click fits it;
//! hovering a match line shows that match's details (descriptor distance, ratio, Sampson
//! distance, fate and why). The matching itself runs on the worker's match thread
//! (`worker::compute_matches`); this file only holds the view's state, decides when to ask
//! again, and draws the answer.

use crate::gui::views::camera::{wheel_zoom_factor, ViewTransform};
use crate::gui::worker::MatchOutcome;
use crate::matching::pair::{MatchFate, ViewMatch};
use egui::emath::RectTransform;
use egui::{Color32, Pos2, Rect, RichText, Stroke, TextureHandle, Ui, Vec2};
use std::time::{Duration, Instant};

/// Edits closer together than this are computed once (seconds).
pub const MATCH_DEBOUNCE_SECS: f64 = 0.3;

pub const KEPT_COLOR: Color32 = Color32::from_rgb(60, 210, 80);
pub const LANDMARK_COLOR: Color32 = Color32::from_rgb(230, 50, 50);
pub const EPIPOLAR_COLOR: Color32 = Color32::from_rgb(255, 150, 30);
pub const BOTH_COLOR: Color32 = Color32::from_rgb(190, 70, 200);
pub const CLUSTER_COLOR: Color32 = Color32::from_rgb(120, 160, 230);
const KEYPOINT_COLOR: Color32 = Color32::from_rgb(255, 255, 120);

/// Every fate in legend order, with its colour and label.
pub const FATES: [(MatchFate, Color32, &str); 5] = [
    (MatchFate::Kept, KEPT_COLOR, "kept"),
    (MatchFate::RejectedLandmark, LANDMARK_COLOR, "rejected (landmark)"),
    (MatchFate::RejectedEpipolar, EPIPOLAR_COLOR, "rejected (epipolar)"),
    (MatchFate::RejectedBoth, BOTH_COLOR, "rejected (both rules)"),
    (MatchFate::RejectedCluster, CLUSTER_COLOR, "rejected (clustering)"),
];

/// What was last asked of the worker, to know when to ask again.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchInputs {
    pub frame: usize,
    pub camera_a: usize,
    pub camera_b: usize,
    pub params: crate::config::EngineConfig,
}

/// The match view's state (lives in the app; not persisted).
pub struct MatchViewState {
    pub camera_a: Option<usize>,
    pub camera_b: Option<usize>,
    /// Per entry of [`FATES`]: whether its lines are drawn.
    pub show: [bool; 5],
    pub show_keypoints: bool,
    /// Whether the feature masks (Canny fill in each box) are drawn.
    pub show_masks: bool,
    /// Inputs of the newest request sent (`None`: nothing sent since the project opened).
    pub requested: Option<MatchInputs>,
    /// Inputs that changed and when, waiting for the debounce.
    pub pending: Option<(MatchInputs, Instant)>,
    pub next_key: u64,
    /// Key of the request whose answer is awaited.
    pub waiting: Option<u64>,
    pub result: Option<Box<MatchOutcome>>,
    pub error: Option<String>,
    textures: [Option<TextureHandle>; 2],
    /// Each side's mask patches: (top-left in image pixels, size in pixels, texture).
    mask_textures: [Vec<(Pos2, Vec2, TextureHandle)>; 2],
    /// Zoom and pan of each side (`None`: fit to its half of the view).
    pub transforms: [Option<ViewTransform>; 2],
    /// Each side's image-to-UI mapping as last drawn.
    pub ui_from_image: [Option<RectTransform>; 2],
    /// The match under the pointer (index in the pair's matches).
    pub hovered: Option<usize>,
}

impl Default for MatchViewState {
    fn default() -> Self {
        Self {
            camera_a: None,
            camera_b: None,
            show: [true; 5],
            show_keypoints: true,
            show_masks: true,
            requested: None,
            pending: None,
            next_key: 1,
            waiting: None,
            result: None,
            error: None,
            textures: [None, None],
            mask_textures: [Vec::new(), Vec::new()],
            transforms: [None, None],
            ui_from_image: [None, None],
            hovered: None,
        }
    }
}

impl MatchViewState {
    /// The inputs the view wants now (`None` until two different cameras are chosen).
    pub fn wanted(&self, frame: usize, params: &crate::config::EngineConfig) -> Option<MatchInputs> {
        let (a, b) = (self.camera_a?, self.camera_b?);
        (a != b).then(|| MatchInputs { frame, camera_a: a.min(b), camera_b: a.max(b), params: params.clone() })
    }

    /// Notes the wanted inputs; returns those to send now, once they held still for the
    /// debounce (an older pending change is superseded by a newer one).
    pub fn poll(&mut self, wanted: Option<MatchInputs>, now: Instant) -> Option<(u64, MatchInputs)> {
        let wanted = wanted?;
        if self.requested.as_ref() == Some(&wanted) {
            self.pending = None;
            return None;
        }
        match &self.pending {
            Some((p, _)) if *p == wanted => {}
            _ => self.pending = Some((wanted, now)),
        }
        let (inputs, since) = self.pending.clone()?;
        if now.duration_since(since) < Duration::from_secs_f64(MATCH_DEBOUNCE_SECS) {
            return None;
        }
        self.pending = None;
        self.requested = Some(inputs.clone());
        let key = self.next_key;
        self.next_key += 1;
        self.waiting = Some(key);
        Some((key, inputs))
    }

    /// Takes the worker's answer if it answers the newest request.
    pub fn answered(&mut self, ctx: &egui::Context, key: u64, result: Result<Box<MatchOutcome>, String>) {
        if self.waiting != Some(key) {
            return;
        }
        self.waiting = None;
        match result {
            Ok(outcome) => {
                for (k, image) in [&outcome.image_a, &outcome.image_b].into_iter().enumerate() {
                    self.textures[k] = image
                        .as_ref()
                        .map(|i| ctx.load_texture(format!("match-view-{k}"), (**i).clone(), Default::default()));
                }
                for (k, patches) in [&outcome.masks_a, &outcome.masks_b].into_iter().enumerate() {
                    self.mask_textures[k] = patches
                        .iter()
                        .enumerate()
                        .map(|(i, p)| {
                            let origin = Pos2::new(p.origin_px[0] as f32, p.origin_px[1] as f32);
                            let size = Vec2::new(p.image.size[0] as f32, p.image.size[1] as f32);
                            let name = format!("match-view-mask-{k}-{i}");
                            (origin, size, ctx.load_texture(name, (*p.image).clone(), egui::TextureOptions::NEAREST))
                        })
                        .collect();
                }
                self.error = None;
                self.result = Some(outcome);
            }
            Err(e) => {
                self.error = Some(e);
                self.result = None;
            }
        }
    }

    /// Whether an answer is awaited or a change waits for the debounce.
    pub fn busy(&self) -> bool {
        self.waiting.is_some() || self.pending.is_some()
    }
}

/// The lines of the statistics panel, as shown.
pub fn stat_lines(o: &MatchOutcome, names: &[String]) -> Vec<String> {
    let name = |c: usize| names.get(c).cloned().unwrap_or_else(|| format!("camera {}", c + 1));
    let s = &o.stats;
    let mut lines = vec![
        format!("keypoints {}: {}", name(o.camera_a), o.keypoints_a.len()),
        format!("keypoints {}: {}", name(o.camera_b), o.keypoints_b.len()),
        format!("matches: {}", s.initial),
        format!("kept: {}", s.kept),
        format!("rejected by the landmark rule: {}", s.rejected_landmark),
        format!("rejected by the epipolar rule: {}", s.rejected_epipolar),
        format!("rejected by both rules: {}", s.rejected_both),
        format!("rejected by the box clustering: {}", s.rejected_cluster),
        format!("box correspondences: {}", s.box_correspondences),
    ];
    if let Some(p) = s.precision() {
        lines.push(format!("precision of kept matches: {:.1} %", 100.0 * p));
    }
    if let Some(p) = s.initial_precision() {
        lines.push(format!("precision before the rules: {:.1} %", 100.0 * p));
    }
    if let Some(p) = s.box_precision() {
        lines.push(format!("precision of box correspondences: {:.1} %", 100.0 * p));
    }
    lines
}

/// The side panel: camera choice, legend with a toggle per fate, statistics.
pub fn match_panel_ui(ui: &mut Ui, state: &mut MatchViewState, names: &[String], frame: usize) {
    ui.heading("Live matches");
    ui.label("The engine's matching of two cameras in the current frame, with the current parameters.");
    for (label, prefix, slot) in [("First camera", "A", 0), ("Second camera", "B", 1)] {
        ui.label(label);
        ui.horizontal_wrapped(|ui| {
            for (i, n) in names.iter().enumerate() {
                let chosen = if slot == 0 { &mut state.camera_a } else { &mut state.camera_b };
                if ui.selectable_label(*chosen == Some(i), format!("{prefix}: {n}")).clicked() && *chosen != Some(i) {
                    *chosen = Some(i);
                    state.transforms[slot] = None;
                }
            }
        });
    }
    ui.separator();
    for (k, (_, color, label)) in FATES.iter().enumerate() {
        ui.horizontal(|ui| {
            let (rect, _) = ui.allocate_exact_size(Vec2::new(18.0, 10.0), egui::Sense::hover());
            ui.painter().line_segment([rect.left_center(), rect.right_center()], Stroke::new(3.0, *color));
            ui.checkbox(&mut state.show[k], *label);
        });
    }
    ui.checkbox(&mut state.show_keypoints, "keypoints");
    ui.checkbox(&mut state.show_masks, "masks (Canny fill SIFT runs in)")
        .on_hover_text("the feature mask of each detection box, with the current Canny thresholds");
    ui.label(
        RichText::new(
            "Wheel zooms a side at the cursor, drag pans it, double-click fits it; point at a line for its details.",
        )
        .weak(),
    );
    ui.separator();
    match (state.camera_a, state.camera_b) {
        (Some(a), Some(b)) if a != b => {}
        (Some(_), Some(_)) => {
            ui.label("Choose two different cameras.");
        }
        _ => {
            ui.label("Choose two cameras.");
        }
    }
    if state.busy() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("matching ...");
        });
    }
    if let Some(e) = &state.error {
        ui.label(RichText::new(format!("Matching failed: {e}")).color(Color32::from_rgb(255, 110, 110)));
        if e.contains("has no detections") {
            ui.label(
                "Only cameras with detections can be matched: the Project mode lists each camera's boxes \
                 (import a detections CSV into the project's detections folder for the others).",
            );
        }
    }
    if let Some(o) = &state.result {
        ui.label(RichText::new(format!("frame {}", o.frame)).strong());
        if o.frame != frame {
            ui.label(RichText::new(format!("(showing frame {}, updating)", o.frame)).color(Color32::GRAY));
        }
        for line in stat_lines(o, names) {
            ui.label(line);
        }
        for w in &o.warnings {
            ui.label(RichText::new(w).color(Color32::from_rgb(255, 170, 60)));
        }
    }
}

/// A pointer within this many points of a match line picks it.
pub const HOVER_RADIUS: f32 = 6.0;

/// Distance from `p` to the segment `a`–`b`, points.
pub fn distance_to_segment(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let t = if ab.length_sq() > 0.0 { ((p - a).dot(ab) / ab.length_sq()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).length()
}

/// Why a match has its fate, in words.
fn fate_reason(m: &ViewMatch) -> &'static str {
    match m.fate {
        MatchFate::Kept => "kept: both rules passed and its boxes were paired",
        MatchFate::RejectedLandmark => "rejected: its points lie in different landmarks' Voronoi cells",
        MatchFate::RejectedEpipolar => "rejected: too far from the epipolar line",
        MatchFate::RejectedBoth => "rejected by both the landmark and the epipolar rule",
        MatchFate::RejectedCluster => "rejected: its boxes were not paired by the box clustering",
    }
}

/// The details of match `i` as shown when it is hovered.
pub fn match_details(o: &MatchOutcome, i: usize, names: &[String]) -> Vec<String> {
    let Some(m) = o.pair.matches.get(i) else { return Vec::new() };
    let name = |c: usize| names.get(c).cloned().unwrap_or_else(|| format!("camera {}", c + 1));
    let c = &o.matching;
    let sampson = match (m.sampson_px, c.epipolar_rule) {
        (Some(s), true) => format!("Sampson distance: {s:.2} px (limit {:.2} px)", c.max_sampson_px),
        (Some(s), false) => format!("Sampson distance: {s:.2} px (epipolar rule off)"),
        (None, _) => "Sampson distance: - (the pair is not calibrated)".to_string(),
    };
    vec![
        format!("match {} of {}", i + 1, o.pair.matches.len()),
        fate_reason(m).to_string(),
        format!("descriptor distance: {:.1}", m.descriptor_distance),
        format!("ratio: {:.3} (test: below {:.2})", m.ratio, c.ratio),
        sampson,
        format!("{}: ({:.1}, {:.1}) px in box {}", name(o.camera_a), m.a_px[0], m.a_px[1], m.box_a + 1),
        format!("{}: ({:.1}, {:.1}) px in box {}", name(o.camera_b), m.b_px[0], m.b_px[1], m.box_b + 1),
    ]
}

/// The central view: both frames side by side, matches and keypoints drawn on top; each side
/// zooms and pans; the hovered match shows its details.
pub fn match_view_ui(ui: &mut Ui, state: &mut MatchViewState, names: &[String]) {
    let area = ui.available_rect_before_wrap();
    ui.allocate_rect(area, egui::Sense::hover());
    let painter = ui.painter_at(area);
    painter.rect_filled(area, 0.0, Color32::from_gray(20));
    state.ui_from_image = [None, None];
    let Some(o) = &state.result else {
        state.hovered = None;
        let hint = match (&state.error, state.busy()) {
            (_, true) => "matching ...",
            (Some(_), false) => "matching failed: see the side panel",
            (None, false) => "choose two cameras in the side panel (A and B)",
        };
        painter.text(area.center(), egui::Align2::CENTER_CENTER, hint, egui::FontId::proportional(16.0), Color32::GRAY);
        return;
    };
    let (left, right) = area.shrink(4.0).split_left_right_at_fraction(0.5);
    let sizes = [&o.image_a, &o.image_b].map(|i| i.as_ref().map(|i| Vec2::new(i.size[0] as f32, i.size[1] as f32)));
    let rects = [left.shrink(2.0), right.shrink(2.0)];
    for k in 0..2 {
        let response = ui.interact(rects[k], ui.scope_id().with(("match-side", k)), egui::Sense::click_and_drag());
        let Some(size) = sizes[k] else {
            painter.text(
                rects[k].center(),
                egui::Align2::CENTER_CENTER,
                "no frame",
                egui::FontId::proportional(14.0),
                Color32::GRAY,
            );
            continue;
        };
        let transform = state.transforms[k].get_or_insert_with(|| ViewTransform::fit(size));
        if response.hovered() {
            let factor = wheel_zoom_factor(ui, rects[k].height());
            if let Some(cursor) = response.hover_pos().filter(|_| (factor - 1.0).abs() > 1e-4) {
                transform.zoom_at(rects[k], size, cursor, factor);
            }
        }
        if response.dragged() {
            transform.pan(rects[k], size, response.drag_delta());
        }
        if response.double_clicked() {
            *transform = ViewTransform::fit(size);
        }
        let map = transform.ui_from_image(rects[k], size);
        if let Some(t) = &state.textures[k] {
            ui.painter_at(rects[k]).image(
                t.id(),
                *map.to(),
                Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        if state.show_masks {
            for (origin, size, t) in &state.mask_textures[k] {
                let screen = Rect::from_min_max(map.transform_pos(*origin), map.transform_pos(*origin + *size));
                ui.painter_at(rects[k]).image(
                    t.id(),
                    screen,
                    Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
        }
        state.ui_from_image[k] = Some(map);
    }
    let maps = state.ui_from_image;
    let to_ui = |k: usize, p: [f64; 2]| -> Option<Pos2> {
        let q = maps[k]?.transform_pos(Pos2::new(p[0] as f32, p[1] as f32));
        rects[k].contains(q).then_some(q)
    };
    if state.show_keypoints {
        for (k, kps) in [&o.keypoints_a, &o.keypoints_b].into_iter().enumerate() {
            for p in kps.iter().filter_map(|p| to_ui(k, *p)) {
                painter.circle_filled(p, 1.5, KEYPOINT_COLOR);
            }
        }
    }
    // The lines drawn (both ends in view, fate shown): rejected first, kept on top.
    let mut drawn: Vec<(usize, Pos2, Pos2, Color32)> = Vec::new();
    for (k, (fate, color, _)) in FATES.iter().enumerate().rev() {
        if !state.show[k] {
            continue;
        }
        for (i, m) in o.pair.matches.iter().enumerate().filter(|(_, m)| m.fate == *fate) {
            if let (Some(a), Some(b)) = (to_ui(0, m.a_px), to_ui(1, m.b_px)) {
                painter.line_segment([a, b], Stroke::new(1.0, *color));
                drawn.push((i, a, b, *color));
            }
        }
    }
    let pointer = ui.input(|i| i.pointer.hover_pos()).filter(|p| area.contains(*p));
    let dragging = ui.input(|i| i.pointer.any_down());
    state.hovered = pointer.filter(|_| !dragging).and_then(|p| {
        drawn
            .iter()
            .map(|(i, a, b, _)| (*i, distance_to_segment(p, *a, *b)))
            .filter(|(_, d)| *d <= HOVER_RADIUS)
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(i, _)| i)
    });
    let (Some(i), Some(p)) = (state.hovered, pointer) else { return };
    if let Some((_, a, b, color)) = drawn.iter().find(|d| d.0 == i) {
        painter.line_segment([*a, *b], Stroke::new(4.0, Color32::WHITE));
        painter.line_segment([*a, *b], Stroke::new(2.0, *color));
        painter.circle_stroke(*a, 5.0, Stroke::new(2.0, Color32::WHITE));
        painter.circle_stroke(*b, 5.0, Stroke::new(2.0, Color32::WHITE));
    }
    let lines = match_details(o, i, names);
    egui::Area::new(ui.scope_id().with("match-details"))
        .order(egui::Order::Tooltip)
        .fixed_pos(p + Vec2::new(16.0, 16.0))
        .constrain_to(area)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            egui::Frame::popup(ui.style()).show(ui, |ui| {
                for line in lines {
                    ui.label(line);
                }
            });
        });
}
