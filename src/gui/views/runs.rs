//! The Run panel: a frame range, Start, a progress bar with ETA and Cancel for a run of the engine
//! in the background, its error if it failed, and the project's past runs to open.

use crate::config::DetectorKind;
use crate::gui::runs::{DetectStatus, LoadedRun, RunEntry, RunStatus};
use egui::{Color32, RichText};
use std::path::PathBuf;

/// What the user set up for the next run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunForm {
    pub first_frame: usize,
    /// Exclusive.
    pub end_frame: usize,
    /// Box centres only: no SIFT, no decoding (as `aviary run --fast`).
    pub fast: bool,
    /// The frame count the range was initialised for (it resets when that changes).
    pub initialised_for: Option<usize>,
    /// Run the whole project as a local batch of overlapping chunks, stitched (as `aviary
    /// batch plan` + `aviary batch local`).
    pub batch: bool,
    /// Batch: seconds of video per chunk.
    pub chunk_secs: f64,
    /// Batch: seconds two neighbouring chunks share.
    pub overlap_secs: f64,
    /// The detector "Detect boxes" runs (`None`: the project's, background subtraction when
    /// the project imports its boxes).
    pub detector: Option<DetectorKind>,
    /// The camera "Import boxes..." imports for (`None`: the first camera).
    pub import_camera: Option<String>,
}

impl Default for RunForm {
    fn default() -> Self {
        Self {
            first_frame: 0,
            end_frame: 0,
            fast: false,
            initialised_for: None,
            batch: false,
            chunk_secs: 60.0,
            overlap_secs: 4.0,
            detector: None,
            import_camera: None,
        }
    }
}

pub struct RunPanelInput<'a> {
    pub status: &'a RunStatus,
    pub runs: &'a [RunEntry],
    pub loaded: Option<&'a LoadedRun>,
    /// Synchronized frames of the project (`0` while the sources open).
    pub frame_count: usize,
    pub current_frame: usize,
    pub dirty: bool,
    /// The project's cameras (their `in_runs` flags are what the Cameras row edits).
    pub cameras: &'a [crate::project::CameraSpec],
    /// Cameras without a solved pose (a run needs every camera it uses calibrated).
    pub uncalibrated: Vec<String>,
    /// Cameras without any detector boxes loaded (a run needs boxes from every camera it uses).
    pub without_boxes: Vec<String>,
    pub detect: &'a DetectStatus,
    /// The project's `[detector] kind`.
    pub project_detector: DetectorKind,
    /// The project's ONNX model (`[detector.onnx] model`), when it names one.
    pub onnx_model: Option<&'a str>,
    /// Boxes loaded per camera (project order).
    pub box_counts: Vec<usize>,
    /// Whether the project has a roster (`birds.csv`) to read leg bands for.
    pub has_roster: bool,
    /// Leg bands being read: the camera, frames done and in all.
    pub bands_job: Option<(&'a str, usize, usize)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum RunAction {
    Start,
    Cancel,
    Open(PathBuf),
    Refresh,
    /// The cameras with their new `in_runs` flags (an undoable project edit).
    SetCameras(Vec<crate::project::CameraSpec>),
    /// Detect boxes in these cameras (every frame of each) with this detector.
    Detect {
        cameras: Vec<String>,
        kind: DetectorKind,
    },
    CancelDetect,
    /// Read the leg bands in the boxes of every camera with detections.
    ReadBands,
    CancelBands,
    /// Import another tool's boxes for this camera (a file dialog picks the file).
    ImportBoxes(String),
}

/// The "Leg bands" row: read the bands in the boxes (what a run names its tracks by), with
/// progress and Cancel while it reads.
fn bands_ui(ui: &mut egui::Ui, input: &RunPanelInput<'_>, actions: &mut Vec<RunAction>) {
    ui.horizontal(|ui| {
        ui.label("Leg bands");
        if let Some((camera, done, total)) = input.bands_job {
            let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
            ui.add(
                egui::ProgressBar::new(fraction).desired_width(140.0).text(format!("{camera} {done}/{total} frames")),
            );
            if ui.small_button("Cancel reading").on_hover_text("stop; the cameras read before are kept").clicked() {
                actions.push(RunAction::CancelBands);
            }
        } else if !input.has_roster {
            ui.label(
                RichText::new("add birds.csv (bird_id,band_left,band_right) to name tracks by their bands").weak(),
            );
        } else {
            let any_boxes = input.box_counts.iter().any(|&n| n > 0);
            let busy = input.status.is_running() || input.detect.is_running();
            let hover = if any_boxes {
                "read the band colours in every box of each camera with boxes (the video is decoded on a \
                 worker thread) and save them as detections/<camera>_bands.csv; the next run names its \
                 tracks after the roster's birds"
            } else {
                "detect or import boxes first: the bands are read inside them"
            };
            if ui.add_enabled(any_boxes && !busy, egui::Button::new("Read leg bands")).on_hover_text(hover).clicked() {
                actions.push(RunAction::ReadBands);
            }
        }
    });
}

