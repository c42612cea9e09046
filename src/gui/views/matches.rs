//! The live match view: two cameras' frames side by side with the engine's putative matches of
//! that pair drawn as lines coloured by fate (kept, rejected by the landmark rule, by the
//! epipolar rule, by both, by the box clustering), keypoints as dots, and the frame's counts.
//! The matching itself runs on the worker's match thread (`worker::compute_matches`); this file
//! only holds the view's state, decides when to ask again, and draws the answer.

use crate::gui::worker::MatchOutcome;
use crate::matching::pair::MatchFate;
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
}

impl Default for MatchViewState {
    fn default() -> Self {
        Self {
            camera_a: None,
            camera_b: None,
            show: [true; 5],
            show_keypoints: true,
            requested: None,
            pending: None,
            next_key: 1,
            waiting: None,
            result: None,
            error: None,
            textures: [None, None],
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
                if ui.selectable_label(*chosen == Some(i), format!("{prefix}: {n}")).clicked() {
                    *chosen = Some(i);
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

/// Where an image of `size` pixels fits in `area`, keeping its aspect.
fn fit(area: Rect, size: Vec2) -> Rect {
    if size.x <= 0.0 || size.y <= 0.0 {
        return area;
    }
    let scale = (area.width() / size.x).min(area.height() / size.y);
    Rect::from_center_size(area.center(), size * scale)
}

/// The central view: both frames side by side, matches and keypoints drawn on top.
pub fn match_view_ui(ui: &mut Ui, state: &MatchViewState) {
    let area = ui.available_rect_before_wrap();
    ui.allocate_rect(area, egui::Sense::hover());
    let painter = ui.painter_at(area);
    painter.rect_filled(area, 0.0, Color32::from_gray(20));
    let Some(o) = &state.result else {
        painter.text(
            area.center(),
            egui::Align2::CENTER_CENTER,
            "choose two cameras in the side panel",
            egui::FontId::proportional(16.0),
            Color32::GRAY,
        );
        return;
    };
    let (left, right) = area.shrink(4.0).split_left_right_at_fraction(0.5);
    let sizes = [&o.image_a, &o.image_b].map(|i| i.as_ref().map(|i| Vec2::new(i.size[0] as f32, i.size[1] as f32)));
    let rects = [left.shrink(2.0), right.shrink(2.0)];
    let mut placed = [None, None];
    for k in 0..2 {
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
        let r = fit(rects[k], size);
        if let Some(t) = &state.textures[k] {
            painter.image(t.id(), r, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
        }
        placed[k] = Some((r, r.width() / size.x));
    }
    let to_ui = |k: usize, p: [f64; 2]| -> Option<Pos2> {
        let (r, scale) = placed[k]?;
        Some(r.min + Vec2::new(p[0] as f32, p[1] as f32) * scale)
    };
    if state.show_keypoints {
        for (k, kps) in [&o.keypoints_a, &o.keypoints_b].into_iter().enumerate() {
            for p in kps.iter().filter_map(|p| to_ui(k, *p)) {
                painter.circle_filled(p, 1.5, KEYPOINT_COLOR);
            }
        }
    }
    // Rejected lines first, kept on top.
    for (k, (fate, color, _)) in FATES.iter().enumerate().rev() {
        if !state.show[k] {
            continue;
        }
        for m in o.pair.matches.iter().filter(|m| m.fate == *fate) {
            if let (Some(a), Some(b)) = (to_ui(0, m.a_px), to_ui(1, m.b_px)) {
                painter.line_segment([a, b], Stroke::new(1.0, *color));
            }
        }
    }
}
