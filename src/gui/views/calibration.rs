//! Calibration mode's panel: the table of known 3D points (editable, with the enclosure-corner
//! preset), per-view PnP status (solve, RMS), chessboard intrinsics from an image folder or a
//! video segment, multi-view refinement (bundle adjustment), and calibration import/export.
//! Also the geometry the camera views draw for calibration (reprojected wireframe).

use super::landmarks::{camera_column, name_cell, point_cell};
use crate::calib::extrinsics::PoseSolution;
use crate::geometry::Camera;
use crate::gui::worker::{IntrinsicsOutcome, RefineOutcome};
use crate::project::points::ENCLOSURE_DIMENSIONS_M;
use crate::project::{ImagePoints, WorldPoint};
use egui::{Color32, RichText, Ui};
use nalgebra::Point3;
use std::path::PathBuf;

/// A view's PnP solution state.
#[derive(Debug, Clone, Default)]
pub struct SolveStatus {
    /// Re-solve whenever this view's clicks or points change.
    pub live: bool,
    /// Key of the newest request sent.
    pub pending: Option<u64>,
    pub result: Option<Result<PoseSolution, String>>,
}

/// One row of the per-view table.
pub struct ViewRow<'a> {
    pub camera: &'a str,
    pub has_intrinsics: bool,
    /// The camera's focal length (fx), pixels, when it has intrinsics.
    pub focal_px: Option<f64>,
    pub clicks: usize,
    pub status: Option<&'a SolveStatus>,
}

/// The chessboard intrinsics job.
#[derive(Debug, Clone, Default)]
pub enum IntrinsicsStatus {
    #[default]
    Idle,
    Running {
        done: usize,
        total: usize,
    },
    Done(Box<IntrinsicsOutcome>),
    Failed(String),
}

/// The bundle adjustment job.
#[derive(Debug, Clone, Default)]
pub enum RefineStatus {
    #[default]
    Idle,
    Running,
    Done(Box<RefineOutcome>),
    Failed(String),
}

pub struct CalibrationPanelInput<'a> {
    pub world_points: &'a [WorldPoint],
    pub clicks: &'a ImagePoints,
    pub cameras: &'a [String],
    pub selected: Option<&'a str>,
    pub active_camera: Option<&'a str>,
    pub views: Vec<ViewRow<'a>>,
    pub flag_residual_px: f64,
    pub intrinsics: &'a IntrinsicsStatus,
    pub refine: &'a RefineStatus,
    pub current_frame: usize,
}

/// The chessboard form.
#[derive(Debug, Clone, PartialEq)]
pub struct ChessboardForm {
    pub use_video: bool,
    pub folder: Option<PathBuf>,
    /// Camera whose video is searched, and which receives the intrinsics.
    pub camera: String,
    /// Project frames `first..last` (end exclusive) of the camera's video.
    pub first_frame: usize,
    pub last_frame: usize,
    pub cols: usize,
    pub rows: usize,
    pub square_mm: f64,
}

impl Default for ChessboardForm {
    fn default() -> Self {
        Self {
            use_video: false,
            folder: None,
            camera: String::new(),
            first_frame: 0,
            last_frame: 300,
            cols: 9,
            rows: 6,
            square_mm: 25.0,
        }
    }
}

/// The panel's own widgets' state (not persisted).
#[derive(Debug, Clone)]
pub struct CalibrationPanelState {
    pub new_point: WorldPoint,
    pub preset_m: [f64; 3],
    /// Horizontal field of view for a rough intrinsics guess, degrees.
    pub guess_hfov_deg: f64,
    pub board: ChessboardForm,
    pub rename: Option<(String, String)>,
    pub error: Option<String>,
    /// Index of the chessboard view whose corners are shown.
    pub corner_view: Option<usize>,
}