/// The detector's name in the panel.
fn detector_label(kind: DetectorKind, model: Option<&str>) -> String {
    match kind {
        DetectorKind::Onnx => format!("ONNX model ({})", model.unwrap_or("none set")),
        DetectorKind::Bgsub | DetectorKind::Csv => "Background subtraction".into(),
    }
}

/// The "Detect boxes" row: the detector, the button for the cameras of the run that have no
/// boxes (and those of a cancelled detection), its progress and Cancel, and what it did.
fn detect_ui(ui: &mut egui::Ui, input: &RunPanelInput<'_>, form: &mut RunForm, actions: &mut Vec<RunAction>) {
    let mut kind = form.detector.unwrap_or(match input.project_detector {
        DetectorKind::Csv => DetectorKind::Bgsub,
        k => k,
    });
    if kind == DetectorKind::Onnx && input.onnx_model.is_none() {
        kind = DetectorKind::Bgsub;
    }
    let mut to_detect: Vec<String> = input
        .cameras
        .iter()
        .filter(|c| c.in_runs && input.without_boxes.contains(&c.name))
        .map(|c| c.name.clone())
        .collect();
    if let DetectStatus::Cancelled(cameras) = input.detect {
        for c in cameras {
            if !to_detect.contains(c) && input.cameras.iter().any(|k| k.in_runs && &k.name == c) {
                to_detect.push(c.clone());
            }
        }
    }
    let detecting = input.detect.is_running();
    ui.horizontal_wrapped(|ui| {
        let name = ui.label("Boxes");
        ui.add_enabled_ui(!detecting, |ui| {
            let combo = egui::ComboBox::from_id_salt("detector")
                .selected_text(detector_label(kind, input.onnx_model))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut kind, DetectorKind::Bgsub, detector_label(DetectorKind::Bgsub, None))
                        .on_hover_text(
                            "needs no model; finds birds that move (a bird perched for about half the video \
                             is background)",
                        );
                    ui.add_enabled_ui(input.onnx_model.is_some(), |ui| {
                        ui.selectable_value(
                            &mut kind,
                            DetectorKind::Onnx,
                            detector_label(DetectorKind::Onnx, input.onnx_model),
                        )
                        .on_hover_text("the project's YOLO model ([detector.onnx] model in project.toml)")
                        .on_disabled_hover_text("set [detector.onnx] model in project.toml to use a YOLO model");
                    });
                });
            combo.response.labelled_by(name.id);
        });
        let hover = if to_detect.is_empty() {
            "every camera of the run has boxes (aviary detect --force detects again)".to_string()
        } else {
            format!(
                "runs the detector over every frame of {} and saves detections/<camera>.csv (frames already \
                 detected are kept)",
                to_detect.join(", ")
            )
        };
        if ui
            .add_enabled(
                !detecting && !input.status.is_running() && !to_detect.is_empty(),
                egui::Button::new("Detect boxes"),
            )
            .on_hover_text(&hover)
            .on_disabled_hover_text(&hover)
            .clicked()
        {
            actions.push(RunAction::Detect { cameras: to_detect.clone(), kind });
        }
        if detecting
            && ui
                .button("Cancel detection")
                .on_hover_text("stop after the current frame; what is done is kept")
                .clicked()
        {
            actions.push(RunAction::CancelDetect);
        }
    });
    form.detector = Some(kind);
    if !input.cameras.is_empty() {
        let names: Vec<&str> = input.cameras.iter().map(|c| c.name.as_str()).collect();
        let mut camera = form.import_camera.clone().filter(|c| names.contains(&c.as_str())).unwrap_or(names[0].into());
        ui.horizontal_wrapped(|ui| {
            let name = ui.label("Import boxes for");
            let combo = egui::ComboBox::from_id_salt("import-camera").selected_text(&camera).show_ui(ui, |ui| {
                for n in &names {
                    ui.selectable_value(&mut camera, n.to_string(), *n);
                }
            });
            combo.response.labelled_by(name.id);
            let count = names.iter().position(|n| *n == camera).and_then(|i| input.box_counts.get(i)).copied();
            let replaces = match count {
                Some(n) if n > 0 => format!("; replaces its {n} boxes"),
                _ => String::new(),
            };
            if ui
                .add_enabled(!detecting && !input.status.is_running(), egui::Button::new("Import boxes..."))
                .on_hover_text(format!(
                    "another tool's boxes for {camera}: a YOLOv5 detect.py --save-csv file, a MOTChallenge det.txt \
                     or an aviary CSV (the format is read from the file){replaces}"
                ))
                .clicked()
            {
                actions.push(RunAction::ImportBoxes(camera.clone()));
            }
        });
        form.import_camera = Some(camera);
    }
    match input.detect {
        DetectStatus::Idle => {}
        DetectStatus::Running { camera, cameras, frames_done, frames_total, .. } => {
            let fraction = if *frames_total > 0 { *frames_done as f32 / *frames_total as f32 } else { 0.0 };
            let which = cameras.iter().position(|c| c == camera).map(|i| i + 1).unwrap_or(1);
            let text = if *frames_done == 0 {
                format!("{camera}: preparing (camera {which} of {})", cameras.len())
            } else {
                format!("{camera}: {frames_done}/{frames_total} frames (camera {which} of {})", cameras.len())
            };
            ui.add(egui::ProgressBar::new(fraction).text(text));
        }
        DetectStatus::Finished(summaries) => {
            for s in summaries {
                ui.label(format!(
                    "{}: {} boxes in {} frames ({}){}",
                    s.camera,
                    s.boxes,
                    s.frames[1] - s.frames[0],
                    s.detector,
                    if s.replaced_previous { ", replacing its earlier boxes" } else { "" }
                ));
            }
        }
        DetectStatus::Cancelled(_) => {
            ui.label(
                RichText::new("The detection was cancelled; the frames detected so far are kept and Detect boxes goes on from them.")
                    .color(WARNING),
            );
        }
        DetectStatus::Failed(e) => {
            ui.colored_label(Color32::LIGHT_RED, format!("The detection failed: {e}"));
        }
    }
}

