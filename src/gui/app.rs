//! The application: top bar (project menu, modes, undo/redo, overlays), side panel for the mode
//! (project cameras, landmarks, calibration), parameter panel, camera grid or focused view, frame
//! scrubber, and the dialogs (restore autosave, unsaved changes on close). It turns the views'
//! actions into undoable edits and worker jobs, and drains the worker's events each frame.

use super::document::{discard_recovery, Document, Edit, History, PointSet, Recovery};
use super::runs::{DetectStatus, RunStatus};
use super::session::Session;
use super::state::{default_config_dir, Mode, State};
use super::views::annotate::{self, AnnotateAction};
use super::views::calibration::{
    calibration_panel_ui, is_posed, project_in_view, wireframe_px, CalibrationAction, CalibrationPanelInput,
    CalibrationPanelState, IntrinsicsStatus, RefineStatus, ViewRow,
};
use super::views::camera::{
    camera_view_ui, CameraViewAction, CameraViewInput, EditablePoints, Overlays, ViewTransform, VoronoiOverlay,
};
use super::views::landmarks::{landmarks_panel_ui, LandmarkAction, LandmarkList, LandmarkPanelState};
use super::views::matches::{match_panel_ui, match_view_ui, MatchViewState};
use super::views::params::params_ui;
use super::views::project::{project_panel_ui, welcome_ui, ProjectAction, ProjectPanelInput, WelcomeAction};
use super::views::review::{help_ui, review_panel_ui, swimlanes_ui, ReviewAction, ReviewInput};
use super::views::runs::{run_panel_ui, RunAction, RunForm, RunPanelInput};
use super::views::scrubber::{scrubber_ui, ScrubberAction, ScrubberInput, ScrubberState};
use super::worker::{
    ChessboardSource, Event, FrameCommand, IntrinsicsRequest, Job, MatchRequest, RefineRequest, RunEnd, RunRequest,
    Worker,
};
use crate::calib::bundle::Observation;
use crate::calib::intrinsics::Chessboard;
use crate::geometry::Camera;
use crate::project::points::enclosure_corners;
use crate::project::{CameraSpec, ImagePoint};
use crate::track::corrections::{unused_track_id, Correction};
use egui::{Color32, Key, KeyboardShortcut, Modifiers, Pos2, Rect, RichText, Vec2};
use nalgebra::{Matrix3, Point2};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The bottom panel of the tracks view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimelineTab {
    /// Swimlanes of tracks with the ID-switch candidates.
    Lanes,
    /// x/y/z against frame of the selected tracks.
    Plots,
    /// The run's statistics.
    Report,
}

/// Options of a smoke-test run: render, take a screenshot, exit.
#[derive(Debug, Clone, Default)]
pub struct SmokeTest {
    pub screenshot: Option<PathBuf>,
    /// Frames to draw once the project's first frames are shown (or at once without a project).
    pub exit_after_frames: u64,
    /// Play the project through once the frames are shown, then exit.
    pub play: Option<PlaySmoke>,
}

/// A smoke test of playback (`aviary gui --play`).
#[derive(Debug, Clone, Default)]
pub struct PlaySmoke {
    /// Where to write `frame,rss_mib` every [`PLAY_RSS_EVERY`] frames played.
    pub rss_csv: Option<PathBuf>,
}

/// How often a playback smoke test samples resident memory, in project frames shown.
pub const PLAY_RSS_EVERY: usize = 30;

struct SmokeRun {
    options: SmokeTest,
    started: std::time::Instant,
    frames_after_ready: u64,
    shot: Option<crossbeam_channel::Receiver<Arc<egui::ColorImage>>>,
    /// Playback: whether it was started, and (frame, MiB) samples so far.
    play_started: bool,
    play_done: bool,
    rss: Vec<crate::bench::RssSample>,
}

/// How long a smoke test waits for the project's frames before giving up on them.
const SMOKE_READY_TIMEOUT_SECS: u64 = 120;

/// A chessboard image shown with its detected corners.
struct BoardPreview {
    path: PathBuf,
    texture: Option<egui::TextureHandle>,
    corners: Vec<[f64; 2]>,
    error: Option<String>,
}

/// The whole app.
pub struct AviaryApp {
    /// Persisted interface preferences.
    pub state: State,
    config_dir: Option<PathBuf>,
    saved_state: State,
    last_state_save_secs: f64,
    worker: Worker,
    pub session: Option<Session>,
    /// Errors and notices for the user, newest last.
    pub messages: Vec<String>,
    pub status: String,
    /// An autosaved state found when opening; the user is asked whether to restore it.
    pub recovery: Option<Box<Recovery>>,
    close_dialog: bool,
    close_after_save: bool,
    allow_close: bool,
    /// Closing waits for the long jobs asked to stop ("Stop and close").
    close_when_stopped: bool,
    /// The dialog asking whether to stop the long jobs and close.
    jobs_dialog: bool,
    scrubber: ScrubberState,
    landmark_panel: LandmarkPanelState,
    calibration_panel: CalibrationPanelState,
    preview: Option<BoardPreview>,
    /// The Run panel's frame range and options.
    pub run_form: RunForm,
    /// The keyboard-shortcut help window.
    pub show_help: bool,
    /// What the bottom panel of the tracks view shows.
    pub timeline_tab: TimelineTab,
    smoke: Option<SmokeRun>,
    /// The live match view (Matches mode).
    pub match_view: MatchViewState,
    title: String,
    now_secs: f64,
}

fn now_unix_secs() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

fn ago(unix_secs: u64) -> String {
    let d = now_unix_secs().saturating_sub(unix_secs);
    match d {
        0..=59 => format!("{d} s ago"),
        60..=3599 => format!("{} min ago", d / 60),
        3600..=86399 => format!("{} h ago", d / 3600),
        _ => format!("{} days ago", d / 86400),
    }
}

const LANDMARK_COLOR: Color32 = Color32::from_rgb(255, 220, 40);
const CLICK_COLOR: Color32 = Color32::from_rgb(60, 220, 255);

impl AviaryApp {
    /// A new app; `config_dir` holds the persisted preferences (`None`: none are read or written).
    pub fn new(ctx: egui::Context, config_dir: Option<PathBuf>) -> Self {
        let mut messages = Vec::new();
        let state = match config_dir.as_deref().map(State::load) {
            Some(Ok(s)) => s,
            Some(Err(e)) => {
                messages.push(format!("interface settings were reset: {e:#}"));
                State::default()
            }
            None => State::default(),
        };
        let wake = ctx.clone();
        let worker = Worker::spawn(move || wake.request_repaint());
        worker.frames(FrameCommand::Configure {
            cache_bytes: state.frame_cache_mib << 20,
            read_ahead: state.read_ahead_frames,
        });
        Self {
            saved_state: state.clone(),
            state,
            config_dir,
            last_state_save_secs: 0.0,
            worker,
            session: None,
            messages,
            status: "Open or create a project.".into(),
            recovery: None,
            close_dialog: false,
            close_after_save: false,
            allow_close: false,
            close_when_stopped: false,
            jobs_dialog: false,
            scrubber: ScrubberState::default(),
            landmark_panel: LandmarkPanelState::default(),
            calibration_panel: CalibrationPanelState::default(),
            preview: None,
            run_form: RunForm::default(),
            show_help: false,
            timeline_tab: TimelineTab::Lanes,
            smoke: None,
            match_view: MatchViewState::default(),
            title: String::new(),
            now_secs: 0.0,
        }
    }

    /// The app with the user's persisted preferences.
    pub fn with_default_config(ctx: egui::Context) -> Self {
        Self::new(ctx, default_config_dir())
    }

    /// Renders a few frames, optionally takes a screenshot, then closes the window.
    pub fn set_smoke_test(&mut self, options: SmokeTest) {
        self.allow_close = true;
        self.smoke = Some(SmokeRun {
            options,
            started: std::time::Instant::now(),
            frames_after_ready: 0,
            shot: None,
            play_started: false,
            play_done: false,
            rss: Vec::new(),
        });
    }

    // ---- Entry points (also used by tests) ----

    /// Opens a project folder (on the worker); unsaved changes of the open project stay in its
    /// autosave and are offered when it is opened again.
    pub fn open_project(&mut self, path: PathBuf) {
        self.autosave_now();
        self.status = format!("opening {} ...", path.display());
        self.worker.job(Job::Open(path));
    }

    /// Creates a project in `dir` (which must not hold one yet) and opens it.
    pub fn create_project(&mut self, dir: PathBuf, name: &str) {
        self.autosave_now();
        self.status = format!("creating {} ...", dir.display());
        self.worker.job(Job::Create { dir, name: name.to_string() });
    }

    /// Adds a camera from a video file or frame folder (probed on the worker first).
    pub fn add_camera_source(&mut self, path: PathBuf) {
        self.status = format!("opening {} ...", path.display());
        self.worker.job(Job::Probe(path));
    }

    pub fn save(&mut self) {
        if let Some(s) = &mut self.session {
            s.save(&self.worker);
            self.status = "saving ...".into();
        }
    }

    /// Writes the recovery copy now if there are unsaved changes not yet autosaved.
    pub fn autosave_now(&mut self) {
        if let Some(s) = &mut self.session {
            if s.is_dirty() && s.autosaved != s.change {
                s.autosaved = s.change;
                self.worker.job(Job::Autosave { doc: Box::new(s.doc.clone()), serial: s.history.current() });
            }
        }
    }

    pub fn undo(&mut self) {
        let now = self.now_secs;
        if let Some(s) = &mut self.session {
            match s.undo(now) {
                Some(e) => self.status = format!("undid: {}", e.label()),
                None => self.status = "nothing to undo".into(),
            }
        }
    }

    pub fn redo(&mut self) {
        let now = self.now_secs;
        if let Some(s) = &mut self.session {
            match s.redo(now) {
                Some(e) => self.status = format!("redid: {}", e.label()),
                None => self.status = "nothing to redo".into(),
            }
        }
    }

    /// Restores the autosaved state offered on opening.
    pub fn restore_recovery(&mut self) {
        if let (Some(r), Some(s)) = (self.recovery.take(), &mut self.session) {
            let mut restored = Session::new(r.doc, History::unsaved());
            restored.detections = std::mem::take(&mut s.detections);
            restored.runs = std::mem::take(&mut s.runs);
            // The restored state is what the recovery copy holds: no need to write it again.
            restored.change = 1;
            restored.autosaved = 1;
            // Show the run whose identity corrections were restored.
            let corrected = restored.doc.corrections.iter().find(|(_, list)| !list.is_empty()).map(|(d, _)| d.clone());
            *s = restored;
            self.status = "restored the autosaved changes (not saved yet)".into();
            if let Some(dir) = corrected {
                self.open_run(dir);
            }
        }
    }

    /// Discards the autosaved state offered on opening.
    pub fn discard_recovery(&mut self) {
        if let Some(r) = self.recovery.take() {
            self.worker.job(Job::DiscardRecovery(r.doc.project.root.clone()));
        }
    }

    pub fn document(&self) -> Option<&Document> {
        self.session.as_ref().map(|s| &s.doc)
    }

    pub fn project(&self) -> Option<&crate::project::Project> {
        self.document().map(|d| &d.project)
    }

    pub fn is_dirty(&self) -> bool {
        self.session.as_ref().is_some_and(Session::is_dirty)
    }

    pub fn frame(&self) -> usize {
        self.session.as_ref().map(|s| s.frame).unwrap_or(0)
    }

    pub fn frame_count(&self) -> usize {
        self.session.as_ref().map(Session::frame_count).unwrap_or(0)
    }

    pub fn frames_ready(&self) -> bool {
        self.session.as_ref().is_some_and(Session::frames_ready)
    }

    /// Whether background answers (save, solves, jobs) are still awaited.
    pub fn busy(&self) -> bool {
        self.session.as_ref().is_some_and(Session::busy)
    }

    /// Where image pixel (x, y) of a camera was drawn in the last frame.
    pub fn ui_pos_of(&self, camera: usize, x_px: f64, y_px: f64) -> Option<Pos2> {
        let t = self.session.as_ref()?.cameras.get(camera)?.ui_from_image?;
        Some(t.transform_pos(Pos2::new(x_px as f32, y_px as f32)))
    }

    /// The image pixel under a UI position in a camera's last drawn view.
    pub fn image_px_at(&self, camera: usize, pos: Pos2) -> Option<Pos2> {
        let t = self.session.as_ref()?.cameras.get(camera)?.ui_from_image?;
        Some(t.inverse().transform_pos(pos))
    }

    pub fn view_transform(&self, camera: usize) -> Option<ViewTransform> {
        self.session.as_ref()?.cameras.get(camera)?.transform
    }

    /// Shows one camera alone (`None`: the grid).
    pub fn focus(&mut self, camera: Option<usize>) {
        if let Some(s) = &mut self.session {
            s.focused = camera.filter(|c| *c < s.cameras.len());
        }
    }

    fn say(&mut self, message: String) {
        self.status = message.clone();
        self.messages.push(message);
        if self.messages.len() > 50 {
            self.messages.remove(0);
        }
    }

    fn apply(&mut self, edit: Edit) {
        let now = self.now_secs;
        if let Some(s) = &mut self.session {
            if s.apply(edit, now) {
                self.status = s.history.undo_label().unwrap_or_default();
            }
        }
    }

    // ---- Events ----

    fn drain_events(&mut self, ctx: &egui::Context) {
        while let Ok(event) = self.worker.events.try_recv() {
            self.handle_event(ctx, event);
        }
    }

