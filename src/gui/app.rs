//! The application window: project bar, camera grid / focused view with landmark overlay, and a
//! frame scrubber. Frames arrive from the worker; a camera keeps showing its previous frame while
//! the next one decodes.

use super::worker::{self, Command, Event, WorkerHandle};
use crate::project::{ImagePoint, ImagePoints, Project};
use crate::video::SourceInfo;
use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};
use std::path::PathBuf;

/// One camera's view state.
struct CameraView {
    name: String,
    info: Option<SourceInfo>,
    texture: Option<egui::TextureHandle>,
    /// The project frame the texture shows.
    shown_frame: Option<usize>,
}

/// The whole app.
pub struct AviaryApp {
    ctx: egui::Context,
    worker: WorkerHandle,
    project: Option<Project>,
    landmarks: ImagePoints,
    cameras: Vec<CameraView>,
    /// Synchronized project frame index.
    pub frame: usize,
    /// The focused camera (single view), or the grid.
    pub focused: Option<usize>,
    pub playing: bool,
    pub show_landmarks: bool,
    requested_frame: Option<usize>,
    /// Messages for the user (errors, problems found when opening).
    pub messages: Vec<String>,
    pub status: String,
}

impl AviaryApp {
    pub fn new(ctx: egui::Context) -> Self {
        let wake_ctx = ctx.clone();
        let worker = worker::spawn(move || wake_ctx.request_repaint());
        Self {
            ctx,
            worker,
            project: None,
            landmarks: ImagePoints::default(),
            cameras: Vec::new(),
            frame: 0,
            focused: None,
            playing: false,
            show_landmarks: true,
            requested_frame: None,
            messages: Vec::new(),
            status: "Open a project folder, or create one with `aviary new`.".into(),
        }
    }

    /// Asks the worker to open a project.
    pub fn open_project(&mut self, path: PathBuf) {
        self.status = format!("opening {} ...", path.display());
        let _ = self.worker.commands.send(Command::OpenProject(path));
    }

    pub fn project(&self) -> Option<&Project> {
        self.project.as_ref()
    }

    /// Number of synchronized frames (the shortest camera after offsets).
    pub fn frame_count(&self) -> usize {
        let Some(p) = &self.project else { return 0 };
        self.cameras
            .iter()
            .zip(&p.spec.cameras)
            .filter_map(|(v, c)| v.info.as_ref().map(|i| (i.frame_count as i64 - c.frame_offset).max(0) as usize))
            .min()
            .unwrap_or(0)
    }

    /// Whether every camera shows the current frame.
    pub fn frames_ready(&self) -> bool {
        !self.cameras.is_empty() && self.cameras.iter().all(|c| c.info.is_none() || c.shown_frame == Some(self.frame))
    }

    fn drain_events(&mut self) {
        while let Ok(event) = self.worker.events.try_recv() {
            match event {
                Event::ProjectOpened { project, sources, landmarks, problems } => {
                    self.status = format!("project '{}' — {} cameras", project.spec.name, project.spec.cameras.len());
                    self.cameras = project
                        .spec
                        .cameras
                        .iter()
                        .zip(sources)
                        .map(|(c, info)| CameraView { name: c.name.clone(), info, texture: None, shown_frame: None })
                        .collect();
                    self.project = Some(*project);
                    self.landmarks = landmarks;
                    self.messages.extend(problems);
                    self.frame = 0;
                    self.requested_frame = None;
                }
                Event::Frame(f) => {
                    if let Some(view) = self.cameras.get_mut(f.camera) {
                        let image =
                            egui::ColorImage::from_rgba_unmultiplied([f.width as usize, f.height as usize], &f.rgba);
                        match &mut view.texture {
                            Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                            None => {
                                view.texture = Some(self.ctx.load_texture(
                                    format!("camera-{}", f.camera),
                                    image,
                                    egui::TextureOptions::LINEAR,
                                ))
                            }
                        }
                        view.shown_frame = Some(f.frame);
                    }
                }
                Event::Error(e) => {
                    self.status = e.clone();
                    self.messages.push(e);
                }
            }
        }
    }

    fn request_frames(&mut self) {
        if self.project.is_none() || self.requested_frame == Some(self.frame) {
            return;
        }
        for (i, view) in self.cameras.iter().enumerate() {
            if view.info.is_some() {
                let _ = self.worker.commands.send(Command::LoadFrame { camera: i, frame: self.frame });
            }
        }
        self.requested_frame = Some(self.frame);
    }

    fn set_frame(&mut self, frame: i64) {
        let n = self.frame_count();
        if n == 0 {
            return;
        }
        self.frame = frame.clamp(0, n as i64 - 1) as usize;
    }

    fn keyboard(&mut self, ui: &egui::Ui) {
        if ui.memory(|m| m.focused().is_some()) {
            return;
        }
        let (left, right, home, end, space, esc) = ui.input(|i| {
            (
                i.key_pressed(egui::Key::ArrowLeft),
                i.key_pressed(egui::Key::ArrowRight),
                i.key_pressed(egui::Key::Home),
                i.key_pressed(egui::Key::End),
                i.key_pressed(egui::Key::Space),
                i.key_pressed(egui::Key::Escape),
            )
        });
        let f = self.frame as i64;
        if left {
            self.set_frame(f - 1);
        }
        if right {
            self.set_frame(f + 1);
        }
        if home {
            self.set_frame(0);
        }
        if end {
            self.set_frame(i64::MAX / 2);
        }
        if space {
            self.playing = !self.playing;
        }
        if esc {
            self.focused = None;
        }
    }

    /// Draws the whole UI into `ui` (called by `App::ui`, and directly by tests).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.drain_events();
        self.keyboard(ui);
        if self.playing && self.frames_ready() {
            let n = self.frame_count();
            if self.frame + 1 < n {
                self.frame += 1;
            } else {
                self.playing = false;
            }
        }
        self.request_frames();

