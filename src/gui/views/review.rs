//! ID-switch review: the run's ID-switch review events worst first (candidates about the same
//! tracks within a second, `track::switches`; selecting one jumps to its worst candidate's frame
//! and selects its tracks), the correction actions with their keyboard shortcuts, the
//! corrections made so far, and the swimlane timeline of tracks (one lane per track, candidate
//! marks, the time cursor; a click selects a track and jumps to that frame).

use crate::gui::runs::TrackSeries;
use crate::gui::views::tracks3d::track_color;
use crate::track::corrections::Correction;
use crate::track::switches::ReviewEvent;
use crate::track::{IdSwitchCandidate, SwitchKind};
use egui::{Color32, Pos2, Rect, RichText, Sense, Stroke, Vec2};
use std::collections::BTreeSet;

/// The review's keyboard shortcuts (key, what it does), shown in tooltips and the help panel.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("N / P", "next / previous ID-switch review event not yet reviewed (jumps to its frame, selects its tracks)"),
    ("R", "mark the current review event reviewed (or not reviewed again)"),
    ("S", "swap the two selected tracks' identities from this frame on"),
    ("M", "merge the two selected tracks (the higher id into the lower)"),
    ("K", "split the selected track here: from this frame on it is a new track"),
    ("B", "mark the start of a segment to delete (at this frame)"),
    ("D", "delete the selected track from the mark to this frame"),
    ("Left / Right", "previous / next frame"),
    ("Home / End", "first / last frame"),
    ("Space", "play / pause"),
    ("Ctrl+Z / Ctrl+Shift+Z", "undo / redo a correction"),
    ("Ctrl+S", "save the project (and the corrections with their run)"),
    ("Shift+click", "add a track to the selection (3D view, lanes)"),
    ("H", "show / hide this help"),
];

/// The shortcut of an action, for its tooltip.
pub fn shortcut(key: &str) -> String {
    SHORTCUTS.iter().find(|(k, _)| *k == key).map(|(k, what)| format!("{what} ({k})")).unwrap_or_default()
}

#[derive(Debug, Clone, PartialEq)]
pub enum ReviewAction {
    /// Jump to the review event with this index in the list.
    Jump(usize),
    Swap,
    Merge,
    Split,
    MarkSegmentStart,
    DeleteSegment,
    Export,
    ToggleHelp,
    /// Mark the current review event reviewed, or not reviewed again.
    ToggleReviewed,
    /// Show only some of the events (the list, and N / P).
    SetFilter(ReviewFilter),
}

/// Which review events the list shows: those with a candidate of one kind, and whether the ones
/// marked reviewed are left out. N / P step through the events of the chosen kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReviewFilter {
    /// Only events with a candidate of this kind (`None`: every event).
    pub kind: Option<SwitchKind>,
    /// Leave the events marked reviewed out of the list.
    pub hide_reviewed: bool,
}

impl ReviewFilter {
    /// Whether an event of these kinds is of the chosen kind.
    pub fn kind_matches(&self, e: &ReviewEvent) -> bool {
        self.kind.is_none_or(|k| e.kinds.contains(&k))
    }

    /// Whether the list shows the event.
    pub fn shows(&self, e: &ReviewEvent, reviewed: bool) -> bool {
        self.kind_matches(e) && !(self.hide_reviewed && reviewed)
    }

    /// The indices of the events of the chosen kind (reviewed or not), in list order.
    pub fn of_kind(&self, events: &[ReviewEvent]) -> Vec<usize> {
        (0..events.len()).filter(|&i| self.kind_matches(&events[i])).collect()
    }

    pub fn is_active(&self) -> bool {
        *self != Self::default()
    }
}

pub struct ReviewInput<'a> {
    /// Review events, worst first.
    pub events: &'a [ReviewEvent],
    /// How many candidates the events hold.
    pub candidates: usize,
    /// The events marked reviewed.
    pub reviewed: Option<&'a std::collections::BTreeSet<crate::track::corrections::ReviewedEvent>>,
    pub current_candidate: Option<usize>,
    pub selected: &'a BTreeSet<u64>,
    pub frame: i64,
    pub segment_start: Option<i64>,
    pub corrections: &'a [Correction],
    pub filter: ReviewFilter,
}

