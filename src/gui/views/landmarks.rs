//! The landmark list: the project's global landmark names (add, rename, delete), which one a
//! click places, and per view whether each landmark is placed, skipped (not visible there, the
//! paper's 'x') or still missing.

use crate::project::{ImagePoint, ImagePoints};
use egui::{Color32, RichText, Ui};

/// What the list shows.
pub struct LandmarkList<'a> {
    pub names: &'a [String],
    pub points: &'a ImagePoints,
    pub cameras: &'a [String],
    pub selected: Option<&'a str>,
    /// The view keys act on (hovered or focused).
    pub active_camera: Option<&'a str>,
}

/// The list's own widgets' state (not persisted).
#[derive(Debug, Clone, Default)]
pub struct LandmarkPanelState {
    pub new_name: String,
    /// (old name, name being typed)
    pub rename: Option<(String, String)>,
    pub error: Option<String>,
    /// The selection the list last scrolled to (a new selection is scrolled into view).
    pub scrolled_to: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum LandmarkAction {
    Select(String),
    Add(String),
    Rename {
        old: String,
        new: String,
    },
    Delete(String),
    /// Mark the selected landmark as not visible in the active view.
    SkipActive,
    /// Remove the selected landmark from the active view.
    DeleteActive,
}

/// How a point stands in one view, as a short cell text and colour.
pub fn point_cell(p: Option<ImagePoint>) -> (&'static str, Color32, &'static str) {
    match p {
        Some(ImagePoint::Placed { .. }) => ("ok", Color32::from_rgb(110, 220, 110), "placed"),
        Some(ImagePoint::Skipped) => ("x", Color32::GRAY, "skipped: not visible in this view"),
        None => ("-", Color32::from_rgb(230, 160, 60), "not placed yet"),
    }
}

/// Widest a name column gets, points (longer names are cut, shown whole on hover).
pub const NAME_COLUMN_MAX_WIDTH: f32 = 170.0;

/// A selectable name in a list, cut to the column width.
pub fn name_cell(ui: &mut Ui, selected: bool, name: &str) -> egui::Response {
    ui.scope(|ui| {
        ui.set_max_width(NAME_COLUMN_MAX_WIDTH);
        ui.add(egui::Button::selectable(selected, name).truncate())
    })
    .inner
    .on_hover_text(name)
}

/// Short column title of camera `i` (full name on hover).
pub fn camera_column(i: usize, name: &str) -> String {
    if name.len() <= 4 {
        name.to_string()
    } else {
        format!("{}", i + 1)
    }
}

pub fn landmarks_panel_ui(ui: &mut Ui, list: &LandmarkList<'_>, panel: &mut LandmarkPanelState) -> Vec<LandmarkAction> {
    let mut actions = Vec::new();
    ui.heading("Landmarks");
    ui.label("Select a name, then click its position in each view. Drag a point to move it.");
    ui.horizontal(|ui| {
        let edit =
            ui.add(egui::TextEdit::singleline(&mut panel.new_name).hint_text("new landmark name").desired_width(150.0));
        let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if ui.button("Add").on_hover_text("add a landmark name shared by every view").clicked() || enter {
            actions.push(LandmarkAction::Add(panel.new_name.trim().to_string()));
        }
    });
    if let Some(e) = &panel.error {
        ui.colored_label(Color32::LIGHT_RED, e);
    }
    ui.separator();
    if list.names.is_empty() {
        ui.label("No landmark names yet: add the names of physically identifiable points (e.g. left-bottom1).");
        return actions;
    }
    egui::ScrollArea::vertical().max_height(ui.available_height() - 150.0).auto_shrink([false, true]).show(ui, |ui| {
        egui::Grid::new("landmark-grid").striped(true).num_columns(list.cameras.len() + 1).show(ui, |ui| {
            ui.label(RichText::new("name").strong());
            for (i, cam) in list.cameras.iter().enumerate() {
                let title = RichText::new(camera_column(i, cam)).strong();
                let title = if list.active_camera == Some(cam.as_str()) { title.underline() } else { title };
                ui.label(title).on_hover_text(cam);
            }
            ui.end_row();
            for name in list.names {
                let selected = list.selected == Some(name.as_str());
                let cell = name_cell(ui, selected, name);
                if selected && panel.scrolled_to.as_deref() != Some(name.as_str()) {
                    cell.scroll_to_me(None);
                    panel.scrolled_to = Some(name.clone());
                }
                if cell.clicked() {
                    actions.push(LandmarkAction::Select(name.clone()));
                }
                for cam in list.cameras {
                    let (text, color, hover) = point_cell(list.points.get(cam, name));
                    ui.label(RichText::new(text).color(color).monospace()).on_hover_text(format!("{cam}: {hover}"));
                }
                ui.end_row();
            }
        });
    });
    ui.separator();
    if let Some(cam) = list.active_camera {
        let placed = list.names.iter().filter(|n| matches!(list.points.get(cam, n), Some(ImagePoint::Placed { .. })));
        let skipped = list.names.iter().filter(|n| list.points.get(cam, n) == Some(ImagePoint::Skipped)).count();
        ui.label(format!("{cam}: {} placed, {skipped} skipped of {}", placed.count(), list.names.len()));
    }
    if let Some(selected) = list.selected {
        ui.horizontal_wrapped(|ui| {
            ui.label(RichText::new(selected).strong());
            if ui.button("Not visible here").on_hover_text("mark as not visible in the active view (X)").clicked() {
                actions.push(LandmarkAction::SkipActive);
            }
            if ui.button("Remove from view").on_hover_text("remove from the active view (Delete)").clicked() {
                actions.push(LandmarkAction::DeleteActive);
            }
        });
        match &mut panel.rename {
            Some((old, new)) if old == selected => {
                let mut done = None;
                ui.horizontal(|ui| {
                    let edit = ui.add(egui::TextEdit::singleline(new).desired_width(150.0));
                    let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                    if ui.button("Apply").clicked() || enter {
                        done = Some(true);
                    }
                    if ui.button("Cancel").clicked() {
                        done = Some(false);
                    }
                });
                if let Some(apply) = done {
                    if apply {
                        actions.push(LandmarkAction::Rename { old: old.clone(), new: new.trim().to_string() });
                    }
                    panel.rename = None;
                }
            }
            _ => {
                ui.horizontal(|ui| {
                    if ui.button("Rename").on_hover_text("rename in every view").clicked() {
                        panel.rename = Some((selected.to_string(), selected.to_string()));
                    }
                    if ui.button("Delete name").on_hover_text("delete the name and its points in every view").clicked()
                    {
                        actions.push(LandmarkAction::Delete(selected.to_string()));
                    }
                });
            }
        }
    }
    ui.separator();
    ui.label(
        RichText::new(
            "Keys: Up/Down select | X not visible in this view | Delete remove | Ctrl+Z undo | wheel zoom | drag empty space to pan | F focus view, Esc grid",
        )
        .small()
        .weak(),
    );
    actions
}