impl Default for CalibrationPanelState {
    fn default() -> Self {
        let (w, l, h) = ENCLOSURE_DIMENSIONS_M;
        Self {
            new_point: WorldPoint { name: String::new(), x_m: 0.0, y_m: 0.0, z_m: 0.0 },
            preset_m: [w, l, h],
            guess_hfov_deg: 90.0,
            board: ChessboardForm::default(),
            rename: None,
            error: None,
            corner_view: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationAction {
    Select(String),
    SetWorldPoints(Vec<WorldPoint>),
    /// Replace the table with the corners of a box (width, length, height, metres).
    Preset([f64; 3]),
    /// Solve one view, or every view with enough clicks.
    Solve(Option<String>),
    GuessIntrinsics {
        camera: String,
        hfov_deg: f64,
    },
    /// Estimate the view's focal length with its pose from its clicks (replaces its intrinsics).
    EstimateFocal(String),
    ChooseChessboardFolder,
    DetectChessboard,
    UseIntrinsics,
    ShowCornerView(usize),
    Refine,
    Import,
    Export,
    SkipActive,
    DeleteActive,
}

fn coordinate(ui: &mut Ui, value: &mut f64) -> bool {
    ui.add(egui::DragValue::new(value).speed(0.005).max_decimals(3).suffix(" m")).changed()
}

pub fn calibration_panel_ui(
    ui: &mut Ui,
    input: &CalibrationPanelInput<'_>,
    panel: &mut CalibrationPanelState,
) -> Vec<CalibrationAction> {
    let mut actions = Vec::new();
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        ui.heading("Calibration");
        ui.label("1. List the known 3D points. 2. Select one and click it in each view. 3. Solve.");
        if let Some(e) = &panel.error {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
        known_points_ui(ui, input, panel, &mut actions);
        ui.separator();
        views_ui(ui, input, panel, &mut actions);
        ui.separator();
        egui::CollapsingHeader::new("Chessboard intrinsics")
            .default_open(false)
            .show(ui, |ui| chessboard_ui(ui, input, panel, &mut actions));
        egui::CollapsingHeader::new("Refine all cameras")
            .default_open(false)
            .show(ui, |ui| refine_ui(ui, input, &mut actions));
        ui.horizontal(|ui| {
            if ui.button("Import calibration...").on_hover_text("JSON, Anipose TOML or OpenCV YAML").clicked() {
                actions.push(CalibrationAction::Import);
            }
            if ui.button("Export calibration...").on_hover_text("format by extension: .json, .toml, .yml").clicked() {
                actions.push(CalibrationAction::Export);
            }
        });
    });
    actions
}

fn known_points_ui(
    ui: &mut Ui,
    input: &CalibrationPanelInput<'_>,
    panel: &mut CalibrationPanelState,
    actions: &mut Vec<CalibrationAction>,
) {
    ui.label(RichText::new("Known 3D points (world frame: floor corner, metres, z up)").strong());
    let mut points = input.world_points.to_vec();
    let mut changed = false;
    let mut delete = None;
    // Long tables scroll on their own so the solve controls stay in view.
    egui::ScrollArea::vertical().id_salt("world-points-scroll").max_height(260.0).show(ui, |ui| {
        egui::Grid::new("world-points").striped(true).show(ui, |ui| {
            ui.label("name");
            ui.label("x");
            ui.label("y");
            ui.label("z");
            for (i, cam) in input.cameras.iter().enumerate() {
                ui.label(camera_column(i, cam)).on_hover_text(cam);
            }
            ui.label("");
            ui.end_row();
            for (row, p) in points.iter_mut().enumerate() {
                let selected = input.selected == Some(p.name.as_str());
                if name_cell(ui, selected, &p.name).clicked() {
                    actions.push(CalibrationAction::Select(p.name.clone()));
                }
                changed |= coordinate(ui, &mut p.x_m);
                changed |= coordinate(ui, &mut p.y_m);
                changed |= coordinate(ui, &mut p.z_m);
                for cam in input.cameras {
                    let (text, color, hover) = point_cell(input.clicks.get(cam, &p.name));
                    ui.label(RichText::new(text).color(color).monospace()).on_hover_text(format!("{cam}: {hover}"));
                }
                if ui.small_button("del").on_hover_text(format!("delete '{}' and its clicks", p.name)).clicked() {
                    delete = Some(row);
                }
                ui.end_row();
            }
        });
    });
    if let Some(row) = delete {
        points.remove(row);
        changed = true;
    }
    if changed {
        actions.push(CalibrationAction::SetWorldPoints(points.clone()));
    }
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut panel.new_point.name).hint_text("point name").desired_width(110.0));
        coordinate(ui, &mut panel.new_point.x_m);
        coordinate(ui, &mut panel.new_point.y_m);
        coordinate(ui, &mut panel.new_point.z_m);
        if ui.button("Add point").clicked() {
            let mut after = input.world_points.to_vec();
            let mut p = panel.new_point.clone();
            p.name = p.name.trim().to_string();
            after.push(p);
            actions.push(CalibrationAction::SetWorldPoints(after));
            panel.new_point.name.clear();
        }
    });
    ui.horizontal(|ui| {
        ui.label("Enclosure width, length, height");
        for v in panel.preset_m.iter_mut() {
            ui.add(egui::DragValue::new(v).speed(0.01).range(0.01..=100.0).suffix(" m"));
        }
    });
    {
        if ui
            .button("Use enclosure corners")
            .on_hover_text("replace the table with the 8 corners of a box with the origin at a floor corner")
            .clicked()
        {
            actions.push(CalibrationAction::Preset(panel.preset_m));
        }
    }
    if let Some(selected) = input.selected {
        ui.horizontal_wrapped(|ui| {
            ui.label(RichText::new(selected).strong());
            if ui.button("Not visible here").on_hover_text("mark as not visible in the active view (X)").clicked() {
                actions.push(CalibrationAction::SkipActive);
            }
            if ui.button("Remove click").on_hover_text("remove the click in the active view (Delete)").clicked() {
                actions.push(CalibrationAction::DeleteActive);
            }
            match &mut panel.rename {
                Some((old, new)) if old == selected => {
                    ui.add(egui::TextEdit::singleline(new).desired_width(110.0));
                    if ui.button("Apply").clicked() {
                        let after = input
                            .world_points
                            .iter()
                            .map(|p| {
                                let mut p = p.clone();
                                if p.name == *old {
                                    p.name = new.trim().to_string();
                                }
                                p
                            })
                            .collect();
                        actions.push(CalibrationAction::SetWorldPoints(after));
                        panel.rename = None;
                    }
                }
                _ => {
                    if ui.button("Rename").clicked() {
                        panel.rename = Some((selected.to_string(), selected.to_string()));
                    }
                }
            }
        });
    }
}