/// Whether the event is marked reviewed.
fn is_reviewed(input: &ReviewInput<'_>, e: &ReviewEvent) -> bool {
    input.reviewed.is_some_and(|r| r.contains(&e.key()))
}

/// The event's row label (as the list shows it; a reviewed one gets "[reviewed] " in front): frame and tracks of its worst candidate, the
/// kinds of its candidates, how many and over which frames when more than one, and its score.
pub fn event_label(e: &ReviewEvent) -> String {
    let tracks = match e.track_b {
        Some(b) => format!("tracks {} / {b}", e.track_a),
        None => format!("track {}", e.track_a),
    };
    let kinds = e.kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(" + ");
    let span = if e.candidates > 1 {
        format!(" ({} candidates, frames {}–{})", e.candidates, e.first_frame, e.last_frame)
    } else {
        String::new()
    };
    format!("frame {}  {tracks}  {kinds}{span}  score {:.2}", e.frame, e.score)
}

pub fn review_panel_ui(ui: &mut egui::Ui, input: &ReviewInput<'_>) -> Vec<ReviewAction> {
    let mut actions = Vec::new();
    ui.horizontal(|ui| {
        ui.heading("Review ID switches");
        if ui.small_button("Help").on_hover_text(shortcut("H")).clicked() {
            actions.push(ReviewAction::ToggleHelp);
        }
    });
    let shown = if input.filter.is_active() {
        let k = input.events.iter().filter(|e| input.filter.shows(e, is_reviewed(input, e))).count();
        format!(", {k} shown")
    } else {
        String::new()
    };
    ui.label(
        RichText::new(format!(
            "{} candidates in {} events, worst first; {} reviewed{shown}. Pick one (or press N), check the views and the 3D paths, correct, then mark it reviewed (R).",
            input.candidates,
            input.events.len(),
            input.events.iter().filter(|e| is_reviewed(input, e)).count()
        ))
        .weak(),
    );
    if !input.events.is_empty() {
        filter_ui(ui, input, &mut actions);
    }
    let mut shown = 0;
    egui::ScrollArea::vertical().id_salt("candidates").max_height(180.0).show(ui, |ui| {
        for (i, e) in input.events.iter().enumerate() {
            let reviewed = is_reviewed(input, e);
            if !input.filter.shows(e, reviewed) {
                continue;
            }
            shown += 1;
            let selected = input.current_candidate == Some(i);
            let label = if reviewed { format!("[reviewed] {}", event_label(e)) } else { event_label(e) };
            let response = ui.selectable_label(selected, label).on_hover_text(shortcut("N / P"));
            if selected && response.gained_focus() {
                response.scroll_to_me(None);
            }
            if response.clicked() {
                actions.push(ReviewAction::Jump(i));
            }
        }
        if shown == 0 && !input.events.is_empty() {
            ui.label(RichText::new("no event left to show: change what the list shows above").weak());
        }
    });
    let selected: Vec<u64> = input.selected.iter().copied().collect();
    let sel_text = match selected.as_slice() {
        [] => "no track selected (click one in the 3D view or the lanes)".to_string(),
        [a] => format!("selected: track {a}"),
        many => format!("selected: tracks {}", many.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")),
    };
    ui.label(format!("Frame {}; {sel_text}", input.frame));
    ui.horizontal_wrapped(|ui| {
        let two = selected.len() == 2;
        let one = selected.len() == 1;
        if ui.add_enabled(two, egui::Button::new("Swap from here")).on_hover_text(shortcut("S")).clicked() {
            actions.push(ReviewAction::Swap);
        }
        if ui.add_enabled(two, egui::Button::new("Merge")).on_hover_text(shortcut("M")).clicked() {
            actions.push(ReviewAction::Merge);
        }
        if ui.add_enabled(one, egui::Button::new("Split here")).on_hover_text(shortcut("K")).clicked() {
            actions.push(ReviewAction::Split);
        }
        let current = input.current_candidate.and_then(|i| input.events.get(i));
        let mark = if current.is_some_and(|e| is_reviewed(input, e)) { "Mark not reviewed" } else { "Mark reviewed" };
        if ui.add_enabled(current.is_some(), egui::Button::new(mark)).on_hover_text(shortcut("R")).clicked() {
            actions.push(ReviewAction::ToggleReviewed);
        }
        if ui.button("Mark segment start").on_hover_text(shortcut("B")).clicked() {
            actions.push(ReviewAction::MarkSegmentStart);
        }
        let delete_text = match input.segment_start {
            Some(s) => format!("Delete frames {}..={}", s.min(input.frame), s.max(input.frame)),
            None => "Delete this frame".to_string(),
        };
        if ui.add_enabled(one, egui::Button::new(delete_text)).on_hover_text(shortcut("D")).clicked() {
            actions.push(ReviewAction::DeleteSegment);
        }
    });
    ui.separator();
    ui.horizontal(|ui| {
        ui.strong(format!("Corrections ({})", input.corrections.len()));
        if ui
            .button("Export corrected trajectories")
            .on_hover_text("writes trajectories_corrected.csv in the run folder")
            .clicked()
        {
            actions.push(ReviewAction::Export);
        }
    });
    if input.corrections.is_empty() {
        ui.label(RichText::new("none yet").weak());
    }
    egui::ScrollArea::vertical().id_salt("corrections").max_height(120.0).show(ui, |ui| {
        for c in input.corrections {
            ui.label(c.label());
        }
    });
    actions
}

/// The list's filter: a kind (with how many events have a candidate of it) and "hide reviewed".
fn filter_ui(ui: &mut egui::Ui, input: &ReviewInput<'_>, actions: &mut Vec<ReviewAction>) {
    let mut filter = input.filter;
    let count = |kind: Option<SwitchKind>| ReviewFilter { kind, hide_reviewed: false }.of_kind(input.events).len();
    let name = |kind: Option<SwitchKind>| kind.map_or("every kind", |k| k.name());
    ui.horizontal(|ui| {
        ui.label("Show");
        egui::ComboBox::from_id_salt("review kind filter")
            .selected_text(format!("{} ({})", name(filter.kind), count(filter.kind)))
            .show_ui(ui, |ui| {
                for kind in std::iter::once(None).chain(SwitchKind::ALL.iter().copied().map(Some)) {
                    let n = count(kind);
                    if n > 0 || kind.is_none() || kind == filter.kind {
                        ui.selectable_value(&mut filter.kind, kind, format!("{} ({n})", name(kind)))
                            .on_hover_text(kind.map_or("every review event", |k| k.description()));
                    }
                }
            })
            .response
            .on_hover_text("show only the events with a candidate of one kind; N / P step through those");
        ui.checkbox(&mut filter.hide_reviewed, "hide reviewed");
    });
    if filter != input.filter {
        actions.push(ReviewAction::SetFilter(filter));
    }
}

/// The help panel's content: the shortcuts, and what each kind of candidate means.
pub fn help_ui(ui: &mut egui::Ui) {
    egui::Grid::new("shortcuts").num_columns(2).striped(true).show(ui, |ui| {
        for (key, what) in SHORTCUTS {
            ui.strong(*key);
            ui.label(*what);
            ui.end_row();
        }
    });
    ui.separator();
    ui.strong("Kinds of candidates");
    egui::Grid::new("candidate kinds").num_columns(2).striped(true).show(ui, |ui| {
        for kind in crate::track::SwitchKind::ALL {
            ui.monospace(kind.name());
            ui.label(kind.description());
            ui.end_row();
        }
    });
}

/// A click in the lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneClick {
    pub track_id: u64,
    pub frame: i64,
    /// Shift or Ctrl held: add to the selection.
    pub add: bool,
}