    fn handle_event(&mut self, ctx: &egui::Context, event: Event) {
        let now = self.now_secs;
        match event {
            Event::ProjectLoaded { doc, recovery, detections, problems } => {
                self.status =
                    format!("opened project '{}' ({} cameras)", doc.project.spec.name, doc.project.spec.cameras.len());
                self.state.remember_project(&doc.project.root);
                let mut session = Session::new(*doc, History::new());
                session.detections = detections;
                session.sync_sources(&self.worker, self.state.seek_in_proxies);
                self.worker.job(Job::ListRuns(session.doc.project.layout().runs_dir));
                self.session = Some(session);
                self.run_form = RunForm::default();
                self.recovery = recovery;
                self.preview = None;
                self.calibration_panel = CalibrationPanelState::default();
                self.landmark_panel = LandmarkPanelState::default();
                self.match_view = MatchViewState::default();
                for p in problems {
                    self.say(p);
                }
            }
            Event::SourcesOpened { generation, infos, proxies } => {
                if let Some(s) = &mut self.session {
                    for (name, info) in s.camera_names().iter().zip(&infos) {
                        if let Err(e) = info {
                            self.messages.push(format!("camera {name}: {e}"));
                        }
                    }
                    s.sources_opened(generation, infos, proxies);
                    // Once per project: say which videos could seek faster with a proxy.
                    if !s.proxy_hint_given && self.state.seek_in_proxies {
                        s.proxy_hint_given = true;
                        let lacking: Vec<&str> = s
                            .cameras
                            .iter()
                            .filter(|c| c.proxy.is_none() && c.info().is_some_and(|i| !i.frame_folder))
                            .map(|c| c.name.as_str())
                            .collect();
                        if !lacking.is_empty() {
                            self.status = format!(
                                "{}; {} seek in the video itself: the Project panel's \"Make seeking proxies\" makes jumps several times faster",
                                self.status,
                                lacking.join(", ")
                            );
                        }
                    }
                }
            }
            Event::Frame(f) => {
                let Some(s) = &mut self.session else { return };
                if f.generation != s.generation() {
                    return;
                }
                if let Some(rt) = s.cameras.get_mut(f.camera) {
                    let options = egui::TextureOptions {
                        magnification: egui::TextureFilter::Nearest,
                        ..egui::TextureOptions::LINEAR
                    };
                    match &mut rt.texture {
                        Some(t) => t.set(f.image, options),
                        None => rt.texture = Some(ctx.load_texture(format!("camera-{}", rt.name), f.image, options)),
                    }
                    rt.shown_frame = Some(f.frame);
                    rt.frame_error = None;
                }
            }
            Event::FrameError { generation, camera, frame, message } => {
                let Some(s) = &mut self.session else { return };
                if generation != s.generation() {
                    return;
                }
                if let Some(rt) = s.cameras.get_mut(camera) {
                    rt.frame_error = Some((frame, message));
                }
            }
            Event::Saved { root, serial } => {
                if let Some(s) = &mut self.session {
                    if s.doc.project.root == root {
                        s.saved(serial);
                    }
                }
                self.status = format!("saved {}", root.display());
                if self.close_after_save {
                    // Closes once the long jobs (if any) have stopped.
                    self.stop_jobs();
                    self.close_when_stopped = true;
                }
            }
            Event::Autosaved { .. } => {}
            Event::Probed { path, result } => match result {
                Ok(info) => self.add_probed_camera(&path, &info),
                Err(e) => self.say(format!("cannot add the camera: {e}")),
            },
            Event::PoseSolved { camera, key, result } => {
                if let Some(s) = &mut self.session {
                    s.pose_solved(&camera, key, result, now);
                }
            }
            Event::FocalEstimated { camera, result } => {
                // An answer for a project closed meanwhile (or asked for twice) is dropped.
                let Some(s) = &mut self.session else { return };
                if !s.focal_pending.remove(&camera) {
                    return;
                }
                match result {
                    Ok(b) => {
                        let (cam, estimate) = *b;
                        let edit = s.doc.set_calibration(cam);
                        self.apply(edit);
                        self.say(format!(
                        "{camera}: focal {:.0} ± {:.0} px ({:.1} deg horizontal field of view), RMS {:.2} px over {} points; its pose now follows its clicks",
                        estimate.focal_px,
                        estimate.focal_std_px,
                        estimate.hfov_deg,
                        estimate.pose.rms_px,
                        estimate.pose.residuals.len()
                    ));
                        if let Some(s) = &mut self.session {
                            s.start_live_solve(&camera);
                            s.sync_solves(&self.worker);
                        }
                    }
                    Err(e) => self.say(format!("{camera}: the focal length could not be estimated: {e}")),
                }
            }
            Event::IntrinsicsProgress { done, total } => {
                if let Some(s) = &mut self.session {
                    s.intrinsics = IntrinsicsStatus::Running { done, total };
                }
            }
            Event::IntrinsicsDone(result) => {
                if let Some(s) = &mut self.session {
                    s.intrinsics = match result {
                        Ok(o) => IntrinsicsStatus::Done(o),
                        Err(e) => IntrinsicsStatus::Failed(e),
                    };
                }
            }
            Event::Refined(result) => self.refined(result),
            Event::CalibrationImported { path, result } => match result {
                Ok(set) => self.import_calibration(&path, set),
                Err(e) => self.say(format!("import failed: {e}")),
            },
            Event::ImageLoaded { path, result } => {
                if let Some(p) = &mut self.preview {
                    if p.path == path {
                        match result {
                            Ok(image) => {
                                p.texture = Some(ctx.load_texture("board-preview", image, egui::TextureOptions::LINEAR))
                            }
                            Err(e) => p.error = Some(e),
                        }
                    }
                }
            }
            Event::RunProgress(p) => {
                if let Some(RunStatus::Running { frames_done, frames_total, vote_passes, .. }) =
                    self.session.as_mut().map(|s| &mut s.run_status)
                {
                    *frames_done = p.frames_done;
                    *frames_total = p.frames_total;
                    *vote_passes = p.vote_passes;
                }
            }
            Event::RunFinished(end) => {
                let status = match end {
                    RunEnd::Done(dir) => {
                        self.status = format!("run finished: {}", dir.display());
                        RunStatus::Finished(dir)
                    }
                    RunEnd::Cancelled => {
                        self.status = "the run was cancelled".into();
                        RunStatus::Cancelled
                    }
                    RunEnd::Failed(e) => {
                        self.say(format!("the run failed: {e}"));
                        RunStatus::Failed(e)
                    }
                };
                if let Some(s) = &mut self.session {
                    s.run_status = status;
                }
            }
            Event::ProxyProgress { camera, done, total } => {
                if let Some(job) = self.session.as_mut().and_then(|s| s.proxy_job.as_mut()) {
                    job.heard(camera, done, total);
                }
            }
            Event::ProxiesFinished { root, result, cancelled } => {
                let Some(s) = self.session.as_mut().filter(|s| s.doc.project.root == root) else { return };
                s.proxy_job = None;
                // The views switch to the proxies made (or stay on the videos).
                s.reopen_sources();
                match result {
                    Ok(lines) => {
                        self.status = if cancelled {
                            "making proxies was cancelled".to_string()
                        } else {
                            format!("seeking proxies: {}", lines.join("; "))
                        };
                    }
                    Err(e) => self.say(format!("a seeking proxy could not be made: {e}")),
                }
            }
            Event::BandsProgress { camera, done, total } => {
                if let Some(job) = self.session.as_mut().and_then(|s| s.bands_job.as_mut()) {
                    job.heard(camera, done, total);
                }
            }
            Event::BandsFinished { root, result, cancelled } => {
                let Some(s) = self.session.as_mut().filter(|s| s.doc.project.root == root) else { return };
                s.bands_job = None;
                match result {
                    Ok(_) if cancelled => self.status = crate::detect::bands::BAND_READING_CANCELLED.into(),
                    Ok(lines) => {
                        self.status =
                            format!("leg bands read (the next run names its tracks by them): {}", lines.join("; "));
                    }
                    Err(e) => self.say(format!("leg bands could not be read: {e}")),
                }
            }
            Event::DetectProgress { camera: now, done, total } => {
                if let Some(DetectStatus::Running { camera, frames_done, frames_total, .. }) =
                    self.session.as_mut().map(|s| &mut s.detect_status)
                {
                    *camera = now;
                    *frames_done = done;
                    *frames_total = total;
                }
            }
            Event::DetectFinished { root, end, tables } => {
                // A detection of a project opened before this one wrote its own files only.
                let Some(s) = self.session.as_mut().filter(|s| s.doc.project.root == root) else { return };
                let asked = match &s.detect_status {
                    DetectStatus::Running { cameras, .. } => cameras.clone(),
                    _ => Vec::new(),
                };
                let mut problems = Vec::new();
                for (camera, table) in tables {
                    match table {
                        Ok(Some(t)) => {
                            s.detections.insert(camera, t);
                        }
                        Ok(None) => {
                            s.detections.remove(&camera);
                        }
                        Err(e) => problems.push(format!("detections of {camera}: {e}")),
                    }
                }
                s.detect_status = match end {
                    super::worker::DetectEnd::Done(summaries) => {
                        let boxes: usize = summaries.iter().map(|d| d.boxes).sum();
                        self.status = format!("detected {boxes} boxes in {}", asked.join(", "));
                        DetectStatus::Finished(summaries)
                    }
                    super::worker::DetectEnd::Cancelled => {
                        self.status = "the detection was cancelled".into();
                        DetectStatus::Cancelled(asked)
                    }
                    super::worker::DetectEnd::Failed(e) => {
                        problems.push(format!("the detection failed: {e}"));
                        DetectStatus::Failed(e)
                    }
                };
                for p in problems {
                    self.say(p);
                }
            }
            Event::BoxesImported { root, camera, path, result } => {
                let Some(s) = self.session.as_mut().filter(|s| s.doc.project.root == root) else { return };
                match result {
                    Ok((format, table)) => {
                        let boxes: usize = table.frames.values().map(Vec::len).sum();
                        self.status = format!(
                            "imported {boxes} boxes on {} frames for {camera} ({format:?}) from {}",
                            table.frames.len(),
                            path.display()
                        );
                        s.detections.insert(camera, table);
                    }
                    Err(e) => self.say(format!("cannot import boxes for {camera} from {}: {e}", path.display())),
                }
            }
            Event::RunsListed { runs_dir, result } => {
                let Some(s) = &mut self.session else { return };
                if s.doc.project.layout().runs_dir != runs_dir {
                    return;
                }
                match result {
                    Ok(runs) => s.runs = runs,
                    Err(e) => self.say(format!("cannot list the runs: {e}")),
                }
            }
            Event::RunLoaded(result) => {
                let Some(s) = &mut self.session else { return };
                let asked = s.run_loading.take();
                match result {
                    // A run of a project opened before this one.
                    Ok(run)
                        if asked.as_ref() != Some(&run.layout.dir)
                            && !run.layout.dir.starts_with(s.doc.project.layout().runs_dir) => {}
                    Ok(run) => {
                        self.status = format!(
                            "opened run {} ({} trajectory points, {} ID-switch candidates in {} review events)",
                            run.id(),
                            run.rows.len(),
                            run.candidates.len(),
                            run.events.len()
                        );
                        s.selected_tracks.retain(|t| run.track(*t).is_some());
                        s.orbit = None;
                        s.review_candidate = None;
                        s.segment_start = None;
                        // Corrections already in the document (unsaved, or restored from the
                        // autosave) stay; otherwise the run's saved ones.
                        s.doc
                            .corrections
                            .entry(run.layout.dir.clone())
                            .or_insert_with(|| run.saved_corrections.clone());
                        s.doc.reviewed.entry(run.layout.dir.clone()).or_insert_with(|| run.saved_reviewed.clone());
                        s.run = Some(*run);
                    }
                    Err(e) => self.say(format!("cannot open the run: {e}")),
                }
            }
            Event::CorrectedEvaluated { run_dir, evaluation } => {
                let run = self.session.as_mut().and_then(|s| s.run.as_mut());
                if let Some(run) = run.filter(|r| r.layout.dir == run_dir) {
                    run.corrected_evaluated(*evaluation);
                }
            }
            Event::Matched { key, result } => self.match_view.answered(ctx, key, result),
            Event::DatasetExported(result) => {
                let Some(s) = &mut self.session else { return };
                match result {
                    Ok(summary) => {
                        let message = annotate::export_message(&summary);
                        s.annotate.export = annotate::ExportStatus::Done(summary);
                        self.say(message);
                    }
                    Err(e) => {
                        s.annotate.export = annotate::ExportStatus::Failed(e.clone());
                        self.say(format!("the export failed: {e}"));
                    }
                }
            }
            Event::Info(m) => self.status = m,
            Event::Error(e) => self.say(e),
        }
    }