        egui::Panel::top("menu").show(ui, |ui| {
            ui.horizontal(|ui| {
                if ui.button("Open project…").clicked() {
                    if let Some(dir) = rfd::FileDialog::new().set_title("Open an aviary project folder").pick_folder() {
                        self.open_project(dir);
                    } else {
                        self.status = "no folder chosen (if no dialog appeared, install a desktop portal or zenity, or pass the project on the command line)".into();
                    }
                }
                ui.separator();
                ui.checkbox(&mut self.show_landmarks, "Landmarks");
                if self.focused.is_some() && ui.button("Back to grid").clicked() {
                    self.focused = None;
                }
                ui.separator();
                ui.label(&self.status);
            });
        });
        egui::Panel::bottom("scrubber").show(ui, |ui| self.scrubber_ui(ui));
        if !self.messages.is_empty() {
            egui::Panel::right("messages").show(ui, |ui| {
                ui.heading("Messages");
                if ui.button("Clear").clicked() {
                    self.messages.clear();
                }
                egui::ScrollArea::vertical().show(ui, |ui| {
                    for m in &self.messages {
                        ui.label(egui::RichText::new(m).color(Color32::LIGHT_RED));
                    }
                });
            });
        }
        egui::CentralPanel::default().show(ui, |ui| self.cameras_ui(ui));
        if self.playing {
            ui.ctx().request_repaint();
        }
    }

    fn scrubber_ui(&mut self, ui: &mut egui::Ui) {
        let n = self.frame_count();
        ui.horizontal(|ui| {
            let play = if self.playing { "Pause" } else { "Play" };
            if ui.button(play).clicked() {
                self.playing = !self.playing;
            }
            if ui.button("Prev").on_hover_text("previous frame (Left arrow)").clicked() {
                self.set_frame(self.frame as i64 - 1);
            }
            if ui.button("Next").on_hover_text("next frame (Right arrow)").clicked() {
                self.set_frame(self.frame as i64 + 1);
            }
            let mut f = self.frame;
            let max = n.saturating_sub(1);
            ui.add_enabled(n > 0, egui::Slider::new(&mut f, 0..=max).text("frame"));
            if f != self.frame {
                self.frame = f;
            }
            let fps = self.project.as_ref().and_then(|p| p.spec.cameras.first()).map(|c| c.fps).unwrap_or(30.0);
            ui.label(format!("{} / {}   t = {:.2} s", self.frame, n, self.frame as f64 / fps));
        });
    }

    fn cameras_ui(&mut self, ui: &mut egui::Ui) {
        if self.cameras.is_empty() {
            ui.centered_and_justified(|ui| ui.label("No project open."));
            return;
        }
        let avail = ui.available_size();
        let indices: Vec<usize> = match self.focused {
            Some(i) => vec![i],
            None => (0..self.cameras.len()).collect(),
        };
        let n = indices.len();
        let cols = (n as f64).sqrt().ceil() as usize;
        let rows = n.div_ceil(cols);
        let cell = Vec2::new(avail.x / cols as f32, avail.y / rows as f32);
        let origin = ui.min_rect().min;
        for (k, &i) in indices.iter().enumerate() {
            let r = k / cols;
            let c = k % cols;
            let rect = Rect::from_min_size(origin + Vec2::new(c as f32 * cell.x, r as f32 * cell.y), cell).shrink(2.0);
            let response = ui.allocate_rect(rect, Sense::click());
            if response.double_clicked() {
                self.focused = if self.focused.is_some() { None } else { Some(i) };
            }
            self.camera_ui(ui, i, rect);
        }
    }

    fn camera_ui(&self, ui: &egui::Ui, index: usize, rect: Rect) {
        let view = &self.cameras[index];
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(20));
        let Some(info) = &view.info else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                format!("{}: source unavailable", view.name),
                egui::FontId::proportional(14.0),
                Color32::LIGHT_RED,
            );
            return;
        };
        let image_size = Vec2::new(info.width as f32, info.height as f32);
        let scale = (rect.width() / image_size.x).min(rect.height() / image_size.y);
        let shown = Rect::from_center_size(rect.center(), image_size * scale);
        // ui ← image transform.
        let ui_from_image =
            |x: f64, y: f64| Pos2::new(shown.min.x + (x as f32 + 0.5) * scale, shown.min.y + (y as f32 + 0.5) * scale);
        if let Some(t) = &view.texture {
            painter.image(t.id(), shown, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
        }
        if self.show_landmarks {
            if let Some(points) = self.landmarks.by_camera.get(&view.name) {
                for (name, p) in points {
                    if let ImagePoint::Placed { x_px, y_px } = p {
                        let pos = ui_from_image(*x_px, *y_px);
                        painter.circle_stroke(pos, 4.0, Stroke::new(1.5, Color32::YELLOW));
                        if self.focused.is_some() {
                            painter.text(
                                pos + Vec2::new(6.0, -6.0),
                                egui::Align2::LEFT_BOTTOM,
                                name,
                                egui::FontId::proportional(12.0),
                                Color32::YELLOW,
                            );
                        }
                    }
                }
            }
        }
        let label = match view.shown_frame {
            Some(f) if f == self.frame => view.name.clone(),
            Some(f) => format!("{} (showing {f}, decoding...)", view.name),
            None => format!("{} (decoding...)", view.name),
        };
        painter.text(
            rect.left_top() + Vec2::new(6.0, 4.0),
            egui::Align2::LEFT_TOP,
            label,
            egui::FontId::proportional(14.0),
            Color32::WHITE,
        );
    }
}

impl eframe::App for AviaryApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}