/// Height of one lane, points.
pub const LANE_HEIGHT_PT: f32 = 14.0;
/// Width of the lanes' track-id column, points.
const LANE_LABEL_PT: f32 = 48.0;

/// The swimlane timeline over frames `0..frame_count`.
pub fn swimlanes_ui(
    ui: &mut egui::Ui,
    tracks: &[TrackSeries],
    candidates: &[IdSwitchCandidate],
    frame: i64,
    frame_count: i64,
    selected: &BTreeSet<u64>,
) -> (Option<LaneClick>, Option<Rect>) {
    let mut click = None;
    let mut drawn = None;
    egui::ScrollArea::vertical().id_salt("lanes").auto_shrink([false, false]).show(ui, |ui| {
        let width = ui.available_width();
        let height = LANE_HEIGHT_PT * tracks.len().max(1) as f32;
        let (rect, response) = ui.allocate_exact_size(Vec2::new(width, height), Sense::click());
        drawn = Some(rect);
        let painter = ui.painter_at(rect);
        let n = frame_count.max(1) as f32;
        let lanes = Rect::from_min_max(rect.min + Vec2::new(LANE_LABEL_PT, 0.0), rect.max);
        let x_of = |f: i64| lanes.left() + lanes.width() * (f as f32 + 0.5) / n;
        let frame_of = |x: f32| (((x - lanes.left()) / lanes.width()) * n - 0.5).round() as i64;
        for (k, t) in tracks.iter().enumerate() {
            let y0 = rect.top() + k as f32 * LANE_HEIGHT_PT;
            let lane = Rect::from_min_size(Pos2::new(rect.left(), y0), Vec2::new(width, LANE_HEIGHT_PT));
            let is_selected = selected.contains(&t.track_id);
            if is_selected {
                painter.rect_filled(lane, 0.0, Color32::from_white_alpha(18));
            }
            painter.text(
                Pos2::new(rect.left() + 2.0, y0 + LANE_HEIGHT_PT / 2.0),
                egui::Align2::LEFT_CENTER,
                t.track_id.to_string(),
                egui::FontId::monospace(11.0),
                if is_selected { Color32::WHITE } else { Color32::GRAY },
            );
            // Contiguous runs of frames as bars; coasted points (no views) thinner.
            let color = track_color(t.track_id);
            let mut start: Option<(i64, i64)> = None;
            let mut bars = Vec::new();
            for r in &t.rows {
                start = match start {
                    Some((a, b)) if r.frame == b + 1 => Some((a, r.frame)),
                    Some(seg) => {
                        bars.push(seg);
                        Some((r.frame, r.frame))
                    }
                    None => Some((r.frame, r.frame)),
                };
            }
            bars.extend(start);
            for (a, b) in bars {
                let bar = Rect::from_min_max(
                    Pos2::new(x_of(a) - 0.5, y0 + 3.0),
                    Pos2::new(x_of(b) + 0.5, y0 + LANE_HEIGHT_PT - 3.0),
                );
                painter.rect_filled(bar, 1.0, if is_selected { color } else { color.gamma_multiply(0.6) });
            }
        }
        for c in candidates {
            let x = x_of(c.frame);
            for id in [Some(c.track_a), c.track_b].into_iter().flatten() {
                if let Some(k) = tracks.iter().position(|t| t.track_id == id) {
                    let y0 = rect.top() + k as f32 * LANE_HEIGHT_PT;
                    painter.line_segment(
                        [Pos2::new(x, y0), Pos2::new(x, y0 + LANE_HEIGHT_PT)],
                        Stroke::new(2.0, Color32::from_rgb(255, 80, 80)),
                    );
                }
            }
        }
        let x = x_of(frame);
        painter.line_segment([Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())], Stroke::new(1.0, Color32::WHITE));
        if response.clicked() {
            if let Some(pos) = response.interact_pointer_pos() {
                let k = ((pos.y - rect.top()) / LANE_HEIGHT_PT).floor() as usize;
                if let Some(t) = tracks.get(k) {
                    let add = ui.input(|i| i.modifiers.shift || i.modifiers.command);
                    click =
                        Some(LaneClick { track_id: t.track_id, frame: frame_of(pos.x).clamp(0, frame_count - 1), add });
                }
            }
        }
    });
    (click, drawn)
}

/// Where a track's lane is drawn at `frame` in a lanes rectangle starting at `lanes_rect` (for
/// tests driving clicks).
pub fn lane_pos(lanes_rect: Rect, lane_index: usize, frame: i64, frame_count: i64) -> Pos2 {
    let lanes = Rect::from_min_max(lanes_rect.min + Vec2::new(LANE_LABEL_PT, 0.0), lanes_rect.max);
    let n = frame_count.max(1) as f32;
    Pos2::new(
        lanes.left() + lanes.width() * (frame as f32 + 0.5) / n,
        lanes_rect.top() + (lane_index as f32 + 0.5) * LANE_HEIGHT_PT,
    )
}