fn views_ui(
    ui: &mut Ui,
    input: &CalibrationPanelInput<'_>,
    panel: &mut CalibrationPanelState,
    actions: &mut Vec<CalibrationAction>,
) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("Camera poses (PnP)").strong());
        if ui
            .button("Solve all")
            .on_hover_text("solve every view with 4 or more clicks; they then update live")
            .clicked()
        {
            actions.push(CalibrationAction::Solve(None));
        }
    });
    egui::Grid::new("view-solve").striped(true).show(ui, |ui| {
        ui.label("camera");
        ui.label("clicks");
        ui.label("focal");
        ui.label("RMS");
        ui.label("");
        ui.label("");
        ui.end_row();
        for row in &input.views {
            ui.label(row.camera);
            ui.label(row.clicks.to_string());
            match row.focal_px {
                Some(f) => ui.label(format!("{f:.0} px")).on_hover_text(format!("{}'s focal length fx", row.camera)),
                None => ui.label("-"),
            };
            match row.status.and_then(|s| s.result.as_ref()) {
                Some(Ok(sol)) => {
                    let color =
                        if sol.rms_px > input.flag_residual_px { Color32::LIGHT_RED } else { Color32::LIGHT_GREEN };
                    ui.colored_label(color, format!("{:.2} px", sol.rms_px));
                }
                Some(Err(e)) => {
                    ui.colored_label(Color32::LIGHT_RED, "failed").on_hover_text(e);
                }
                None if !row.has_intrinsics => {
                    ui.colored_label(Color32::from_rgb(230, 160, 60), "no intrinsics").on_hover_text(
                        "calibrate with a chessboard below, import a calibration, or make a rough guess",
                    );
                }
                None => {
                    ui.label("-");
                }
            }
            if row.has_intrinsics {
                let pending = row.status.is_some_and(|s| s.pending.is_some());
                let text = if pending { "solving" } else { "Solve" };
                if ui
                    .add_enabled(row.clicks >= 4, egui::Button::new(text))
                    .on_hover_text(format!("solve {}", row.camera))
                    .clicked()
                {
                    actions.push(CalibrationAction::Solve(Some(row.camera.to_string())));
                }
            } else if ui
                .button("Guess")
                .on_hover_text(format!(
                    "rough intrinsics from a {:.0} deg horizontal field of view, no distortion",
                    panel.guess_hfov_deg
                ))
                .clicked()
            {
                actions.push(CalibrationAction::GuessIntrinsics {
                    camera: row.camera.to_string(),
                    hfov_deg: panel.guess_hfov_deg,
                });
            }
            let enough = row.clicks >= crate::calib::extrinsics::FOCAL_MIN_POINTS;
            if ui
                .add_enabled(enough, egui::Button::new("Focal"))
                .on_hover_text(format!(
                    "estimate {}'s focal length with its pose from its clicks (pinhole, principal point at the \
                     image centre, no distortion; needs {} clicked points; replaces its intrinsics) - for cameras \
                     filmed without a chessboard",
                    row.camera,
                    crate::calib::extrinsics::FOCAL_MIN_POINTS
                ))
                .clicked()
            {
                actions.push(CalibrationAction::EstimateFocal(row.camera.to_string()));
            }
            ui.end_row();
        }
    });
    ui.horizontal(|ui| {
        ui.label("Guess with field of view");
        ui.add(egui::DragValue::new(&mut panel.guess_hfov_deg).range(20.0..=170.0).suffix(" deg"))
            .on_hover_text("horizontal field of view the Guess buttons assume (GoPro wide: about 120 deg)");
    });
    let lacking: Vec<&str> = input.views.iter().filter(|r| !r.has_intrinsics).map(|r| r.camera).collect();
    if !lacking.is_empty() {
        ui.label(
            RichText::new(format!(
                "{} need(s) intrinsics before a pose can be solved: Guess from the field of view, calibrate \
                 with a chessboard (below) or import a calibration.",
                lacking.join(", ")
            ))
            .color(Color32::from_rgb(230, 160, 60)),
        );
    }
    if let Some(cam) = input.active_camera {
        if let Some(Some(Ok(sol))) =
            input.views.iter().find(|r| r.camera == cam).map(|r| r.status.and_then(|s| s.result.as_ref()))
        {
            ui.label(RichText::new(format!("Residuals in {cam}")).strong());
            egui::ScrollArea::vertical().id_salt("residuals").max_height(140.0).show(ui, |ui| {
                egui::Grid::new("residuals").striped(true).show(ui, |ui| {
                    for r in &sol.residuals {
                        ui.label(&r.name);
                        let color =
                            if r.error_px > input.flag_residual_px { Color32::LIGHT_RED } else { Color32::GRAY };
                        ui.colored_label(color, format!("{:.2} px", r.error_px));
                        ui.label(format!("dx {:+.1} dy {:+.1}", r.residual_px[0], r.residual_px[1]));
                        ui.end_row();
                    }
                });
            });
        }
    }
}

