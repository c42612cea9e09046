//! Project mode's panel (cameras: sources, frame offsets for sync, adding and removing) and the
//! welcome screen shown when no project is open (new, open, recent projects).

use crate::project::CameraSpec;
use crate::video::SourceInfo;
use egui::{Color32, RichText, Ui};
use std::path::{Path, PathBuf};

pub struct ProjectPanelInput<'a> {
    pub name: &'a str,
    pub root: &'a Path,
    pub cameras: &'a [CameraSpec],
    /// Per camera: the opened source, its error, or `None` while opening.
    pub sources: Vec<Option<Result<&'a SourceInfo, &'a str>>>,
    /// Per camera: number of detection boxes loaded.
    pub detections: Vec<usize>,
    /// Per camera: the seeking proxy shown instead of its video, if any.
    pub proxies: Vec<Option<&'a Path>>,
    /// Proxies being made: the camera being encoded, frames done and in all.
    pub proxy_job: Option<(&'a str, usize, usize)>,
    /// The View setting: show the ready proxies.
    pub seek_in_proxies: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ProjectAction {
    AddVideo,
    AddFrameFolder,
    SetCameras(Vec<CameraSpec>),
    /// Make the cameras' missing seeking proxies.
    MakeProxies,
    CancelProxies,
    SetSeekInProxies(bool),
}

/// Whether camera `i`'s source is a folder of frames (known once it was opened).
fn frame_folder(input: &ProjectPanelInput<'_>, i: usize) -> bool {
    matches!(input.sources.get(i), Some(Some(Ok(info))) if info.frame_folder)
}

/// Seeking proxies: make them (with progress and Cancel) and choose whether the views show them.
fn proxies_ui(ui: &mut Ui, input: &ProjectPanelInput<'_>, actions: &mut Vec<ProjectAction>) {
    ui.label(RichText::new("Seeking proxies").strong());
    ui.label(
        RichText::new(
            "A copy of each video re-encoded for random access (a keyframe every 8 frames), kept in the project's \
             proxies folder: jumping to a frame costs a fraction of a seek in the camera's own video. The views show \
             it; runs, matches and detection read the original videos. A proxy whose video changed is not used.",
        )
        .small()
        .weak(),
    );
    match input.proxy_job {
        Some((camera, done, total)) => {
            ui.horizontal(|ui| {
                let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
                ui.add(
                    egui::ProgressBar::new(fraction)
                        .desired_width(220.0)
                        .text(format!("{camera}: {done} / {total} frames")),
                );
                if ui.button("Cancel").on_hover_text("stop making proxies").clicked() {
                    actions.push(ProjectAction::CancelProxies);
                }
            });
        }
        None => {
            // Frame folders need none (every frame is its own image).
            let videos: Vec<usize> = (0..input.proxies.len()).filter(|&i| !frame_folder(input, i)).collect();
            let missing = videos.iter().filter(|&&i| input.proxies[i].is_none()).count();
            let hover = if !input.seek_in_proxies {
                "encode the proxies the cameras lack (the views show the videos while the setting below is off)"
                    .to_string()
            } else if missing == 0 {
                "every camera with a video has its proxy".to_string()
            } else {
                format!("encode the proxies the cameras lack ({missing} of {} videos)", videos.len())
            };
            if ui.button("Make seeking proxies").on_hover_text(hover).clicked() {
                actions.push(ProjectAction::MakeProxies);
            }
        }
    }
    let mut show = input.seek_in_proxies;
    if ui.checkbox(&mut show, "Show the proxies in the views").changed() {
        actions.push(ProjectAction::SetSeekInProxies(show));
    }
}

pub fn project_panel_ui(ui: &mut Ui, input: &ProjectPanelInput<'_>) -> Vec<ProjectAction> {
    let mut actions = Vec::new();
    ui.heading(format!("Project {}", input.name));
    ui.label(RichText::new(input.root.display().to_string()).small().weak());
    ui.separator();
    ui.label(RichText::new("Cameras").strong());
    ui.label("Offset: this camera's frame = project frame + offset (to synchronise the videos).");
    let mut cameras = input.cameras.to_vec();
    let mut changed = false;
    let mut remove = None;
    egui::Grid::new("cameras").striped(true).show(ui, |ui| {
        ui.label("name");
        ui.label("offset");
        ui.label("frames");
        ui.label("boxes");
        ui.label("seeks in");
        ui.label("");
        ui.label("");
        ui.end_row();
        for (i, cam) in cameras.iter_mut().enumerate() {
            ui.label(&cam.name).on_hover_text(&cam.source);
            changed |= ui
                .add(egui::DragValue::new(&mut cam.frame_offset).speed(0.2))
                .on_hover_text(format!("frame offset of {}", cam.name))
                .changed();
            match input.sources.get(i).copied().flatten() {
                Some(Ok(info)) => {
                    let text = format!("{}", info.frame_count);
                    let hover =
                        format!("{}x{} px, {:.2} fps, {}", info.width, info.height, info.fps, info.path.display());
                    if info.width != cam.width || info.height != cam.height {
                        ui.colored_label(Color32::LIGHT_RED, text)
                            .on_hover_text(format!("{hover}; project.toml says {}x{}", cam.width, cam.height));
                    } else {
                        ui.label(text).on_hover_text(hover);
                    }
                }
                Some(Err(e)) => {
                    ui.colored_label(Color32::LIGHT_RED, "unavailable").on_hover_text(e);
                }
                None => {
                    ui.label("...");
                }
            }
            ui.label(input.detections.get(i).copied().unwrap_or(0).to_string());
            match input.proxies.get(i).copied().flatten() {
                None if frame_folder(input, i) => {
                    ui.label("images").on_hover_text(format!(
                        "{} is a folder of frames: each frame is its own image, so any frame is read at once (no proxy needed)",
                        cam.name
                    ));
                }
                Some(proxy) => {
                    ui.colored_label(Color32::LIGHT_GREEN, "proxy").on_hover_text(format!(
                        "{} shows its seeking proxy {} (the engine reads the video itself)",
                        cam.name,
                        proxy.display()
                    ));
                }
                None => {
                    ui.label("video").on_hover_text(format!(
                        "{} shows its video itself; a seeking proxy (below) makes its seeks several times faster",
                        cam.name
                    ));
                }
            }
            changed |= ui
                .checkbox(&mut cam.in_runs, "in runs")
                .on_hover_text(format!(
                    "use {} in runs (untick a camera that is not calibrated or has no detections yet)",
                    cam.name
                ))
                .changed();
            if ui.small_button("remove").on_hover_text(format!("remove camera {} from the project", cam.name)).clicked()
            {
                remove = Some(i);
            }
            ui.end_row();
        }
    });
    if let Some(i) = remove {
        cameras.remove(i);
        changed = true;
    }
    if changed {
        actions.push(ProjectAction::SetCameras(cameras));
    }
    ui.horizontal(|ui| {
        if ui.button("Add video...").on_hover_text("add a camera from a video file (MP4, MOV...)").clicked() {
            actions.push(ProjectAction::AddVideo);
        }
        if ui
            .button("Add frame folder...")
            .on_hover_text("add a camera from a folder of numbered JPG/PNG frames")
            .clicked()
        {
            actions.push(ProjectAction::AddFrameFolder);
        }
    });
    ui.separator();
    proxies_ui(ui, input, &mut actions);
    ui.separator();
    ui.label(
        RichText::new(
            "Views: wheel zoom at the cursor, drag to pan, double-click (or F) to focus one view, Esc back to the grid. \
             Modes at the top: Landmarks to click landmarks, Calibration to solve the cameras, Runs & tracks to run the engine and review the trajectories.",
        )
        .small()
        .weak(),
    );
    actions
}

#[derive(Debug, Clone, PartialEq)]
pub enum WelcomeAction {
    New,
    Open,
    OpenRecent(PathBuf),
}

pub fn welcome_ui(ui: &mut Ui, recent: &[PathBuf]) -> Option<WelcomeAction> {
    let mut action = None;
    ui.vertical_centered(|ui| {
        ui.add_space(ui.available_height() * 0.15);
        ui.heading(RichText::new("aviary").size(32.0));
        ui.label("3D trajectories of small birds from synchronized aviary videos");
        ui.add_space(20.0);
        if ui
            .add_sized([240.0, 32.0], egui::Button::new("New project..."))
            .on_hover_text("choose an empty folder")
            .clicked()
        {
            action = Some(WelcomeAction::New);
        }
        if ui
            .add_sized([240.0, 32.0], egui::Button::new("Open project..."))
            .on_hover_text("choose a folder with a project.toml")
            .clicked()
        {
            action = Some(WelcomeAction::Open);
        }
        ui.add_space(20.0);
        if !recent.is_empty() {
            ui.label(RichText::new("Recent projects").strong());
            for p in recent {
                if ui.link(p.display().to_string()).clicked() {
                    action = Some(WelcomeAction::OpenRecent(p.clone()));
                }
            }
        }
        ui.add_space(20.0);
        ui.label(RichText::new("or from a terminal: aviary gui PROJECT_FOLDER").small().weak());
    });
    action
}
