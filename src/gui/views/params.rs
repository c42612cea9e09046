//! The parameter panel: edits `project.spec.params` ([`EngineConfig`]). Each config section is
//! one small function listed in [`SECTIONS`]; adding a section means writing its function and
//! adding one line there. Every field shows its unit and, on hover, what it does.

use crate::config::{CalibrationConfig, EngineConfig, TriangulationConfig};
use egui::emath::Numeric;
use egui::Ui;
use std::ops::RangeInclusive;

/// One section of the panel.
pub struct Section {
    pub title: &'static str,
    /// Draws the section's fields; returns whether one changed.
    pub fields: fn(&mut Ui, &mut EngineConfig) -> bool,
    /// Resets the section to its defaults.
    pub reset: fn(&mut EngineConfig),
}

/// The panel's sections, in order.
pub const SECTIONS: &[Section] = &[
    Section { title: "Calibration", fields: calibration_ui, reset: |c| c.calibration = CalibrationConfig::default() },
    Section {
        title: "Triangulation",
        fields: triangulation_ui,
        reset: |c| c.triangulation = TriangulationConfig::default(),
    },
];

/// A numeric field: label (help on hover), value with unit.
pub fn number<T: Numeric>(
    ui: &mut Ui,
    label: &str,
    value: &mut T,
    range: RangeInclusive<T>,
    unit: &str,
    help: &str,
) -> bool {
    ui.label(label).on_hover_text(help);
    let suffix = if unit.is_empty() { String::new() } else { format!(" {unit}") };
    let changed = ui.add(egui::DragValue::new(value).range(range).suffix(suffix)).on_hover_text(help).changed();
    ui.end_row();
    changed
}

/// A yes/no field.
pub fn flag(ui: &mut Ui, label: &str, value: &mut bool, help: &str) -> bool {
    let changed = ui.checkbox(value, label).on_hover_text(help).changed();
    ui.label("");
    ui.end_row();
    changed
}

fn calibration_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let c = &mut config.calibration;
    let mut changed = false;
    changed |= number(
        ui,
        "sub-pixel window (half side)",
        &mut c.subpix_half_window_px,
        1..=50,
        "px",
        "cornerSubPix search window: half its side (11 gives 23x23, as OpenCV's sample)",
    );
    changed |= number(
        ui,
        "sub-pixel iterations",
        &mut c.subpix_max_iterations,
        1..=1000,
        "",
        "cornerSubPix stops after this many iterations",
    );
    changed |= number(
        ui,
        "sub-pixel epsilon",
        &mut c.subpix_epsilon_px,
        1e-6..=1.0,
        "px",
        "cornerSubPix stops when a corner moves less than this",
    );
    changed |= number(
        ui,
        "video frames at most",
        &mut c.video_max_frames,
        3..=500,
        "",
        "chessboard from a video: use at most this many frames spread over the segment",
    );
    changed |= number(
        ui,
        "flag residuals above",
        &mut c.pnp_flag_residual_px,
        0.1..=1000.0,
        "px",
        "PnP: points whose residual exceeds this are shown in red",
    );
    changed |= flag(ui, "refine intrinsics", &mut c.refine_intrinsics, "bundle adjustment also refines fx, fy, cx, cy");
    changed |= number(
        ui,
        "bundle adjustment iterations",
        &mut c.ba_max_iterations,
        1..=10000,
        "",
        "Levenberg-Marquardt iterations at most",
    );
    changed
}

fn triangulation_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let t = &mut config.triangulation;
    let mut changed = false;
    changed |= flag(ui, "refine (LM)", &mut t.refine, "refine the DLT point by minimising the reprojection error");
    changed |= number(
        ui,
        "max view residual",
        &mut t.max_view_residual_px,
        0.1..=1000.0,
        "px",
        "a view whose residual exceeds this is dropped (worst first) while two views remain",
    );
    changed |= number(
        ui,
        "min ray angle",
        &mut t.min_ray_angle_deg,
        0.0..=90.0,
        "deg",
        "points whose rays meet at a smaller angle are rejected as ill-conditioned",
    );
    changed
}

/// Draws every section into `ui`, editing `params`; returns whether anything changed.
pub fn params_ui(ui: &mut Ui, params: &mut EngineConfig) -> bool {
    let mut changed = false;
    ui.heading("Parameters");
    ui.label("Saved with the project (project.toml [params]). Hover a name for what it does.");
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        for section in SECTIONS {
            egui::CollapsingHeader::new(section.title).default_open(true).show(ui, |ui| {
                egui::Grid::new(section.title).num_columns(2).show(ui, |ui| {
                    changed |= (section.fields)(ui, params);
                });
                if ui.small_button("Reset to defaults").clicked() {
                    (section.reset)(params);
                    changed = true;
                }
            });
        }
    });
    changed
}