fn chessboard_ui(
    ui: &mut Ui,
    input: &CalibrationPanelInput<'_>,
    panel: &mut CalibrationPanelState,
    actions: &mut Vec<CalibrationAction>,
) {
    let form = &mut panel.board;
    if form.camera.is_empty() || !input.cameras.contains(&form.camera) {
        form.camera = input.active_camera.or(input.cameras.first().map(String::as_str)).unwrap_or("").to_string();
    }
    egui::ComboBox::from_label("camera").selected_text(form.camera.clone()).show_ui(ui, |ui| {
        for cam in input.cameras {
            ui.selectable_value(&mut form.camera, cam.clone(), cam);
        }
    });
    ui.horizontal(|ui| {
        ui.radio_value(&mut form.use_video, false, "Image folder");
        ui.radio_value(&mut form.use_video, true, "Video segment");
    });
    if form.use_video {
        ui.horizontal(|ui| {
            ui.label("frames");
            ui.add(egui::DragValue::new(&mut form.first_frame));
            ui.label("to");
            ui.add(egui::DragValue::new(&mut form.last_frame));
            if ui.small_button("from here").clicked() {
                let len = form.last_frame.saturating_sub(form.first_frame).max(1);
                form.first_frame = input.current_frame;
                form.last_frame = input.current_frame + len;
            }
        });
    } else {
        ui.horizontal(|ui| {
            let text = form.folder.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "no folder".into());
            ui.label(text);
            if ui.button("Choose folder...").clicked() {
                actions.push(CalibrationAction::ChooseChessboardFolder);
            }
        });
    }
    ui.horizontal(|ui| {
        ui.label("inner corners");
        ui.add(egui::DragValue::new(&mut form.cols).range(2..=40));
        ui.label("x");
        ui.add(egui::DragValue::new(&mut form.rows).range(2..=40));
        ui.label("square");
        ui.add(egui::DragValue::new(&mut form.square_mm).range(1.0..=500.0).suffix(" mm"));
    });
    let running = matches!(input.intrinsics, IntrinsicsStatus::Running { .. });
    let ready = form.use_video || form.folder.is_some();
    if ui.add_enabled(ready && !running, egui::Button::new("Detect board and calibrate")).clicked() {
        actions.push(CalibrationAction::DetectChessboard);
    }
    match input.intrinsics {
        IntrinsicsStatus::Idle => {}
        IntrinsicsStatus::Running { done, total } => {
            let f = if *total > 0 { *done as f32 / *total as f32 } else { 0.0 };
            ui.add(egui::ProgressBar::new(f).text(format!("looking for the board {done}/{total}")));
        }
        IntrinsicsStatus::Failed(e) => {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
        IntrinsicsStatus::Done(o) => {
            let r = &o.result;
            ui.label(format!(
                "RMS {:.3} px   fx {:.1}  fy {:.1}  cx {:.1}  cy {:.1}",
                r.rms_px, r.k[0][0], r.k[1][1], r.k[0][2], r.k[1][2]
            ));
            ui.label(format!("dist {:?}", r.dist.iter().map(|d| (d * 1e4).round() / 1e4).collect::<Vec<_>>()));
            ui.label(format!("board found in {} views, not in {}", r.views_used.len(), r.views_rejected.len()));
            egui::ScrollArea::vertical().id_salt("board-views").max_height(120.0).show(ui, |ui| {
                for (i, (label, e)) in r.views_used.iter().zip(&r.per_view_rms_px).enumerate() {
                    let selected = panel.corner_view == Some(i);
                    if ui
                        .selectable_label(selected, format!("{label}  {e:.3} px"))
                        .on_hover_text("show its corners")
                        .clicked()
                    {
                        panel.corner_view = Some(i);
                        actions.push(CalibrationAction::ShowCornerView(i));
                    }
                }
            });
            if ui
                .button(format!("Use for {}", o.camera))
                .on_hover_text("store K and distortion, keep the pose")
                .clicked()
            {
                actions.push(CalibrationAction::UseIntrinsics);
            }
        }
    }
}