/// "1 min 05 s" style.
pub fn format_secs(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    if s >= 60 {
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        format!("{s} s")
    }
}

/// The colour of the panels' warnings (what keeps a run from starting, birds the band reader
/// cannot tell apart).
pub const WARNING: Color32 = Color32::from_rgb(255, 170, 60);

pub fn run_panel_ui(ui: &mut egui::Ui, input: &RunPanelInput<'_>, form: &mut RunForm) -> Vec<RunAction> {
    let mut actions = Vec::new();
    if form.initialised_for != Some(input.frame_count) && input.frame_count > 0 {
        form.first_frame = 0;
        form.end_frame = input.frame_count;
        form.initialised_for = Some(input.frame_count);
    }
    ui.heading("Run the engine");
    ui.label(
        RichText::new("Detections, matching, triangulation and tracking over a frame range; the results open here.")
            .weak(),
    );
    let running = input.status.is_running();
    ui.add_enabled_ui(!running, |ui| {
        egui::Grid::new("run-range").num_columns(2).show(ui, |ui| {
            let max = input.frame_count.max(1);
            ui.label("First frame");
            ui.add(egui::DragValue::new(&mut form.first_frame).range(0..=max - 1))
                .on_hover_text("the run starts at this synchronized frame");
            ui.end_row();
            ui.label("End frame");
            ui.add(egui::DragValue::new(&mut form.end_frame).range(1..=max))
                .on_hover_text("the run stops before this frame");
            ui.end_row();
        });
        form.end_frame = form.end_frame.max(form.first_frame + 1);
        ui.horizontal(|ui| {
            if ui.small_button("All frames").clicked() {
                form.first_frame = 0;
                form.end_frame = input.frame_count.max(1);
            }
            if ui.small_button("From here").on_hover_text("start at the current frame of the scrubber").clicked() {
                form.first_frame = input.current_frame;
                form.end_frame = form.end_frame.max(form.first_frame + 1);
            }
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("Cameras");
            let mut cameras = input.cameras.to_vec();
            let mut changed = false;
            for cam in &mut cameras {
                let calibrated = !input.uncalibrated.contains(&cam.name);
                let hover = if calibrated {
                    format!("use {} in runs (saved in the project)", cam.name)
                } else {
                    format!("use {} in runs: it is not calibrated yet, so a run with it cannot start", cam.name)
                };
                let text = if calibrated { RichText::new(&cam.name) } else { RichText::new(&cam.name).weak() };
                changed |= ui.checkbox(&mut cam.in_runs, text).on_hover_text(hover).changed();
            }
            if changed {
                actions.push(RunAction::SetCameras(cameras));
            }
        });
        ui.checkbox(&mut form.fast, "Box centres only (fast: no SIFT, no video decoding)");
        ui.checkbox(&mut form.batch, "As a batch of chunks (whole project, stitched)").on_hover_text(
            "plans the project in overlapping chunks, runs them one after another and stitches the tracks \
             (aviary batch plan + local); the same plan runs on a Slurm cluster with aviary batch slurm",
        );
        if form.batch {
            egui::Grid::new("batch-chunks").num_columns(2).show(ui, |ui| {
                ui.label("Chunk length");
                ui.add(egui::DragValue::new(&mut form.chunk_secs).range(1.0..=3600.0).suffix(" s"))
                    .on_hover_text("seconds of video per chunk");
                ui.end_row();
                ui.label("Overlap");
                ui.add(egui::DragValue::new(&mut form.overlap_secs).range(0.0..=600.0).suffix(" s"))
                    .on_hover_text("seconds shared by neighbouring chunks, where tracks are linked (4 s or more)");
                ui.end_row();
            });
        }
    });
    let in_run_count = input.cameras.iter().filter(|c| c.in_runs).count();
    ui.horizontal(|ui| {
        let hint = if input.dirty { "saves the project first, then runs on it" } else { "runs on the saved project" };
        let detecting = input.detect.is_running();
        if ui
            .add_enabled(
                !running && !detecting && input.frame_count > 0 && in_run_count >= 2,
                egui::Button::new("Start run"),
            )
            .on_hover_text(hint)
            .clicked()
        {
            actions.push(RunAction::Start);
        }
        if ui.add_enabled(running, egui::Button::new("Cancel")).on_hover_text("stop after the current frame").clicked()
        {
            actions.push(RunAction::Cancel);
        }
    });
    if !running {
        // The cameras of the run that are also in `names`.
        let in_run = |names: &[String]| -> Vec<&str> {
            input.cameras.iter().filter(|c| c.in_runs && names.contains(&c.name)).map(|c| c.name.as_str()).collect()
        };
        let warnings = [
            (
                in_run(&input.uncalibrated),
                "Not calibrated yet: {}. A run needs the pose of every camera it uses: solve them in Calibration mode \
                 (or Project > Import calibration...), or untick them above to run without them.",
            ),
            (
                in_run(&input.without_boxes),
                "No detector boxes yet: {}. A run needs boxes from every camera it uses: Detect boxes below \
                 (or aviary detect), import a CSV, draw them in Annotate mode, or untick them above.",
            ),
        ];
        for (cameras, text) in warnings {
            if !cameras.is_empty() {
                ui.colored_label(WARNING, text.replacen("{}", &cameras.join(", "), 1));
            }
        }
        if in_run_count < 2 {
            ui.colored_label(WARNING, "Tick at least two cameras: 3D points need two views.");
        }
    }
    detect_ui(ui, input, form, &mut actions);
    bands_ui(ui, input, &mut actions);
    match input.status {
        RunStatus::Idle => {}
        RunStatus::Running { frames_done, frames_total, vote_passes, .. } => {
            let fraction = if *frames_total > 0 { *frames_done as f32 / *frames_total as f32 } else { 0.0 };
            let eta = input.status.eta_secs().map(|s| format!(", about {} left", format_secs(s))).unwrap_or_default();
            if let Some((done, passes)) = vote_passes {
                // The passes count the run's frames again: say what the bar counts.
                ui.label(format!(
                    "Identity vote: {done} of {passes} passes done (the bar counts the run's frames and each pass's)."
                ));
            }
            ui.add(egui::ProgressBar::new(fraction).text(format!("{frames_done}/{frames_total} frames{eta}")));
            ui.label(RichText::new("You can keep working while it runs.").weak());
        }
        RunStatus::Finished(dir) => {
            ui.label(format!("Finished: {}", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default()));
        }
        RunStatus::Cancelled => {
            ui.label(RichText::new("The run was cancelled; nothing was written.").color(WARNING));
        }
        RunStatus::Failed(e) => {
            ui.colored_label(Color32::LIGHT_RED, format!("The run failed: {e}"));
        }
    }
    ui.separator();
    ui.horizontal(|ui| {
        ui.strong("Past runs");
        if ui.small_button("Refresh").on_hover_text("list the project's run folders again").clicked() {
            actions.push(RunAction::Refresh);
        }
    });
    if input.runs.is_empty() {
        ui.label(RichText::new("No runs yet.").weak());
    }
    let loaded_dir = input.loaded.map(|r| r.layout.dir.clone());
    egui::ScrollArea::vertical().id_salt("past-runs").max_height(160.0).show(ui, |ui| {
        for run in input.runs {
            let mut text = run.id.clone();
            if let Some([a, b]) = run.frames {
                text.push_str(&format!("  frames {a}..{b}"));
            }
            if let Some(t) = run.tracks {
                text.push_str(&format!("  {t} tracks"));
            }
            if !run.complete {
                text.push_str("  (incomplete)");
            }
            let selected = loaded_dir.as_ref() == Some(&run.dir);
            if ui
                .add_enabled(run.complete, egui::Button::selectable(selected, text))
                .on_hover_text(run.dir.display().to_string())
                .clicked()
            {
                actions.push(RunAction::Open(run.dir.clone()));
            }
        }
    });
    actions
}