    /// Starts a run of the engine over the Run panel's frame range (saving unsaved changes first:
    /// the engine reads the project's files).
    pub fn start_run(&mut self) {
        if self.is_dirty() {
            self.save();
        }
        let form = self.run_form.clone();
        let Some(s) = &mut self.session else { return };
        if s.run_status.is_running() || s.detect_status.is_running() {
            return;
        }
        let mut project = s.doc.project.clone();
        if form.fast {
            project.spec.params.matching.box_centre_association = true;
        }
        let frames = form.first_frame..form.end_frame.max(form.first_frame + 1);
        let cancel = Arc::new(std::sync::atomic::AtomicBool::new(false));
        s.run_status = RunStatus::Running {
            frames_done: 0,
            frames_total: frames.len(),
            vote_passes: None,
            started: std::time::Instant::now(),
            cancel: cancel.clone(),
        };
        self.status = format!("running frames {}..{} ...", frames.start, frames.end);
        let batch = form
            .batch
            .then_some(super::worker::BatchRequest { chunk_secs: form.chunk_secs, overlap_secs: form.overlap_secs });
        if batch.is_some() {
            self.status = "running the project as a local batch of chunks ...".into();
        }
        self.worker.job(Job::Run(Box::new(RunRequest { project, frames, cancel, batch })));
    }

    /// Runs a detector over every frame of these cameras in the background; their boxes are
    /// saved in the project's detection files and shown when it ends.
    pub fn start_detection(&mut self, cameras: Vec<String>, kind: crate::config::DetectorKind) {
        let Some(s) = &mut self.session else { return };
        if s.detect_status.is_running() || s.run_status.is_running() || cameras.is_empty() {
            return;
        }
        let cancel = Arc::new(std::sync::atomic::AtomicBool::new(false));
        s.detect_status = DetectStatus::Running {
            camera: cameras[0].clone(),
            cameras: cameras.clone(),
            frames_done: 0,
            frames_total: 0,
            cancel: cancel.clone(),
        };
        self.status = format!("detecting boxes in {} ...", cameras.join(", "));
        let request =
            crate::detect::run::DetectRequest { kind, cameras, frames: None, model: None, options: Default::default() };
        let project = s.doc.project.clone();
        self.worker.job(Job::Detect(Box::new(super::worker::DetectJob { project, request, cancel })));
    }

    fn import_boxes_dialog(&mut self, camera: String) {
        match rfd::FileDialog::new()
            .set_title(format!("Import boxes for {camera} (YOLOv5 CSV, MOTChallenge det.txt, aviary CSV)"))
            .add_filter("boxes", &["csv", "txt"])
            .pick_file()
        {
            Some(path) => self.import_boxes(camera, path),
            None => self.no_dialog(),
        }
    }

    /// Imports another tool's boxes as a camera's detections (on the worker; the format is read
    /// from the file) and shows them.
    pub fn import_boxes(&mut self, camera: String, path: PathBuf) {
        let Some(s) = &self.session else { return };
        self.status = format!("importing boxes for {camera} from {} ...", path.display());
        let project = Box::new(s.doc.project.clone());
        self.worker.job(Job::ImportBoxes { project, camera, path });
    }

    /// Asks the detection in progress to stop after its current frame.
    pub fn cancel_detection(&mut self) {
        if let Some(DetectStatus::Running { cancel, .. }) = self.session.as_ref().map(|s| &s.detect_status) {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            self.status = "cancelling the detection ...".into();
        }
    }

    /// Asks the run in progress to stop before its next frame.
    pub fn cancel_run(&mut self) {
        if let Some(RunStatus::Running { cancel, .. }) = self.session.as_ref().map(|s| &s.run_status) {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            self.status = "cancelling the run ...".into();
        }
    }

    /// Selects one track (`None`: clears the selection); `add` toggles it in the selection.
    pub fn select_track(&mut self, track: Option<u64>, add: bool) {
        let Some(s) = &mut self.session else { return };
        match (track, add) {
            (Some(t), true) => {
                if !s.selected_tracks.remove(&t) {
                    s.selected_tracks.insert(t);
                }
            }
            (Some(t), false) => s.selected_tracks = [t].into_iter().collect(),
            (None, _) => s.selected_tracks.clear(),
        }
    }