fn refine_ui(ui: &mut Ui, input: &CalibrationPanelInput<'_>, actions: &mut Vec<CalibrationAction>) {
    ui.label("Bundle adjustment of every camera's pose from the calibration clicks and the landmarks seen in two or more views.");
    let running = matches!(input.refine, RefineStatus::Running);
    if ui.add_enabled(!running, egui::Button::new(if running { "Refining..." } else { "Refine" })).clicked() {
        actions.push(CalibrationAction::Refine);
    }
    match input.refine {
        RefineStatus::Done(o) => {
            ui.label(format!("RMS {:.3} px -> {:.3} px", o.report.rms_before_px, o.report.rms_after_px));
            for (cam, rms) in &o.report.per_camera_rms_after_px {
                ui.label(format!("  {cam}: {rms:.3} px"));
            }
            if !o.report.unused.is_empty() {
                ui.label(format!("not used (one view only): {}", o.report.unused.join(", ")));
            }
        }
        RefineStatus::Failed(e) => {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
        _ => {}
    }
}

/// Whether a camera has a pose (not the default at the world origin).
pub fn is_posed(camera: &Camera) -> bool {
    camera.tvec.norm() > 0.0 || camera.rvec.norm() > 0.0
}

/// Where `camera` sees a world point, if the lens model describes it faithfully there: in front
/// of the camera, within the image (with a margin of `margin` × its size), and where the radial
/// distortion still grows with the angle (beyond that a polynomial lens model folds back and
/// would draw points that are not in view).
pub fn project_in_view(camera: &Camera, point_in_world: &Point3<f64>, margin: f64) -> Option<[f64; 2]> {
    let pc = camera.point_in_camera(point_in_world);
    if pc.z <= 1e-9 {
        return None;
    }
    let xn = nalgebra::Vector2::new(pc.x / pc.z, pc.y / pc.z);
    let mut last = 0.0;
    for k in 1..=16 {
        let r = camera.distort(&(xn * (k as f64 / 16.0))).norm();
        if r <= last {
            return None;
        }
        last = r;
    }
    let q = camera.pixel_from_normalized(&xn);
    let (w, h) = (camera.width as f64, camera.height as f64);
    let inside = q.x >= -margin * w && q.x <= (1.0 + margin) * w && q.y >= -margin * h && q.y <= (1.0 + margin) * h;
    inside.then_some([q.x, q.y])
}

/// The 12 edges of the axis-aligned box around `points`, projected by `camera` as polylines
/// (sampled so lens distortion bends them; cut where they leave the camera's view).
pub fn wireframe_px(camera: &Camera, points: &[WorldPoint]) -> Vec<Vec<[f64; 2]>> {
    if points.len() < 2 {
        return Vec::new();
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for (k, v) in [p.x_m, p.y_m, p.z_m].into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    let corner = |i: usize| {
        Point3::new(
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        )
    };
    let mut lines = Vec::new();
    for a in 0..8usize {
        for bit in [1usize, 2, 4] {
            if a & bit != 0 {
                continue;
            }
            let (pa, pb) = (corner(a), corner(a | bit));
            if (pb - pa).norm() < 1e-12 {
                continue;
            }
            let mut current: Vec<[f64; 2]> = Vec::new();
            const STEPS: usize = 48;
            for s in 0..=STEPS {
                let p = pa + (pb - pa) * (s as f64 / STEPS as f64);
                match project_in_view(camera, &p, 0.05) {
                    Some(q) => current.push(q),
                    None => {
                        if current.len() >= 2 {
                            lines.push(std::mem::take(&mut current));
                        }
                        current.clear();
                    }
                }
            }
            if current.len() >= 2 {
                lines.push(current);
            }
        }
    }
    lines
}