    fn view3d_ui(&mut self, ui: &mut egui::Ui) {
        use super::views::tracks3d::{view3d_ui, Orbit, Scene3d, View3dAction};
        let trail_frames = self.state.trail_frames as i64;
        let Some(s) = &mut self.session else { return };
        let Some(run) = &s.run else { return };
        let rect = ui.available_rect_before_wrap().shrink(2.0);
        let bounds = |pts: &mut dyn Iterator<Item = [f64; 3]>| {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            let mut any = false;
            for p in pts {
                any = true;
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            any.then_some((lo, hi))
        };
        let enclosure = if s.doc.world_points.len() >= 2 {
            bounds(&mut s.doc.world_points.iter().map(|p| [p.x_m, p.y_m, p.z_m]))
        } else {
            None
        };
        let cameras: Vec<Camera> = s
            .camera_names()
            .iter()
            .filter_map(|n| s.doc.calibration.camera(n).filter(|c| is_posed(c)).cloned())
            .collect();
        let fit = || {
            let extent = enclosure.or_else(|| bounds(&mut run.rows.iter().map(|r| [r.x, r.y, r.z])));
            extent.map(|(lo, hi)| Orbit::fit(lo, hi)).unwrap_or_default()
        };
        let mut orbit = s.orbit.unwrap_or_else(fit);
        let scene = Scene3d {
            tracks: &run.tracks,
            enclosure_m: enclosure,
            cameras: &cameras,
            frame: s.frame as i64,
            trail_frames,
            selected: &s.selected_tracks,
        };
        let action = view3d_ui(ui, rect, &mut orbit, &scene);
        if ui.rect_contains_pointer(rect) && ui.input(|i| i.pointer.button_double_clicked(egui::PointerButton::Primary))
        {
            orbit = fit();
        }
        s.orbit = Some(orbit);
        s.view3d_rect = Some(rect);
        if let Some(View3dAction::Pick(track)) = action {
            let add = ui.input(|i| i.modifiers.shift || i.modifiers.command);
            self.select_track(track, add);
        }
    }

    fn timeline_panel_ui(&mut self, ui: &mut egui::Ui) {
        use super::views::tracks3d::position_plots_ui;
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.timeline_tab, TimelineTab::Lanes, "Track lanes")
                .on_hover_text("one lane per track; red marks are ID-switch candidates; click a lane to select");
            ui.selectable_value(&mut self.timeline_tab, TimelineTab::Plots, "x / y / z plots")
                .on_hover_text("positions of the selected tracks against frame; click to jump");
            ui.selectable_value(&mut self.timeline_tab, TimelineTab::Report, "Report")
                .on_hover_text("matching, rejection, tracking and ground-truth statistics of the run");
            ui.add(egui::Slider::new(&mut self.state.trail_frames, 0..=600).text("trail (frames)"))
                .on_hover_text("how much of each track is drawn behind the current frame");
            if let Some(s) = &self.session {
                if s.selected_tracks.is_empty() {
                    ui.label(RichText::new("click a track in the 3D view to plot it").weak());
                }
            }
        });
        if self.timeline_tab == TimelineTab::Report {
            let Some(s) = &mut self.session else { return };
            let Some(run) = &s.run else { return };
            let corrections = s.doc.corrections.get(&run.layout.dir).map(Vec::as_slice).unwrap_or(&[]);
            let input = super::views::report::ReportInput {
                summary: &run.summary,
                rows: &run.rows,
                frame_stats: &run.frame_stats,
                corrections,
                corrected: run.corrected_for(corrections),
                has_ground_truth: run.ground_truth.is_some(),
                frame: s.frame as i64,
            };
            if let Some(frame) = super::views::report::report_ui(ui, &input) {
                s.set_frame(frame);
            }
            return;
        }
        if self.timeline_tab == TimelineTab::Lanes {
            let Some(s) = &mut self.session else { return };
            let Some(run) = &s.run else { return };
            if run.tracks.is_empty() {
                ui.label(RichText::new(no_tracks_message(&run.summary)).weak());
                return;
            }
            let count = s.frame_count() as i64;
            let (click, rect) =
                swimlanes_ui(ui, &run.tracks, &run.candidates, s.frame as i64, count, &s.selected_tracks);
            s.lanes_rect = rect;
            if let Some(c) = click {
                s.set_frame(c.frame);
                self.select_track(Some(c.track_id), c.add);
            }
            return;
        }
        let Some(s) = &mut self.session else { return };
        let Some(run) = &s.run else { return };
        let tracks: Vec<&super::runs::TrackSeries> =
            run.tracks.iter().filter(|t| s.selected_tracks.contains(&t.track_id)).collect();
        if let Some(frame) = position_plots_ui(ui, &tracks, s.frame as i64) {
            s.set_frame(frame);
        }
    }

    /// Does one review action (from the panel or a shortcut).
    pub fn review_action(&mut self, action: ReviewAction) {
        let Some(s) = &mut self.session else { return };
        let Some(run) = &s.run else { return };
        let frame = s.frame as i64;
        let selected: Vec<u64> = s.selected_tracks.iter().copied().collect();
        let correction = match action {
            ReviewAction::SetFilter(filter) => {
                s.review_filter = filter;
                let shown = filter.of_kind(&run.events).len();
                self.status = match filter.kind {
                    Some(k) => format!("showing the {shown} review events with a {} candidate", k.name()),
                    None => format!("showing every kind of review event ({shown})"),
                };
                None
            }
            ReviewAction::Jump(i) => {
                let n = run.events.len();
                if let Some(e) = run.events.get(i).cloned() {
                    s.review_candidate = Some(i);
                    s.set_frame(e.frame);
                    s.selected_tracks = [Some(e.track_a), e.track_b].into_iter().flatten().collect();
                    self.status = format!("event {} of {n} ({} candidates)", i + 1, e.candidates);
                }
                None
            }
            ReviewAction::Swap => match selected.as_slice() {
                &[a, b] => Some(Correction::Swap { frame, track_a: a, track_b: b }),
                _ => {
                    self.status = "select two tracks to swap".into();
                    None
                }
            },
            ReviewAction::Merge => match selected.as_slice() {
                &[a, b] => Some(Correction::Merge { keep: a.min(b), absorb: a.max(b) }),
                _ => {
                    self.status = "select two tracks to merge".into();
                    None
                }
            },
            ReviewAction::Split => match selected.as_slice() {
                &[track] => {
                    let list = s.doc.corrections.get(&run.layout.dir).cloned().unwrap_or_default();
                    let new_track = unused_track_id(&run.rows, &list);
                    Some(Correction::Split { track, frame, new_track })
                }
                _ => {
                    self.status = "select one track to split".into();
                    None
                }
            },
            ReviewAction::MarkSegmentStart => {
                s.segment_start = Some(frame);
                self.status = format!("segment starts at frame {frame}");
                None
            }
            ReviewAction::DeleteSegment => match selected.as_slice() {
                &[track] => {
                    let start = s.segment_start.take().unwrap_or(frame);
                    Some(Correction::DeleteSegment {
                        track,
                        first_frame: start.min(frame),
                        last_frame: start.max(frame),
                    })
                }
                _ => {
                    self.status = "select one track to delete a segment of".into();
                    None
                }
            },
            ReviewAction::Export => {
                let corrections = s.doc.corrections.get(&run.layout.dir).cloned().unwrap_or_default();
                self.worker.job(Job::ExportCorrected { run: run.layout.clone(), rows: run.rows.clone(), corrections });
                None
            }
            ReviewAction::ToggleHelp => {
                self.show_help = !self.show_help;
                None
            }
            ReviewAction::ToggleReviewed => {
                let Some(e) = s.review_candidate.and_then(|i| run.events.get(i)) else {
                    self.status = "pick a review event first (N)".into();
                    return;
                };
                let (dir, key) = (run.layout.dir.clone(), e.key());
                let before = s.doc.reviewed.get(&dir).cloned().unwrap_or_default();
                let mut after = before.clone();
                if !after.remove(&key) {
                    after.insert(key);
                }
                let (done, n) = (after.len(), run.events.len());
                s.history.seal();
                self.apply(Edit::SetReviewed { run: dir, before, after });
                if let Some(s) = &mut self.session {
                    s.history.seal();
                }
                self.status = format!("{done} of {n} review events reviewed");
                None
            }
        };
        if let Some(c) = correction {
            self.add_correction(c);
        }
    }

    /// Appends a correction to the loaded run's list, as one undoable edit.
    fn add_correction(&mut self, correction: Correction) {
        let Some(s) = &mut self.session else { return };
        let Some(run) = &s.run else { return };
        let dir = run.layout.dir.clone();
        let before = s.doc.corrections.get(&dir).cloned().unwrap_or_default();
        let mut after = before.clone();
        after.push(correction);
        s.history.seal();
        self.apply(Edit::SetCorrections { run: dir, before, after });
        if let Some(s) = &mut self.session {
            s.history.seal();
        }
    }

    /// Moves the review to the next (`+1`) or previous (`-1`) review event.
    pub fn step_candidate(&mut self, delta: i64) {
        let Some(s) = &self.session else { return };
        let Some(run) = &s.run else { return };
        let n = run.events.len() as i64;
        if n == 0 {
            self.status = "this run has no ID-switch candidates".into();
            return;
        }
        // The next event of the chosen kind in that direction not marked reviewed (any of that
        // kind, once all of them are).
        let filter = s.review_filter;
        let of_kind: Vec<i64> = filter.of_kind(&run.events).into_iter().map(|i| i as i64).collect();
        if of_kind.is_empty() {
            self.status = format!("no review event has a {} candidate", filter.kind.map_or("", |k| k.name()));
            return;
        }
        let reviewed = s.doc.reviewed.get(&run.layout.dir);
        let is_reviewed = |i: i64| reviewed.is_some_and(|r| r.contains(&run.events[i as usize].key()));
        let start = match s.review_candidate {
            Some(i) => i as i64,
            None if delta >= 0 => -1,
            None => n,
        };
        let step = if delta >= 0 { 1 } else { -1 };
        let mut candidates =
            (1..=n).map(|k| (start + step * k).rem_euclid(n)).filter(|i| of_kind.binary_search(i).is_ok());
        let all_reviewed = of_kind.iter().all(|&i| is_reviewed(i));
        let Some(next) = candidates.find(|&i| all_reviewed || !is_reviewed(i)) else { return };
        self.review_action(ReviewAction::Jump(next as usize));
        if all_reviewed {
            let m = of_kind.len();
            self.status = match filter.kind {
                None => format!("all {n} review events are reviewed; {}", self.status),
                Some(k) => format!("all {m} review events with a {} candidate are reviewed; {}", k.name(), self.status),
            };
        }
    }

    /// Reads a run folder's results (on the worker) and shows them.
    pub fn open_run(&mut self, dir: PathBuf) {
        if let Some(s) = &mut self.session {
            s.run_loading = Some(dir.clone());
            self.worker.job(Job::LoadRun(dir));
        }
    }

    fn tracks_panel(&mut self, ui: &mut egui::Ui) {
        let Some(s) = &self.session else { return };
        let input = RunPanelInput {
            status: &s.run_status,
            runs: &s.runs,
            loaded: s.run.as_ref(),
            frame_count: s.frame_count(),
            current_frame: s.frame,
            dirty: s.is_dirty(),
            cameras: &s.doc.project.spec.cameras,
            without_boxes: s
                .camera_names()
                .into_iter()
                .zip(s.box_counts())
                .filter(|(_, boxes)| *boxes == 0)
                .map(|(c, _)| c)
                .collect(),
            uncalibrated: s
                .camera_names()
                .into_iter()
                .filter(|c| s.doc.calibration.camera(c).filter(|cam| is_posed(cam)).is_none())
                .collect(),
            detect: &s.detect_status,
            project_detector: s.doc.project.spec.detector.kind,
            onnx_model: Some(s.doc.project.spec.detector.onnx.model.as_str()).filter(|m| !m.is_empty()),
            box_counts: s.box_counts(),
            has_roster: s.doc.project.root.join("birds.csv").exists(),
            bands_job: s.bands_job.as_ref().map(|j| (j.camera.as_str(), j.done, j.total)),
        };
        let actions = run_panel_ui(ui, &input, &mut self.run_form);
        if s.run_status.is_running() || s.detect_status.is_running() || s.bands_job.is_some() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(250));
        }
        let review = s.run.as_ref().map(|run| {
            ui.separator();
            let corrections = s.doc.corrections.get(&run.layout.dir).map(Vec::as_slice).unwrap_or(&[]);
            let input = ReviewInput {
                events: &run.events,
                candidates: run.candidates.len(),
                reviewed: s.doc.reviewed.get(&run.layout.dir),
                current_candidate: s.review_candidate,
                selected: &s.selected_tracks,
                frame: s.frame as i64,
                segment_start: s.segment_start,
                corrections,
                filter: s.review_filter,
            };
            egui::ScrollArea::vertical().id_salt("review").show(ui, |ui| review_panel_ui(ui, &input)).inner
        });
        for action in review.unwrap_or_default() {
            self.review_action(action);
        }
        for action in actions {
            match action {
                RunAction::Start => self.start_run(),
                RunAction::Cancel => self.cancel_run(),
                RunAction::Detect { cameras, kind } => self.start_detection(cameras, kind),
                RunAction::CancelDetect => self.cancel_detection(),
                RunAction::ReadBands => self.read_bands(),
                RunAction::CancelBands => {
                    if let Some(job) = self.session.as_ref().and_then(|s| s.bands_job.as_ref()) {
                        job.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                }
                RunAction::ImportBoxes(camera) => self.import_boxes_dialog(camera),
                RunAction::Open(dir) => self.open_run(dir),
                RunAction::Refresh => {
                    if let Some(s) = &self.session {
                        self.worker.job(Job::ListRuns(s.doc.project.layout().runs_dir));
                    }
                }
                RunAction::SetCameras(after) => {
                    let Some(s) = &self.session else { return };
                    let before = s.doc.project.spec.cameras.clone();
                    self.apply(Edit::SetCameras { before, after });
                }
            }
        }
    }

    fn add_probed_camera(&mut self, path: &Path, info: &crate::video::SourceInfo) {
        let Some(s) = &self.session else { return };
        let root = &s.doc.project.root;
        let source = path.strip_prefix(root).unwrap_or(path).to_string_lossy().to_string();
        let stem = path.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "camera".into());
        let mut name = stem.clone();
        let mut k = 2;
        while s.doc.project.spec.cameras.iter().any(|c| c.name == name) {
            name = format!("{stem}-{k}");
            k += 1;
        }
        let spec = CameraSpec {
            name: name.clone(),
            source,
            frame_offset: 0,
            fps: if info.fps > 0.0 { info.fps } else { 30.0 },
            width: info.width,
            height: info.height,
            in_runs: true,
        };
        let before = s.doc.project.spec.cameras.clone();
        let mut after = before.clone();
        after.push(spec);
        if let Some(s) = &mut self.session {
            s.history.seal();
        }
        self.apply(Edit::SetCameras { before, after });
        if let Some(s) = &mut self.session {
            s.history.seal();
        }
        self.status = format!("added camera {name} ({} frames)", info.frame_count);
    }

    fn import_calibration(&mut self, path: &Path, set: crate::calib::CalibrationSet) {
        let Some(s) = &self.session else { return };
        let names = s.camera_names();
        let mut edits = Vec::new();
        let mut unmatched = Vec::new();
        for cam in set.cameras {
            if names.contains(&cam.name) {
                edits.push(s.doc.set_calibration(cam));
            } else {
                unmatched.push(cam.name);
            }
        }
        let n = edits.len();
        self.apply(Edit::Batch { label: format!("import calibration from {}", path.display()), edits });
        let mut msg = format!("imported the calibration of {n} camera(s) from {}", path.display());
        if !unmatched.is_empty() {
            msg.push_str(&format!("; not in this project: {}", unmatched.join(", ")));
        }
        self.say(msg);
    }

    fn refined(&mut self, result: Result<Box<super::worker::RefineOutcome>, String>) {
        let Some(s) = &mut self.session else { return };
        match result {
            Ok(o) => {
                let edits = o.cameras.iter().map(|c| s.doc.set_calibration(c.clone())).collect();
                for status in s.solves.values_mut() {
                    status.live = false;
                    status.result = None;
                    status.pending = None;
                }
                s.refine = RefineStatus::Done(o);
                self.apply(Edit::Batch { label: "refine calibration (bundle adjustment)".into(), edits });
            }
            Err(e) => s.refine = RefineStatus::Failed(e),
        }
    }

    /// Starts making the seeking proxies the project's cameras lack (one job at a time).
    pub fn make_proxies(&mut self) {
        let Some(s) = &mut self.session else { return };
        if s.proxy_job.is_some() {
            return;
        }
        let cancel = Arc::new(std::sync::atomic::AtomicBool::new(false));
        s.proxy_job = Some(super::session::CameraJobStatus::new(cancel.clone()));
        self.status = "making seeking proxies...".into();
        self.worker
            .job(Job::MakeProxies(Box::new(super::worker::ProjectJob { project: s.doc.project.clone(), cancel })));
    }

    /// Starts reading the leg bands in the boxes of every camera with detections (one job at a
    /// time; the project's roster says which colours to look for).
    pub fn read_bands(&mut self) {
        let Some(s) = &mut self.session else { return };
        if s.bands_job.is_some() {
            return;
        }
        let cancel = Arc::new(std::sync::atomic::AtomicBool::new(false));
        s.bands_job = Some(super::session::CameraJobStatus::new(cancel.clone()));
        self.status = "reading leg bands...".into();
        self.worker.job(Job::ReadBands(Box::new(super::worker::ProjectJob { project: s.doc.project.clone(), cancel })));
    }

    // ---- Per-frame bookkeeping ----

    fn background(&mut self, ctx: &egui::Context) {
        let now = self.now_secs;
        if let Some(s) = &mut self.session {
            s.sync_sources(&self.worker, self.state.seek_in_proxies);
            s.sync_solves(&self.worker);
            if s.playing {
                let fps = s.doc.project.spec.cameras.first().map(|c| c.fps).filter(|f| *f > 0.0).unwrap_or(30.0);
                if s.frames_ready() && now - s.last_advance_secs >= 1.0 / fps {
                    if s.frame + 1 < s.frame_count() {
                        s.frame += 1;
                        s.last_advance_secs = now;
                    } else {
                        s.playing = false;
                    }
                }
                ctx.request_repaint();
            }
            s.request_frames(&self.worker);
            if self.state.mode == Mode::Matches {
                let wanted = self.match_view.wanted(s.frame, &s.doc.project.spec.params);
                if let Some((key, inputs)) = self.match_view.poll(wanted, std::time::Instant::now()) {
                    let mut project = s.doc.project.clone();
                    project.spec.params = inputs.params;
                    let (camera_a, camera_b, frame) = (inputs.camera_a, inputs.camera_b, inputs.frame);
                    self.worker.matches(MatchRequest { key, project, frame, camera_a, camera_b });
                }
                if self.match_view.pending.is_some() {
                    ctx.request_repaint_after(std::time::Duration::from_secs_f64(
                        super::views::matches::MATCH_DEBOUNCE_SECS / 2.0,
                    ));
                }
            }
            let due = now - s.last_change_secs >= self.state.autosave_secs as f64;
            if s.is_dirty() && s.autosaved != s.change {
                if due {
                    self.autosave_now();
                } else {
                    ctx.request_repaint_after(std::time::Duration::from_secs_f32(self.state.autosave_secs.max(0.1)));
                }
            }
        }
        if let Some(dir) = &self.config_dir {
            if self.state != self.saved_state && now - self.last_state_save_secs > 1.0 {
                self.saved_state = self.state.clone();
                self.last_state_save_secs = now;
                self.worker.job(Job::SaveState { dir: dir.clone(), state: Box::new(self.state.clone()) });
                self.worker.frames(FrameCommand::Configure {
                    cache_bytes: self.state.frame_cache_mib << 20,
                    read_ahead: self.state.read_ahead_frames,
                });
            }
        }
    }

    fn keyboard(&mut self, ui: &egui::Ui) {
        if ui.memory(|m| m.focused().is_some()) {
            return;
        }
        let shortcut =
            |ui: &egui::Ui, m: Modifiers, k: Key| ui.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)));
        if shortcut(ui, Modifiers::COMMAND | Modifiers::SHIFT, Key::Z) || shortcut(ui, Modifiers::COMMAND, Key::Y) {
            self.redo();
        }
        if shortcut(ui, Modifiers::COMMAND, Key::Z) {
            self.undo();
        }
        if shortcut(ui, Modifiers::COMMAND, Key::S) {
            self.save();
        }
        let pressed = |k: Key| ui.input(|i| i.key_pressed(k) && i.modifiers.is_none());
        let mode = self.state.mode;
        let Some(s) = &mut self.session else { return };
        let f = s.frame as i64;
        if pressed(Key::ArrowLeft) {
            s.set_frame(f - 1);
        }
        if pressed(Key::ArrowRight) {
            s.set_frame(f + 1);
        }
        if pressed(Key::Home) {
            s.set_frame(0);
        }
        if pressed(Key::End) {
            s.set_frame(i64::MAX / 2);
        }
        if pressed(Key::Space) {
            s.playing = !s.playing;
        }
        if pressed(Key::Escape) {
            s.focused = None;
        }
        if pressed(Key::F) {
            s.focused = if s.focused.is_some() { None } else { s.active };
        }
        if mode == Mode::Tracks {
            let keys: [(Key, Option<ReviewAction>); 7] = [
                (Key::S, Some(ReviewAction::Swap)),
                (Key::M, Some(ReviewAction::Merge)),
                (Key::K, Some(ReviewAction::Split)),
                (Key::B, Some(ReviewAction::MarkSegmentStart)),
                (Key::D, Some(ReviewAction::DeleteSegment)),
                (Key::H, Some(ReviewAction::ToggleHelp)),
                (Key::R, Some(ReviewAction::ToggleReviewed)),
            ];
            let (next, previous) = (pressed(Key::N), pressed(Key::P));
            let chosen: Vec<ReviewAction> =
                keys.into_iter().filter(|(k, _)| pressed(*k)).filter_map(|(_, a)| a).collect();
            for action in chosen {
                self.review_action(action);
            }
            if next {
                self.step_candidate(1);
            }
            if previous {
                self.step_candidate(-1);
            }
            return;
        }
        if mode == Mode::Annotate {
            let keys = [
                (Key::Delete, AnnotateAction::DeleteSelected),
                (Key::Backspace, AnnotateAction::DeleteSelected),
                (Key::C, AnnotateAction::CopyPrevious),
                (Key::E, AnnotateAction::MarkEmpty),
                (Key::A, AnnotateAction::AcceptDetections),
                (Key::N, AnnotateAction::NextTodo),
                (Key::P, AnnotateAction::PreviousTodo),
                (Key::H, AnnotateAction::ToggleHelp),
            ];
            let chosen: Vec<AnnotateAction> = keys.into_iter().filter(|(k, _)| pressed(*k)).map(|(_, a)| a).collect();
            for action in chosen {
                self.annotate_action(action);
            }
            return;
        }
        let Some(set) = point_set(mode) else { return };
        if pressed(Key::ArrowDown) || pressed(Key::ArrowUp) {
            let names = s.names(set);
            if !names.is_empty() {
                let current = s.selected(set).and_then(|n| names.iter().position(|m| m == n));
                let next = match (current, pressed(Key::ArrowDown)) {
                    (None, _) => 0,
                    (Some(i), true) => (i + 1) % names.len(),
                    (Some(i), false) => (i + names.len() - 1) % names.len(),
                };
                s.select(set, Some(names[next].clone()));
            }
        }
        if pressed(Key::X) {
            self.point_in_active(set, Some(ImagePoint::Skipped));
        }
        if pressed(Key::Delete) || pressed(Key::Backspace) {
            self.point_in_active(set, None);
        }
    }

    /// Does one command of the box-annotation mode (panel button or key).
    pub fn annotate_action(&mut self, action: AnnotateAction) {
        if action == AnnotateAction::ToggleHelp {
            self.show_help = !self.show_help;
            return;
        }
        let now = self.now_secs;
        let Some(s) = &mut self.session else { return };
        if let Some(message) = annotate::annotate_action(s, &self.state, &self.worker, action, now) {
            self.status = message;
        }
    }

    /// Skips (`Some(Skipped)`) or deletes (`None`) the selected point in the active view.
    fn point_in_active(&mut self, set: PointSet, point: Option<ImagePoint>) {
        let Some(s) = &self.session else { return };
        let (Some(cam), Some(name)) = (s.active.or(s.focused), s.selected(set).cloned()) else {
            self.status = "select a name and point at a view first".into();
            return;
        };
        let camera = s.camera_names()[cam].clone();
        let edit = s.doc.set_point(set, &camera, &name, point);
        self.apply(edit);
        if let Some(s) = &mut self.session {
            s.history.seal();
            if point.is_some() && self.state.advance_after_place {
                let next = s.next_unhandled(set, &camera);
                if next.is_some() {
                    s.select(set, next);
                }
            }
        }
    }

    // ---- Drawing ----

    /// Draws the whole UI into `ui` (called by `App::ui`, and directly by tests).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.now_secs = ui.input(|i| i.time);
        self.drain_events(&ctx);
        self.close_request(&ctx);
        self.keyboard(ui);
        self.background(&ctx);
        if let Some(s) = &mut self.session {
            if let Some(run) = &mut s.run {
                let list = s.doc.corrections.get(&run.layout.dir).cloned().unwrap_or_default();
                run.apply(&list);
                if let Some(request) = run.corrected_evaluation_request(&list) {
                    self.worker.job(Job::EvaluateCorrected(Box::new(request)));
                }
            }
        }

        egui::Panel::top("menu").show(ui, |ui| self.top_bar_ui(ui));
        egui::Panel::bottom("scrubber").show(ui, |ui| self.scrubber_panel_ui(ui));
        if !self.messages.is_empty() {
            egui::Panel::bottom("messages").show(ui, |ui| self.messages_ui(ui));
        }
        if self.session.is_some() {
            egui::Panel::left("side")
                .default_size(400.0)
                .size_range(280.0..=560.0)
                .resizable(true)
                .show(ui, |ui| self.side_panel_ui(ui));
            if self.state.show_params {
                egui::Panel::right("params").default_size(320.0).resizable(true).show(ui, |ui| {
                    let now = self.now_secs;
                    if let Some(s) = &mut self.session {
                        let mut params = s.doc.project.spec.params.clone();
                        if params_ui(ui, &mut params) {
                            let before = Box::new(s.doc.project.spec.params.clone());
                            s.apply(Edit::SetParams { before, after: Box::new(params) }, now);
                        }
                    }
                });
            }
        }
        let tracks_view = self.state.mode == Mode::Tracks && self.session.as_ref().is_some_and(|s| s.run.is_some());
        if tracks_view {
            // At least tall enough for the report's tables (a panel otherwise shrinks to what
            // it held when first shown, e.g. one line for a run without tracks).
            egui::Panel::bottom("timeline")
                .default_size(230.0)
                .min_size(200.0)
                .resizable(true)
                .show(ui, |ui| self.timeline_panel_ui(ui));
        }
        egui::CentralPanel::default().show(ui, |ui| {
            if tracks_view {
                let area = ui.available_rect_before_wrap();
                let (left, right) = area.split_left_right_at_fraction(0.5);
                ui.scope_builder(egui::UiBuilder::new().max_rect(left), |ui| self.cameras_ui(ui));
                ui.scope_builder(egui::UiBuilder::new().max_rect(right), |ui| self.view3d_ui(ui));
            } else if let (Some(s), Mode::Matches) = (&self.session, self.state.mode) {
                match_view_ui(ui, &mut self.match_view, &s.camera_names());
            } else if self.session.is_some() {
                self.cameras_ui(ui);
            } else if let Some(action) = welcome_ui(ui, &self.state.recent_projects) {
                self.welcome_action(action);
            }
        });
        if self.show_help {
            let mut open = true;
            if self.state.mode == Mode::Annotate {
                egui::Window::new("Keyboard shortcuts: box annotation").open(&mut open).show(&ctx, annotate::help_ui);
            } else {
                egui::Window::new("Keyboard shortcuts: ID-switch review").open(&mut open).show(&ctx, help_ui);
            }
            self.show_help = open;
        }
        self.dialogs_ui(&ctx);
        if ui.input(|i| i.pointer.any_released()) {
            if let Some(s) = &mut self.session {
                s.history.seal();
            }
        }
        self.update_title(&ctx);
        self.smoke_step(&ctx);
    }

    fn update_title(&mut self, ctx: &egui::Context) {
        let title = match &self.session {
            Some(s) => format!("aviary - {}{}", s.doc.project.spec.name, if s.is_dirty() { " *" } else { "" }),
            None => "aviary".into(),
        };
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }

    fn welcome_action(&mut self, action: WelcomeAction) {
        match action {
            WelcomeAction::New => self.new_project_dialog(),
            WelcomeAction::Open => self.open_project_dialog(),
            WelcomeAction::OpenRecent(p) => self.open_project(p),
        }
    }

    fn no_dialog(&mut self) {
        self.status = "no folder chosen (if no dialog appeared: install xdg-desktop-portal or zenity, or pass the project on the command line)".into();
    }

    fn new_project_dialog(&mut self) {
        match rfd::FileDialog::new().set_title("Choose an empty folder for the new project").pick_folder() {
            Some(dir) => {
                let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "project".into());
                self.create_project(dir, &name);
            }
            None => self.no_dialog(),
        }
    }

    fn open_project_dialog(&mut self) {
        match rfd::FileDialog::new().set_title("Open an aviary project folder").pick_folder() {
            Some(dir) => self.open_project(dir),
            None => self.no_dialog(),
        }
    }

    fn project_dir(&self) -> Option<PathBuf> {
        self.project().map(|p| p.root.clone())
    }

    fn add_video_dialog(&mut self) {
        let mut dialog = rfd::FileDialog::new()
            .set_title("Add a camera from a video")
            .add_filter("video", &["mp4", "MP4", "mov", "MOV", "avi", "mkv"]);
        if let Some(dir) = self.project_dir() {
            dialog = dialog.set_directory(dir);
        }
        match dialog.pick_file() {
            Some(p) => self.add_camera_source(p),
            None => self.no_dialog(),
        }
    }

    fn add_folder_dialog(&mut self) {
        let mut dialog = rfd::FileDialog::new().set_title("Add a camera from a folder of numbered frames");
        if let Some(dir) = self.project_dir() {
            dialog = dialog.set_directory(dir);
        }
        match dialog.pick_folder() {
            Some(p) => self.add_camera_source(p),
            None => self.no_dialog(),
        }
    }

    fn import_dialog(&mut self) {
        match rfd::FileDialog::new()
            .set_title("Import a calibration")
            .add_filter("calibration", &["json", "toml", "yml", "yaml", "xml"])
            .pick_file()
        {
            Some(p) => self.import_calibration_file(p),
            None => self.no_dialog(),
        }
    }

    fn export_dialog(&mut self) {
        let Some(set) = self.document().map(|d| d.calibration.clone()) else { return };
        match rfd::FileDialog::new()
            .set_title("Export the calibration (.json, .toml Anipose, .yml OpenCV)")
            .set_file_name("calibration.toml")
            .save_file()
        {
            Some(path) => self.export_calibration_file(path, set),
            None => self.no_dialog(),
        }
    }

    fn top_bar_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let has_project = self.session.is_some();
            ui.menu_button("Project", |ui| {
                if ui.button("New project...").clicked() {
                    self.new_project_dialog();
                }
                if ui.button("Open project...").clicked() {
                    self.open_project_dialog();
                }
                ui.menu_button("Open recent", |ui| {
                    if self.state.recent_projects.is_empty() {
                        ui.label("none yet");
                    }
                    for p in self.state.recent_projects.clone() {
                        if ui.button(p.display().to_string()).clicked() {
                            self.open_project(p);
                        }
                    }
                });
                if ui.add_enabled(has_project, egui::Button::new("Save").shortcut_text("Ctrl+S")).clicked() {
                    self.save();
                }
                ui.separator();
                if ui.add_enabled(has_project, egui::Button::new("Add camera from video...")).clicked() {
                    self.add_video_dialog();
                }
                if ui.add_enabled(has_project, egui::Button::new("Add camera from frame folder...")).clicked() {
                    self.add_folder_dialog();
                }
                ui.separator();
                if ui.add_enabled(has_project, egui::Button::new("Import calibration...")).clicked() {
                    self.import_dialog();
                }
                if ui.add_enabled(has_project, egui::Button::new("Export calibration...")).clicked() {
                    self.export_dialog();
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.state.show_landmarks, "Landmarks");
                ui.checkbox(&mut self.state.show_detections, "Detections");
                ui.add(egui::Slider::new(&mut self.state.min_detection_confidence, 0.0..=1.0).text("min confidence"));
                ui.checkbox(&mut self.state.show_wireframe, "Enclosure wireframe (calibrated views)");
                ui.checkbox(&mut self.state.show_residuals, "PnP residual vectors");
                ui.add(egui::Slider::new(&mut self.state.residual_scale, 1.0..=50.0).text("residual scale"));
                ui.checkbox(&mut self.state.loupe, "Loupe when placing points");
                ui.add(egui::Slider::new(&mut self.state.loupe_points_per_px, 1.0..=16.0).text("loupe zoom"));
                ui.checkbox(&mut self.state.advance_after_place, "Select the next name after placing");
                ui.checkbox(&mut self.state.voronoi_fill, "Fill Voronoi cells");
                ui.add(egui::Slider::new(&mut self.state.frame_cache_mib, 64..=8192).text("frame cache MiB"));
                ui.checkbox(&mut self.state.seek_in_proxies, "Seeking proxies where made (Project panel)");
                if ui.button("Fit all views").clicked() {
                    if let Some(s) = &mut self.session {
                        for c in &mut s.cameras {
                            c.transform = None;
                        }
                    }
                }
            });
            ui.separator();
            ui.add_enabled_ui(has_project, |ui| {
                ui.selectable_value(&mut self.state.mode, Mode::Project, "Project")
                    .on_hover_text("cameras and offsets");
                ui.selectable_value(&mut self.state.mode, Mode::Landmarks, "Landmarks")
                    .on_hover_text("click landmarks");
                ui.selectable_value(&mut self.state.mode, Mode::Calibration, "Calibration")
                    .on_hover_text("solve the cameras' poses");
                ui.selectable_value(&mut self.state.mode, Mode::Matches, "Matches")
                    .on_hover_text("the engine's matches of two cameras in this frame, live with the parameters");
                ui.selectable_value(&mut self.state.mode, Mode::Tracks, "Runs & tracks")
                    .on_hover_text("run the engine, view trajectories in 3D, review ID switches");
                ui.selectable_value(&mut self.state.mode, Mode::Annotate, "Annotate")
                    .on_hover_text("draw bird boxes on sampled frames and export a YOLO training set");
                ui.toggle_value(&mut self.state.show_params, "Parameters");
            });
            ui.separator();
            let (undo, redo) = match &self.session {
                Some(s) => (s.history.undo_label(), s.history.redo_label()),
                None => (None, None),
            };
            let undo_hover =
                undo.as_ref().map(|l| format!("undo {l} (Ctrl+Z)")).unwrap_or_else(|| "nothing to undo".into());
            if ui.add_enabled(undo.is_some(), egui::Button::new("Undo")).on_hover_text(undo_hover).clicked() {
                self.undo();
            }
            let redo_hover = redo
                .as_ref()
                .map(|l| format!("redo {l} (Ctrl+Shift+Z or Ctrl+Y)"))
                .unwrap_or_else(|| "nothing to redo".into());
            if ui.add_enabled(redo.is_some(), egui::Button::new("Redo")).on_hover_text(redo_hover).clicked() {
                self.redo();
            }
            ui.separator();
            if let Some(s) = &self.session {
                ui.label(RichText::new(&s.doc.project.spec.name).strong());
                if s.is_dirty() {
                    ui.label(RichText::new("unsaved changes").color(Color32::from_rgb(255, 170, 60)))
                        .on_hover_text("Ctrl+S saves; changes are also autosaved for recovery");
                } else {
                    ui.label(RichText::new("saved").color(Color32::GRAY));
                }
                ui.separator();
            }
            ui.label(RichText::new(&self.status).weak());
        });
    }

    fn scrubber_panel_ui(&mut self, ui: &mut egui::Ui) {
        let Some(s) = &mut self.session else {
            ui.label("No project open.");
            return;
        };
        let input = ScrubberInput {
            frame: s.frame,
            count: s.frame_count(),
            fps: s.doc.project.spec.cameras.first().map(|c| c.fps).unwrap_or(30.0),
            playing: s.playing,
            ready: s.frames_ready(),
        };
        for action in scrubber_ui(ui, &input, &mut self.scrubber) {
            match action {
                ScrubberAction::TogglePlay => s.playing = !s.playing,
                ScrubberAction::Step(d) => s.set_frame(s.frame as i64 + d),
                ScrubberAction::First => s.set_frame(0),
                ScrubberAction::Last => s.set_frame(i64::MAX / 2),
                ScrubberAction::Goto(f) => s.set_frame(f as i64),
            }
        }
    }

    fn messages_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if ui.button("Dismiss").on_hover_text("clear these messages").clicked() {
                self.messages.clear();
            }
            ui.vertical(|ui| {
                for m in self.messages.iter().rev().take(3) {
                    ui.label(RichText::new(m).color(Color32::LIGHT_RED));
                }
                if self.messages.len() > 3 {
                    ui.label(RichText::new(format!("and {} earlier", self.messages.len() - 3)).weak());
                }
            });
        });
    }

    fn side_panel_ui(&mut self, ui: &mut egui::Ui) {
        match self.state.mode {
            Mode::Project => self.project_panel(ui),
            Mode::Landmarks => self.landmark_panel(ui),
            Mode::Calibration => self.calibration_panel(ui),
            Mode::Tracks => self.tracks_panel(ui),
            Mode::Annotate => {
                let actions = match &mut self.session {
                    Some(s) => {
                        egui::ScrollArea::vertical()
                            .id_salt("annotate-panel")
                            .show(ui, |ui| annotate::annotate_panel_ui(ui, s, &mut self.state))
                            .inner
                    }
                    None => Vec::new(),
                };
                for action in actions {
                    self.annotate_action(action);
                }
            }
            Mode::Matches => {
                if let Some(s) = &self.session {
                    let names = s.camera_names();
                    let frame = s.frame;
                    match_panel_ui(ui, &mut self.match_view, &names, frame);
                }
            }
        }
    }

    fn project_panel(&mut self, ui: &mut egui::Ui) {
        let Some(s) = &self.session else { return };
        let input = ProjectPanelInput {
            name: &s.doc.project.spec.name,
            root: &s.doc.project.root,
            cameras: &s.doc.project.spec.cameras,
            sources: s.cameras.iter().map(|c| c.source.as_ref().map(|r| r.as_ref().map_err(String::as_str))).collect(),
            detections: s.box_counts(),
            proxies: s.cameras.iter().map(|c| c.proxy.as_deref()).collect(),
            proxy_job: s.proxy_job.as_ref().map(|j| (j.camera.as_str(), j.done, j.total)),
            seek_in_proxies: self.state.seek_in_proxies,
        };
        let actions = project_panel_ui(ui, &input);
        for action in actions {
            match action {
                ProjectAction::AddVideo => self.add_video_dialog(),
                ProjectAction::AddFrameFolder => self.add_folder_dialog(),
                ProjectAction::SetCameras(after) => {
                    let Some(s) = &self.session else { return };
                    let before = s.doc.project.spec.cameras.clone();
                    self.apply(Edit::SetCameras { before, after });
                }
                ProjectAction::MakeProxies => self.make_proxies(),
                ProjectAction::CancelProxies => {
                    if let Some(job) = self.session.as_ref().and_then(|s| s.proxy_job.as_ref()) {
                        job.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                }
                ProjectAction::SetSeekInProxies(on) => self.state.seek_in_proxies = on,
            }
        }
    }

    fn active_camera_name(&self) -> Option<String> {
        let s = self.session.as_ref()?;
        s.active.or(s.focused).and_then(|i| s.camera_names().get(i).cloned())
    }

    fn landmark_panel(&mut self, ui: &mut egui::Ui) {
        let active = self.active_camera_name();
        let Some(s) = &self.session else { return };
        let cameras = s.camera_names();
        let list = LandmarkList {
            names: &s.doc.project.spec.landmark_names,
            points: &s.doc.landmarks,
            cameras: &cameras,
            selected: s.selected_landmark.as_deref(),
            active_camera: active.as_deref(),
        };
        let actions = landmarks_panel_ui(ui, &list, &mut self.landmark_panel);
        for action in actions {
            self.landmark_action(action);
        }
    }

    fn landmark_action(&mut self, action: LandmarkAction) {
        let Some(s) = &mut self.session else { return };
        self.landmark_panel.error = None;
        match action {
            LandmarkAction::Select(name) => s.selected_landmark = Some(name),
            LandmarkAction::Add(name) => match s.doc.add_landmark_name(&name) {
                Ok(edit) => {
                    self.apply(edit);
                    if let Some(s) = &mut self.session {
                        s.history.seal();
                        s.selected_landmark = Some(name.trim().to_string());
                    }
                    self.landmark_panel.new_name.clear();
                }
                Err(e) => self.landmark_panel.error = Some(e),
            },
            LandmarkAction::Rename { old, new } => match s.doc.rename_landmark(&old, &new) {
                Ok(edit) => {
                    if s.selected_landmark.as_deref() == Some(&old) {
                        s.selected_landmark = Some(new.clone());
                    }
                    self.apply(edit);
                }
                Err(e) => self.landmark_panel.error = Some(e),
            },
            LandmarkAction::Delete(name) => {
                let edit = s.doc.delete_landmark(&name);
                s.selected_landmark = None;
                self.apply(edit);
            }
            LandmarkAction::SkipActive => self.point_in_active(PointSet::Landmarks, Some(ImagePoint::Skipped)),
            LandmarkAction::DeleteActive => self.point_in_active(PointSet::Landmarks, None),
        }
    }

    fn calibration_panel(&mut self, ui: &mut egui::Ui) {
        let active = self.active_camera_name();
        let Some(s) = &self.session else { return };
        let cameras = s.camera_names();
        let views = cameras
            .iter()
            .map(|c| ViewRow {
                camera: c,
                has_intrinsics: s.doc.calibration.camera(c).is_some(),
                focal_px: s.doc.calibration.camera(c).map(|cam| cam.k[(0, 0)]),
                clicks: s.correspondences(c).len(),
                status: s.solves.get(c),
            })
            .collect();
        let input = CalibrationPanelInput {
            world_points: &s.doc.world_points,
            clicks: &s.doc.calibration_clicks,
            cameras: &cameras,
            selected: s.selected_point.as_deref(),
            active_camera: active.as_deref(),
            views,
            flag_residual_px: s.doc.project.spec.params.calibration.pnp_flag_residual_px,
            intrinsics: &s.intrinsics,
            refine: &s.refine,
            current_frame: s.frame,
        };
        let actions = calibration_panel_ui(ui, &input, &mut self.calibration_panel);
        for action in actions {
            self.calibration_action(action);
        }
    }

    /// Solves one view (or all with enough clicks and intrinsics); they then follow their clicks.
    pub fn solve(&mut self, camera: Option<&str>) {
        let Some(s) = &mut self.session else { return };
        let cameras: Vec<String> = match camera {
            Some(c) => vec![c.to_string()],
            None => s
                .camera_names()
                .into_iter()
                .filter(|c| s.correspondences(c).len() >= 4 && s.doc.calibration.camera(c).is_some())
                .collect(),
        };
        if cameras.is_empty() {
            self.status = "no view has 4 clicked points and intrinsics yet".into();
        }
        for c in cameras {
            s.start_live_solve(&c);
        }
        s.sync_solves(&self.worker);
    }

    fn calibration_action(&mut self, action: CalibrationAction) {
        self.calibration_panel.error = None;
        let Some(s) = &mut self.session else { return };
        match action {
            CalibrationAction::Select(name) => s.selected_point = Some(name),
            CalibrationAction::SetWorldPoints(after) => match s.doc.set_world_points(after) {
                Ok(edit) => self.apply(edit),
                Err(e) => self.calibration_panel.error = Some(e),
            },
            CalibrationAction::Preset([w, l, h]) => match s.doc.set_world_points(enclosure_corners(w, l, h)) {
                Ok(edit) => {
                    self.apply(edit);
                    if let Some(s) = &mut self.session {
                        s.history.seal();
                    }
                }
                Err(e) => self.calibration_panel.error = Some(e),
            },
            CalibrationAction::Solve(camera) => self.solve(camera.as_deref()),
            CalibrationAction::EstimateFocal(camera) => {
                let Some(i) = s.camera_names().iter().position(|c| *c == camera) else { return };
                let size = s.image_size(i);
                let points = s.correspondences(&camera);
                self.status = format!("estimating the focal length of {camera} ...");
                s.focal_pending.insert(camera.clone());
                self.worker.job(Job::EstimateFocal(Box::new(super::worker::EstimateFocalRequest {
                    camera,
                    width: size.x as u32,
                    height: size.y as u32,
                    points,
                })));
            }
            CalibrationAction::GuessIntrinsics { camera, hfov_deg } => {
                let Some(i) = s.camera_names().iter().position(|c| *c == camera) else { return };
                let size = s.image_size(i);
                let (w, h) = (size.x as f64, size.y as f64);
                let f = (w / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
                let k = Matrix3::new(f, 0.0, (w - 1.0) / 2.0, 0.0, f, (h - 1.0) / 2.0, 0.0, 0.0, 1.0);
                let cam = Camera::new(&camera, w as u32, h as u32, k);
                let edit = s.doc.set_calibration(cam);
                self.apply(edit);
            }
            CalibrationAction::ChooseChessboardFolder => {
                match rfd::FileDialog::new().set_title("Folder of chessboard images").pick_folder() {
                    Some(dir) => self.calibration_panel.board.folder = Some(dir),
                    None => self.no_dialog(),
                }
            }
            CalibrationAction::DetectChessboard => self.detect_chessboard(),
            CalibrationAction::UseIntrinsics => {
                let IntrinsicsStatus::Done(o) = &s.intrinsics else { return };
                let mut cam = o.result.camera(&o.camera);
                if let Some(old) = s.doc.calibration.camera(&o.camera) {
                    cam.rvec = old.rvec;
                    cam.tvec = old.tvec;
                }
                let spec_size = s.camera_names().iter().position(|c| *c == o.camera).map(|i| s.image_size(i));
                if let Some(size) = spec_size {
                    if size.x as u32 != cam.width || size.y as u32 != cam.height {
                        let msg = format!(
                            "the chessboard images are {}x{} but camera {} records {}x{}; intrinsics not used",
                            cam.width, cam.height, o.camera, size.x, size.y
                        );
                        self.say(msg);
                        return;
                    }
                }
                let edit = s.doc.set_calibration(cam);
                self.apply(edit);
            }
            CalibrationAction::ShowCornerView(i) => self.show_corner_view(i),
            CalibrationAction::Refine => self.refine(),
            CalibrationAction::Import => self.import_dialog(),
            CalibrationAction::Export => self.export_dialog(),
            CalibrationAction::SkipActive => {
                self.point_in_active(PointSet::CalibrationClicks, Some(ImagePoint::Skipped))
            }
            CalibrationAction::DeleteActive => self.point_in_active(PointSet::CalibrationClicks, None),
        }
    }

    /// Reads a calibration file (format by extension) on the worker; its cameras that are in the
    /// project replace theirs, as one undoable edit.
    pub fn import_calibration_file(&mut self, path: PathBuf) {
        self.worker.job(Job::ImportCalibration(path));
    }

    /// Writes the project's calibration to a file (format by extension) on the worker.
    pub fn export_calibration_file(&mut self, path: PathBuf, set: crate::calib::CalibrationSet) {
        self.worker.job(Job::ExportCalibration { path, set });
    }

    /// The chessboard form looks in this folder of images (what "Choose folder..." sets).
    pub fn set_chessboard_folder(&mut self, dir: PathBuf) {
        self.calibration_panel.board.folder = Some(dir);
        self.calibration_panel.board.use_video = false;
    }

    /// The chessboard image shown in the preview window: its path, how many corners are drawn,
    /// and its size once decoded.
    pub fn board_preview(&self) -> Option<(PathBuf, usize, Option<[usize; 2]>)> {
        self.preview.as_ref().map(|p| (p.path.clone(), p.corners.len(), p.texture.as_ref().map(|t| t.size())))
    }

    /// Starts chessboard detection and calibrateCamera on the worker, as the form says.
    pub fn detect_chessboard(&mut self) {
        let Some(s) = &mut self.session else { return };
        let form = self.calibration_panel.board.clone();
        let source = if form.use_video {
            let Some(i) = s.camera_names().iter().position(|c| *c == form.camera) else { return };
            let spec = &s.doc.project.spec.cameras[i];
            let offset = spec.frame_offset;
            let to_source = |f: usize| (f as i64 + offset).max(0) as usize;
            ChessboardSource::Video {
                path: s.doc.project.resolve(&spec.source),
                frames: to_source(form.first_frame)..to_source(form.last_frame.max(form.first_frame + 1)),
            }
        } else {
            let Some(dir) = form.folder.clone() else { return };
            ChessboardSource::ImageFolder(dir)
        };
        let board = Chessboard { cols: form.cols, rows: form.rows, square_m: form.square_mm / 1000.0 };
        s.intrinsics = IntrinsicsStatus::Running { done: 0, total: 0 };
        self.calibration_panel.corner_view = None;
        self.worker.job(Job::Intrinsics(Box::new(IntrinsicsRequest {
            camera: form.camera,
            source,
            board,
            config: s.doc.project.spec.params.calibration.clone(),
        })));
    }

    fn show_corner_view(&mut self, i: usize) {
        let Some(s) = &mut self.session else { return };
        let IntrinsicsStatus::Done(o) = &s.intrinsics else { return };
        let Some(label) = o.result.views_used.get(i) else { return };
        let corners = o.detected.views.iter().find(|v| &v.label == label).map(|v| v.image_points.clone());
        match &o.source {
            ChessboardSource::ImageFolder(dir) => {
                let path = dir.join(label);
                self.preview = Some(BoardPreview {
                    path: path.clone(),
                    texture: None,
                    corners: corners.unwrap_or_default(),
                    error: None,
                });
                self.worker.job(Job::LoadImage(path));
            }
            ChessboardSource::Video { .. } => {
                let frame: Option<i64> = label.strip_prefix("frame ").and_then(|n| n.parse().ok());
                let camera = s.camera_names().iter().position(|c| *c == o.camera);
                if let (Some(frame), Some(camera)) = (frame, camera) {
                    let offset = s.doc.project.spec.cameras[camera].frame_offset;
                    s.set_frame(frame - offset);
                    s.focused = Some(camera);
                }
            }
        }
    }

    /// Starts bundle adjustment of every camera on the worker.
    pub fn refine(&mut self) {
        let Some(s) = &mut self.session else { return };
        let mut cameras = Vec::new();
        let mut left_out = Vec::new();
        for name in s.camera_names() {
            match s.doc.calibration.camera(&name) {
                Some(c) => cameras.push(c.clone()),
                None => left_out.push(name),
            }
        }
        if cameras.is_empty() {
            s.refine = RefineStatus::Failed("no camera is calibrated yet: solve a pose first".into());
            return;
        }
        if !left_out.is_empty() {
            self.status = format!("refining the calibrated cameras; not calibrated, left out: {}", left_out.join(", "));
        }
        let known = s.doc.world_points.iter().map(|p| (p.name.clone(), p.position())).collect();
        let mut observations = Vec::new();
        for (i, cam) in cameras.iter().enumerate() {
            for source in [&s.doc.calibration_clicks, &s.doc.landmarks] {
                for (name, x, y) in source.placed(&cam.name) {
                    observations.push(Observation { camera_index: i, name, pixel: Point2::new(x, y) });
                }
            }
        }
        s.refine = RefineStatus::Running;
        self.worker.job(Job::Refine(Box::new(RefineRequest {
            cameras,
            known,
            observations,
            config: s.doc.project.spec.params.calibration.clone(),
        })));
    }

    fn cameras_ui(&mut self, ui: &mut egui::Ui) {
        let mode = self.state.mode;
        let now = self.now_secs;
        let Some(s) = &mut self.session else { return };
        if s.cameras.is_empty() {
            ui.centered_and_justified(|ui| {
                ui.label("This project has no cameras yet: add a video or a frame folder (Project menu or the panel on the left).")
            });
            return;
        }
        let area = ui.available_rect_before_wrap();
        let indices: Vec<usize> = match s.focused {
            Some(i) => vec![i],
            None => (0..s.cameras.len()).collect(),
        };
        let n = indices.len();
        let cols = (n as f64).sqrt().ceil() as usize;
        let rows = n.div_ceil(cols);
        let cell = Vec2::new(area.width() / cols as f32, area.height() / rows as f32);
        let set = point_set(mode);
        let mut actions: Vec<(usize, CameraViewAction)> = Vec::new();
        let mut hovered = None;
        let mut view_buttons: Vec<(usize, bool, bool)> = Vec::new();
        let names = s.camera_names();
        let annotating = mode == Mode::Annotate;
        let mut box_actions: Vec<(usize, annotate::BoxAction)> = Vec::new();
        for (k, &i) in indices.iter().enumerate() {
            let rect =
                Rect::from_min_size(area.min + Vec2::new((k % cols) as f32 * cell.x, (k / cols) as f32 * cell.y), cell)
                    .shrink(2.0);
            let size = s.image_size(i);
            let name = names[i].clone();
            let mut transform = s.cameras[i].transform.unwrap_or_else(|| ViewTransform::fit(size));
            let mut drag = s.cameras[i].drag.take();
            let voronoi_on = self.state.voronoi.get(&name).copied().unwrap_or(false);
            let voronoi = match voronoi_on.then(|| s.voronoi(i)) {
                Some(Ok(v)) => Ok(Some(VoronoiOverlay { fill: self.state.voronoi_fill, ..v.clone() })),
                Some(Err(e)) => Err(e),
                None => Ok(None),
            };
            let (voronoi, voronoi_problem) = match voronoi {
                Ok(v) => (v, None),
                Err(e) => (None, Some(e)),
            };
            let calibration = s.doc.calibration.camera(&name).filter(|c| is_posed(c));
            let wireframe = match calibration {
                Some(c) if self.state.show_wireframe && !annotating => wireframe_px(c, &s.doc.world_points),
                _ => Vec::new(),
            };
            let projected = match (calibration, mode) {
                (Some(c), Mode::Calibration) => s
                    .doc
                    .world_points
                    .iter()
                    .filter_map(|p| project_in_view(c, &p.position(), 0.0).map(|q| (p.name.clone(), q)))
                    .collect(),
                _ => Vec::new(),
            };
            let solve = s.solves.get(&name).and_then(|st| st.result.as_ref());
            let residuals = match solve {
                Some(Ok(sol)) if mode == Mode::Calibration && self.state.show_residuals => {
                    Some((sol.residuals.as_slice(), self.state.residual_scale))
                }
                _ => None,
            };
            let camera_frame = s.camera_frame(i);
            let detections = if self.state.show_detections {
                s.detections
                    .get(&name)
                    .map(|d| {
                        usize::try_from(camera_frame)
                            .map(|f| d.frame(f))
                            .unwrap_or(&[])
                            .iter()
                            .filter(|b| b.confidence >= self.state.min_detection_confidence as f64)
                            .copied()
                            .collect()
                    })
                    .unwrap_or_default()
            } else {
                Vec::new()
            };
            // Box annotation draws the detector's boxes faintly itself.
            let (detections, model_boxes) =
                if annotating { (Vec::new(), detections) } else { (detections, Vec::new()) };
            let corners = s.board_corners(i);
            // The tracks view shows tracks, not landmarks.
            let landmarks_readonly =
                (set != Some(PointSet::Landmarks) && self.state.show_landmarks && mode != Mode::Tracks && !annotating)
                    .then(|| s.doc.landmarks.by_camera.get(&name))
                    .flatten();
            let editing = set.map(|set| EditablePoints {
                points: s.doc.points(set).by_camera.get(&name),
                selected: s.selected(set).map(String::as_str),
                color: if set == PointSet::Landmarks { LANDMARK_COLOR } else { CLICK_COLOR },
            });
            let rt = &s.cameras[i];
            let status = match (&rt.source, &rt.texture, &rt.frame_error) {
                (None, _, _) => Some("opening the source...".to_string()),
                (Some(Err(e)), _, _) => Some(format!("source unavailable: {e}")),
                (_, _, Some((f, e))) if *f == s.frame => Some(e.clone()),
                (_, None, _) => Some("decoding...".to_string()),
                _ => None,
            };
            let mut caption = String::new();
            if rt.proxy.is_some() {
                // What the view shows is the camera's seeking proxy, not its video.
                caption.push_str("proxy ");
            }
            if rt.shown_frame.is_some_and(|f| f != s.frame) {
                caption.push_str(&format!("(frame {} shown, decoding) ", rt.shown_frame.unwrap_or(0)));
            }
            if let (Mode::Calibration, Some(Ok(sol))) = (mode, solve) {
                caption.push_str(&format!("RMS {:.2} px", sol.rms_px));
            }
            let notice = voronoi_problem.map(|e| {
                let e = e.strip_prefix("geometry: ").unwrap_or(&e).to_string();
                if e.starts_with("no landmarks placed") {
                    format!("Voronoi: {e} yet (Landmarks mode: pick a name, click its position here)")
                } else {
                    format!("Voronoi: {e}")
                }
            });
            let input = CameraViewInput {
                name: &name,
                size_px: size,
                texture: rt.texture.as_ref(),
                status,
                caption,
                notice,
                editing,
                overlays: Overlays {
                    landmarks: landmarks_readonly,
                    detections,
                    residuals,
                    projected,
                    wireframe,
                    corners,
                    voronoi: voronoi.as_ref(),
                    tracks: if mode == Mode::Tracks {
                        track_overlays(s, i, self.state.trail_frames as i64)
                    } else {
                        Vec::new()
                    },
                },
                loupe: (self.state.loupe && set.is_some()).then_some(self.state.loupe_points_per_px),
                labels: s.focused.is_some(),
                external_primary: annotating,
            };
            let out =
                camera_view_ui(ui, rect, ui.scope_id().with(("camera-view", i)), &mut transform, &mut drag, &input);
            if let (true, Ok(frame)) = (annotating, usize::try_from(camera_frame)) {
                let mut box_drag = s.annotate.drag.clone().filter(|(c, _)| *c == i).map(|(_, d)| d);
                let layer = annotate::BoxLayerInput {
                    boxes: annotate::frame_boxes(&s.doc, &name, frame).map(Vec::as_slice),
                    model_boxes: &model_boxes,
                    selected: annotate::selected_in(s, i, frame),
                    size_px: size,
                };
                let done = annotate::box_layer_ui(ui, rect, &out.response, &out.ui_from_image, &mut box_drag, &layer);
                match box_drag {
                    Some(d) => s.annotate.drag = Some((i, d)),
                    None if s.annotate.drag.as_ref().is_some_and(|(c, _)| *c == i) => s.annotate.drag = None,
                    None => {}
                }
                box_actions.extend(done.into_iter().map(|a| (i, a)));
            }
            let rt = &mut s.cameras[i];
            rt.transform = Some(transform);
            rt.drag = drag;
            rt.ui_from_image = Some(out.ui_from_image);
            if out.hovered {
                hovered = Some(i);
            }
            actions.extend(out.actions.into_iter().map(|a| (i, a)));
            // Per-view buttons, top right.
            // Below the camera's name when the view is too narrow for both on one line.
            let below = if rect.width() < 400.0 { 24.0 } else { 2.0 };
            let button_rect = Rect::from_min_size(rect.right_top() + Vec2::new(-196.0, below), Vec2::new(194.0, 20.0));
            let mut fit = false;
            let mut focus = false;
            let mut voronoi_on = self.state.voronoi.get(&name).copied().unwrap_or(false);
            ui.scope_builder(
                egui::UiBuilder::new().max_rect(button_rect).layout(egui::Layout::right_to_left(egui::Align::Center)),
                |ui| {
                    let focus_text = if s.focused.is_some() { "Grid" } else { "Focus" };
                    focus = ui
                        .small_button(focus_text)
                        .on_hover_text(format!("show {name} alone / all views (F, Esc)"))
                        .clicked();
                    fit = ui.small_button("Fit").on_hover_text("fit the image to the view").clicked();
                    if ui
                        .toggle_value(&mut voronoi_on, RichText::new("Voronoi").small())
                        .on_hover_text("landmark Voronoi cells in this view")
                        .changed()
                    {
                        self.state.voronoi.insert(name.clone(), voronoi_on);
                    }
                },
            );
            view_buttons.push((i, fit, focus));
        }
        s.active = hovered.or(s.focused).or(s.active.filter(|a| *a < s.cameras.len()));
        for (i, fit, focus) in view_buttons {
            if fit {
                s.cameras[i].transform = None;
            }
            if focus {
                s.focused = if s.focused.is_some() { None } else { Some(i) };
            }
        }
        for (i, action) in box_actions {
            if let Some(done) = annotate::box_action(s, i, action, now) {
                self.status = done;
            }
        }
        for (i, action) in actions {
            self.view_action(i, action);
        }
    }

    fn view_action(&mut self, camera: usize, action: CameraViewAction) {
        let mode = self.state.mode;
        let advance = self.state.advance_after_place;
        let Some(s) = &mut self.session else { return };
        let name_of_camera = s.camera_names()[camera].clone();
        match action {
            CameraViewAction::ToggleFocus => s.focused = if s.focused.is_some() { None } else { Some(camera) },
            CameraViewAction::Select(name) => {
                if let Some(set) = point_set(mode) {
                    s.select(set, Some(name));
                }
            }
            CameraViewAction::Place { name, x_px, y_px } | CameraViewAction::Move { name, x_px, y_px } => {
                let Some(set) = point_set(mode) else { return };
                let placing = matches!(s.doc.points(set).get(&name_of_camera, &name), None | Some(ImagePoint::Skipped));
                let edit = s.doc.set_point(set, &name_of_camera, &name, Some(ImagePoint::Placed { x_px, y_px }));
                self.apply(edit);
                if let Some(s) = &mut self.session {
                    if placing && advance {
                        if let Some(next) = s.next_unhandled(set, &name_of_camera) {
                            s.select(set, Some(next));
                        }
                    }
                }
            }
        }
    }

    fn dialogs_ui(&mut self, ctx: &egui::Context) {
        if let Some(r) = &self.recovery {
            let when = ago(r.info.saved_at_unix_secs);
            let mut choice = None;
            egui::Modal::new(egui::Id::unique("aviary-recovery")).show(ctx, |ui| {
                ui.heading("Restore unsaved changes?");
                ui.label(format!(
                    "This project has changes from a session that did not save them (autosaved {when}). Restore them, or discard them and keep the saved project?"
                ));
                ui.horizontal(|ui| {
                    if ui.button("Restore").clicked() {
                        choice = Some(true);
                    }
                    if ui.button("Discard").clicked() {
                        choice = Some(false);
                    }
                });
            });
            match choice {
                Some(true) => self.restore_recovery(),
                Some(false) => self.discard_recovery(),
                None => {}
            }
        }
        if self.jobs_dialog {
            let jobs = self.running_jobs();
            let mut choice = None;
            let mut close_now = false;
            egui::Modal::new(egui::Id::unique("aviary-close-jobs")).show(ctx, |ui| {
                // A fixed width: the jobs' lines change as they run (frame numbers), and a
                // modal that grew with them would move its buttons under the pointer.
                ui.set_width(620.0);
                ui.heading("Stop what is running and close?");
                for job in &jobs {
                    ui.label(format!("• {job}"));
                }
                let waiting = self.close_when_stopped;
                if waiting {
                    ui.label("Asked to stop; the app closes as soon as they have.");
                }
                ui.horizontal(|ui| {
                    if ui.button("Stop and close").clicked() {
                        choice = Some(true);
                    }
                    if waiting && ui.button("Close now").clicked() {
                        close_now = true;
                    }
                    if ui.button(if waiting { "Don't close" } else { "Keep working" }).clicked() {
                        choice = Some(false);
                    }
                });
            });
            if close_now {
                self.jobs_dialog = false;
                self.allow_close = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            match choice {
                Some(true) => {
                    self.jobs_dialog = false;
                    self.stop_jobs();
                    self.close_when_stopped = true;
                    self.status = "stopping, then closing…".into();
                }
                Some(false) => {
                    self.jobs_dialog = false;
                    self.close_when_stopped = false;
                }
                None if jobs.is_empty() => self.jobs_dialog = false,
                None => {}
            }
        }
        if self.close_dialog {
            let jobs = self.running_jobs();
            let mut choice = None;
            egui::Modal::new(egui::Id::unique("aviary-close")).show(ctx, |ui| {
                ui.set_width(620.0);
                ui.heading("Save changes before closing?");
                for job in &jobs {
                    ui.label(format!("Closing also stops {job}."));
                }
                ui.horizontal(|ui| {
                    if ui.button("Save and close").clicked() {
                        choice = Some(0);
                    }
                    if ui.button("Close without saving").clicked() {
                        choice = Some(1);
                    }
                    if ui.button("Cancel").clicked() {
                        choice = Some(2);
                    }
                });
            });
            match choice {
                Some(0) => {
                    self.close_dialog = false;
                    self.close_after_save = true;
                    self.save();
                }
                Some(1) => {
                    self.close_dialog = false;
                    if let Some(root) = self.project_dir() {
                        if let Err(e) = discard_recovery(&root) {
                            self.say(format!("{e:#}"));
                        }
                    }
                    self.stop_jobs();
                    self.close_when_stopped = true;
                }
                Some(_) => self.close_dialog = false,
                None => {}
            }
        }
        if let Some(p) = &mut self.preview {
            let mut open = true;
            // Over the camera views, clear of the side panel's controls.
            let corner = ctx.content_rect().right_top() + Vec2::new(-540.0, 60.0);
            egui::Window::new("Chessboard corners")
                .open(&mut open)
                .default_pos(corner)
                .default_size([520.0, 360.0])
                .show(ctx, |ui| {
                    ui.label(p.path.display().to_string());
                    if let Some(e) = &p.error {
                        ui.colored_label(Color32::LIGHT_RED, e);
                    }
                    if let Some(tex) = &p.texture {
                        let size = tex.size_vec2();
                        let avail = ui.available_size().max(Vec2::splat(100.0));
                        let scale = (avail.x / size.x).min(avail.y / size.y);
                        let (rect, _) = ui.allocate_exact_size(size * scale, egui::Sense::hover());
                        let painter = ui.painter_at(rect);
                        painter.image(
                            tex.id(),
                            rect,
                            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                            Color32::WHITE,
                        );
                        let t = egui::emath::RectTransform::from_to(super::views::camera::image_rect_px(size), rect);
                        let pts: Vec<Pos2> =
                            p.corners.iter().map(|c| t.transform_pos(Pos2::new(c[0] as f32, c[1] as f32))).collect();
                        painter.add(egui::Shape::line(
                            pts.clone(),
                            egui::Stroke::new(1.0, Color32::from_rgb(90, 160, 255)),
                        ));
                        for q in pts {
                            painter.circle_stroke(q, 3.0, egui::Stroke::new(1.5, Color32::YELLOW));
                        }
                    }
                });
            if !open {
                self.preview = None;
            }
        }
    }

    fn close_request(&mut self, ctx: &egui::Context) {
        if self.close_when_stopped && self.running_jobs().is_empty() {
            self.close_when_stopped = false;
            self.allow_close = true;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if !ctx.input(|i| i.viewport().close_requested()) || self.allow_close {
            return;
        }
        if self.is_dirty() {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.close_dialog = true;
        } else if !self.running_jobs().is_empty() {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.jobs_dialog = true;
        }
    }

    /// Whether the app has let its window close (after the questions closing asks).
    pub fn closing(&self) -> bool {
        self.allow_close
    }

    /// The long jobs closing the app would stop, in words (empty when none runs).
    pub fn running_jobs(&self) -> Vec<String> {
        let Some(s) = &self.session else { return Vec::new() };
        let mut jobs = Vec::new();
        if let RunStatus::Running { frames_done, frames_total, vote_passes, .. } = &s.run_status {
            jobs.push(match vote_passes {
                Some((done, passes)) => {
                    format!(
                        "a run, in its identity vote ({done} of {passes} passes done; a stopped run writes nothing)"
                    )
                }
                None => format!("a run, at frame {frames_done} of {frames_total} (a stopped run writes nothing)"),
            });
        }
        if let DetectStatus::Running { camera, frames_done, frames_total, .. } = &s.detect_status {
            jobs.push(format!(
                "box detection of {camera}, at frame {frames_done} of {frames_total} (the frames detected so far are kept)"
            ));
        }
        if let Some(p) = &s.proxy_job {
            jobs.push(format!(
                "the seeking proxy of {}, at frame {} of {} (made again next time)",
                p.camera, p.done, p.total
            ));
        }
        jobs
    }

    /// Asks every long job to stop at its next frame.
    fn stop_jobs(&mut self) {
        let Some(s) = &self.session else { return };
        if let RunStatus::Running { cancel, .. } = &s.run_status {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        if let DetectStatus::Running { cancel, .. } = &s.detect_status {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        if let Some(p) = &s.proxy_job {
            p.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }

    fn smoke_step(&mut self, ctx: &egui::Context) {
        let ready = self.session.as_ref().map(|s| s.frames_ready() && !s.cameras.is_empty());
        let Some(run) = &mut self.smoke else { return };
        ctx.request_repaint();
        let waited = run.started.elapsed().as_secs();
        let ready = match ready {
            Some(r) => r || waited > SMOKE_READY_TIMEOUT_SECS,
            // No project: ready at once (unless one is being opened).
            None => !self.status.starts_with("opening") || waited > SMOKE_READY_TIMEOUT_SECS,
        };
        // (Once playing, the frame shown changes all the time.)
        if !ready && !run.play_started {
            return;
        }
        run.frames_after_ready = run.frames_after_ready.saturating_add(1);
        if let (Some(_), Some(s)) = (&run.options.play, &mut self.session) {
            if !run.play_started {
                run.play_started = true;
                s.frame = 0;
                s.playing = true;
            }
            let due = run.rss.last().map_or(0, |l| l.frame - l.frame % PLAY_RSS_EVERY + PLAY_RSS_EVERY);
            if s.frame >= due {
                if let Some(rss_mib) = crate::bench::rss_mib() {
                    run.rss.push(crate::bench::RssSample { frame: s.frame, rss_mib });
                }
            }
            let at_end = !s.playing && s.frame + 1 >= s.frame_count() && s.frames_ready();
            if !at_end {
                return;
            }
        }
        if let (Some(play), Some(s), false) = (&run.options.play, &self.session, run.play_done) {
            run.play_done = true;
            if let Some(path) = &play.rss_csv {
                match crate::io::write_csv_streamed(path, "frame,rss_mib", || run.rss.iter().copied()) {
                    Ok(()) => eprintln!("{} memory samples written to {}", run.rss.len(), path.display()),
                    Err(e) => eprintln!("error: {e:#}"),
                }
            }
            let memory = match (run.rss.first(), run.rss.last()) {
                (Some(first), Some(last)) => format!(
                    ": resident memory {:.1} MiB at frame {}, {:.1} MiB at frame {}",
                    first.rss_mib, first.frame, last.rss_mib, last.frame
                ),
                _ => String::new(),
            };
            eprintln!("played frames 0..{}{memory}", s.frame_count());
            if run.options.screenshot.is_none() {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                return;
            }
        }
        if let Some(rx) = &run.shot {
            if let Ok(image) = rx.try_recv() {
                if let Some(path) = &run.options.screenshot {
                    match super::worker::write_png(path, &image) {
                        Ok(()) => eprintln!("screenshot written to {}", path.display()),
                        Err(e) => eprintln!("error: {e:#}"),
                    }
                }
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            return;
        }
        // (A played-through project exits once it has reached its last frame.)
        if run.play_done || run.frames_after_ready >= run.options.exit_after_frames.max(1) {
            if run.options.screenshot.is_some() {
                let (tx, rx) = crossbeam_channel::bounded(1);
                let wake = ctx.clone();
                ctx.request_screenshot(move |image| {
                    let _ = tx.send(image);
                    wake.request_repaint();
                });
                run.shot = Some(rx);
            } else {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    /// Saves the preferences now (at exit).
    pub fn save_state_now(&mut self) {
        if let Some(dir) = &self.config_dir {
            if let Err(e) = self.state.save(dir) {
                eprintln!("error: cannot remember the interface settings: {e:#}");
            }
        }
    }
}

/// The loaded run's tracks reprojected into camera `i` (selected tracks with their trails, the
/// others only where they are now).
pub fn track_overlays(s: &Session, i: usize, trail_frames: i64) -> Vec<super::views::camera::TrackOverlay> {
    use super::views::tracks3d::{track_color, trail};
    let (Some(run), Some(name)) = (&s.run, s.camera_names().get(i).cloned()) else { return Vec::new() };
    let Some(cam) = s.doc.calibration.camera(&name).filter(|c| is_posed(c)) else { return Vec::new() };
    let frame = s.frame as i64;
    let project = |p: &nalgebra::Point3<f64>| cam.project(p).map(|q| [q.x, q.y]);
    run.tracks
        .iter()
        .filter_map(|t| {
            let selected = s.selected_tracks.contains(&t.track_id);
            let current_px = t.at(frame).and_then(|r| project(&nalgebra::Point3::new(r.x, r.y, r.z)));
            let trail_px: Vec<[f64; 2]> =
                if selected { trail(t, frame, trail_frames).filter_map(|p| project(&p)).collect() } else { Vec::new() };
            (current_px.is_some() || !trail_px.is_empty()).then(|| super::views::camera::TrackOverlay {
                track_id: t.track_id,
                color: track_color(t.track_id),
                trail_px,
                current_px,
                selected,
            })
        })
        .collect()
}

/// The point set a mode edits.
fn point_set(mode: Mode) -> Option<PointSet> {
    match mode {
        Mode::Project => None,
        Mode::Landmarks => Some(PointSet::Landmarks),
        Mode::Calibration => Some(PointSet::CalibrationClicks),
        Mode::Tracks | Mode::Matches | Mode::Annotate => None,
    }
}

impl eframe::App for AviaryApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn on_exit(&mut self) {
        self.save_state_now();
    }
}

/// Why a run found no tracks, from its summary.
fn no_tracks_message(summary: &serde_json::Value) -> String {
    let count = |path: &str| summary.pointer(path).and_then(serde_json::Value::as_u64).unwrap_or(0);
    let initial = count("/matching/all_pairs/counts/initial");
    if initial > 0 && count("/matching/all_pairs/counts/kept") == 0 {
        return format!(
            "This run found no tracks: all {initial} SIFT matches between the cameras were rejected (by the landmark \
             and epipolar rules), so no box was seen as the same bird in two views. Check that the cameras see the \
             same birds in these frames, their boxes (Detections overlay) and the calibration; the Report tab \
             shows the rejections per pair."
        );
    }
    let (boxes, unpairable) = (count("/matching/boxes"), count("/matching/unpairable_boxes"));
    if unpairable > 0 && unpairable * 2 >= boxes {
        return format!(
            "This run found no tracks: {unpairable} of the {boxes} boxes have no box in another view near their \
             epipolar line, so no box could be seen as the same bird in two views. Check that the cameras see the \
             same birds in these frames, their boxes (Detections overlay) and the calibration (Calibration mode \
             shows its reprojection); a looser 'box-centre max Sampson' (Parameters, Matching) suits a rough \
             calibration."
        );
    }
    "This run found no tracks: too few frames or detections. Run more frames, or check the detections (Project \
     mode) and the calibration."
        .into()
}
