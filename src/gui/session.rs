//! An open project in the app: the [`Document`] and its [`History`], the cameras' runtime state
//! (sources, textures, zoom/pan), the synchronized frame, selections, and the state derived from
//! the document in the background (PnP solutions, chessboard and refinement jobs). It keeps the
//! worker in step with the document (sources, live solves, autosave).

use super::document::{Document, Edit, History, PointSet};
use super::runs::{LoadedRun, RunEntry, RunStatus};
use super::views::calibration::{IntrinsicsStatus, RefineStatus, SolveStatus};
use super::views::camera::{DragState, ViewTransform, VoronoiOverlay};
use super::worker::{FrameCommand, Job, SolveRequest, Worker};
use crate::calib::extrinsics::PointCorrespondence;
use crate::detect::DetectionTable;
use crate::geometry::Camera;
use crate::landmarks::{BoundedVoronoi, Landmark2d};
use crate::project::{CameraSpec, ImagePoint};
use crate::video::SourceInfo;
use egui::emath::RectTransform;
use egui::Vec2;
use nalgebra::Point2;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// One camera's runtime state.
pub struct CameraRuntime {
    pub name: String,
    /// The opened source or why it failed; `None` while opening.
    pub source: Option<Result<SourceInfo, String>>,
    pub texture: Option<egui::TextureHandle>,
    /// The project frame the texture shows.
    pub shown_frame: Option<usize>,
    /// A frame that could not be decoded, and why.
    pub frame_error: Option<(usize, String)>,
    pub transform: Option<ViewTransform>,
    pub drag: Option<DragState>,
    /// The last drawn view's mapping (for tests and key handling).
    pub ui_from_image: Option<RectTransform>,
    /// The seeking proxy shown instead of the source (`video::proxy`), if any.
    pub proxy: Option<PathBuf>,
    requested: Option<usize>,
}

impl CameraRuntime {
    fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            source: None,
            texture: None,
            shown_frame: None,
            frame_error: None,
            transform: None,
            drag: None,
            ui_from_image: None,
            proxy: None,
            requested: None,
        }
    }

    pub fn info(&self) -> Option<&SourceInfo> {
        self.source.as_ref().and_then(|s| s.as_ref().ok())
    }
}

/// A job over the cameras running from the app (seeking proxies, reading leg bands).
pub struct CameraJobStatus {
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// The camera being encoded, frames done and in all (from the last progress report).
    pub camera: String,
    pub done: usize,
    pub total: usize,
}

impl CameraJobStatus {
    pub fn new(cancel: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Self {
        Self { cancel, camera: String::new(), done: 0, total: 0 }
    }

    /// A progress report from the job.
    pub fn heard(&mut self, camera: String, done: usize, total: usize) {
        (self.camera, self.done, self.total) = (camera, done, total);
    }
}

/// A view's Voronoi overlay and the landmarks it was built from (or why it could not be).
struct VoronoiCache {
    sites: Vec<(String, f64, f64)>,
    overlay: Result<VoronoiOverlay, String>,
}

/// What a live PnP solve was last asked with.
#[derive(Debug, Clone, PartialEq)]
struct SolveInputs {
    intrinsics: Camera,
    points: Vec<(String, [f64; 3], [f64; 2])>,
}

pub struct Session {
    pub doc: Document,
    pub history: History,
    pub cameras: Vec<CameraRuntime>,
    /// Synchronized project frame.
    pub frame: usize,
    pub playing: bool,
    pub last_advance_secs: f64,
    pub focused: Option<usize>,
    /// The view keys act on: the hovered view, else the focused one.
    pub active: Option<usize>,
    pub selected_landmark: Option<String>,
    pub selected_point: Option<String>,
    pub solves: BTreeMap<String, SolveStatus>,
    /// Views whose focal-length estimate is on the worker.
    pub focal_pending: std::collections::BTreeSet<String>,
    solve_inputs: BTreeMap<String, SolveInputs>,
    next_key: u64,
    pub detections: BTreeMap<String, DetectionTable>,
    generation: u64,
    sent_cameras: Option<Vec<CameraSpec>>,
    /// Seeking proxies being made for this project, if any.
    pub proxy_job: Option<CameraJobStatus>,
    /// Leg bands being read for this project, if so.
    pub bands_job: Option<CameraJobStatus>,
    /// Whether the status line has said which cameras lack a seeking proxy.
    pub proxy_hint_given: bool,
    /// Whether the frame thread was last told to show the cameras' seeking proxies.
    sent_use_proxies: bool,
    /// The sources are to be opened again at the next sync.
    reopen: bool,
    /// The calibration changed through a live solve (not an edit) since the last save.
    pub derived_dirty: bool,
    derived_version: u64,
    /// Bumped by every change; autosave writes when it differs from `autosaved`.
    pub change: u64,
    pub autosaved: u64,
    pub last_change_secs: f64,
    /// A save in flight: (history state, derived version) it writes.
    pub saving: Option<(Option<u64>, u64)>,
    pub intrinsics: IntrinsicsStatus,
    pub refine: RefineStatus,
    /// Per camera: the last Voronoi overlay built.
    voronoi: BTreeMap<String, VoronoiCache>,
    /// The project's run folders, newest first.
    pub runs: Vec<RunEntry>,
    /// The run whose results are shown.
    pub run: Option<LoadedRun>,
    /// A run folder being read.
    pub run_loading: Option<std::path::PathBuf>,
    /// A run started from the app.
    pub run_status: RunStatus,
    /// A detection started from the app.
    pub detect_status: super::runs::DetectStatus,
    /// Tracks selected in the 3D view, the timeline or the lists.
    pub selected_tracks: std::collections::BTreeSet<u64>,
    /// The 3D view's camera (`None`: fit to the scene when next drawn).
    pub orbit: Option<super::views::tracks3d::Orbit>,
    /// Where the 3D view was last drawn (for tests and picking).
    pub view3d_rect: Option<egui::Rect>,
    /// The ID-switch review event under review (index in the run's list of events).
    pub review_candidate: Option<usize>,
    /// Which review events the list shows (and N / P step through).
    pub review_filter: super::views::review::ReviewFilter,
    /// Where a segment to delete starts.
    pub segment_start: Option<i64>,
    /// Where the swimlanes were last drawn.
    pub lanes_rect: Option<egui::Rect>,
    /// Box annotation: the selected box, a box drag, the export form.
    pub annotate: super::views::annotate::AnnotateState,
}

impl Session {
    pub fn new(doc: Document, history: History) -> Self {
        let cameras = doc.project.spec.cameras.iter().map(|c| CameraRuntime::new(&c.name)).collect();
        Self {
            doc,
            history,
            cameras,
            frame: 0,
            playing: false,
            last_advance_secs: 0.0,
            focused: None,
            active: None,
            selected_landmark: None,
            selected_point: None,
            solves: BTreeMap::new(),
            focal_pending: Default::default(),
            solve_inputs: BTreeMap::new(),
            next_key: 0,
            detections: BTreeMap::new(),
            generation: 0,
            sent_cameras: None,
            sent_use_proxies: false,
            reopen: false,
            proxy_job: None,
            bands_job: None,
            proxy_hint_given: false,
            derived_dirty: false,
            derived_version: 0,
            change: 0,
            autosaved: 0,
            last_change_secs: 0.0,
            saving: None,
            intrinsics: IntrinsicsStatus::Idle,
            refine: RefineStatus::Idle,
            voronoi: BTreeMap::new(),
            runs: Vec::new(),
            run: None,
            run_loading: None,
            run_status: RunStatus::Idle,
            detect_status: Default::default(),
            selected_tracks: Default::default(),
            orbit: None,
            view3d_rect: None,
            review_candidate: None,
            review_filter: Default::default(),
            segment_start: None,
            lanes_rect: None,
            annotate: Default::default(),
        }
    }

    pub fn is_dirty(&self) -> bool {
        self.history.is_dirty() || self.derived_dirty
    }

    fn changed(&mut self, now_secs: f64) {
        self.change += 1;
        self.last_change_secs = now_secs;
    }

    /// Applies an edit through the history; returns whether it changed anything.
    pub fn apply(&mut self, edit: Edit, now_secs: f64) -> bool {
        let applied = self.history.apply(&mut self.doc, edit);
        if applied {
            self.changed(now_secs);
        }
        applied
    }

    pub fn undo(&mut self, now_secs: f64) -> Option<Edit> {
        let e = self.history.undo(&mut self.doc);
        if e.is_some() {
            self.changed(now_secs);
        }
        e
    }

    pub fn redo(&mut self, now_secs: f64) -> Option<Edit> {
        let e = self.history.redo(&mut self.doc);
        if e.is_some() {
            self.changed(now_secs);
        }
        e
    }

    /// Sends a save of the current state.
    pub fn save(&mut self, worker: &Worker) {
        self.history.seal();
        self.saving = Some((self.history.current(), self.derived_version));
        // The state being saved needs no recovery copy (the save removes the old one).
        self.autosaved = self.change;
        worker.job(Job::Save { doc: Box::new(self.doc.clone()), serial: self.history.current() });
    }

    /// The save sent with `serial` finished.
    pub fn saved(&mut self, serial: Option<u64>) {
        self.history.mark_saved(serial);
        if let Some((_, derived)) = self.saving.take() {
            if derived == self.derived_version {
                self.derived_dirty = false;
            }
        }
        self.autosaved = self.change;
    }

    pub fn camera_names(&self) -> Vec<String> {
        self.doc.project.spec.cameras.iter().map(|c| c.name.clone()).collect()
    }

    /// Detector boxes loaded for each camera, in project order.
    pub fn box_counts(&self) -> Vec<usize> {
        let count = |c: &CameraSpec| self.detections.get(&c.name).map(|d| d.frames.values().map(Vec::len).sum());
        self.doc.project.spec.cameras.iter().map(|c| count(c).unwrap_or(0)).collect()
    }

    pub fn spec(&self, camera: usize) -> Option<&CameraSpec> {
        self.doc.project.spec.cameras.get(camera)
    }

    /// The image size of a camera: its source's, else what project.toml says.
    pub fn image_size(&self, camera: usize) -> Vec2 {
        match (self.cameras.get(camera).and_then(CameraRuntime::info), self.spec(camera)) {
            (Some(i), _) => Vec2::new(i.width as f32, i.height as f32),
            (None, Some(s)) => Vec2::new(s.width as f32, s.height as f32),
            (None, None) => Vec2::new(1.0, 1.0),
        }
    }

    /// Number of synchronized frames: the shortest camera after offsets. Without any usable
    /// source (a project of detections only) the frames that have detections or trajectories.
    pub fn frame_count(&self) -> usize {
        let decoded = self
            .cameras
            .iter()
            .zip(&self.doc.project.spec.cameras)
            .filter_map(|(rt, spec)| rt.info().map(|i| (i.frame_count as i64 - spec.frame_offset).max(0) as usize))
            .min();
        decoded.unwrap_or_else(|| {
            let detected = self.detections.values().filter_map(|d| d.frames.keys().next_back().map(|f| f + 1)).max();
            let tracked =
                self.run.as_ref().and_then(|r| r.rows.iter().map(|p| p.frame).max()).map(|f| f.max(0) as usize + 1);
            detected.unwrap_or(0).max(tracked.unwrap_or(0))
        })
    }

    /// Whether every usable view shows the current frame (or knows it cannot).
    pub fn frames_ready(&self) -> bool {
        self.cameras.iter().all(|c| match &c.source {
            None => false,
            Some(Err(_)) => true,
            Some(Ok(_)) => {
                c.shown_frame == Some(self.frame) || c.frame_error.as_ref().is_some_and(|(f, _)| *f == self.frame)
            }
        })
    }

    pub fn set_frame(&mut self, frame: i64) {
        let n = self.frame_count();
        if n == 0 {
            return;
        }
        self.frame = frame.clamp(0, n as i64 - 1) as usize;
    }

    /// The camera's own frame index for the current project frame.
    pub fn camera_frame(&self, camera: usize) -> i64 {
        self.frame as i64 + self.spec(camera).map(|c| c.frame_offset).unwrap_or(0)
    }

    /// Keeps the frame thread's sources in step with the document's cameras.
    /// `use_proxies`: show the cameras' ready seeking proxies instead of their videos.
    pub fn sync_sources(&mut self, worker: &Worker, use_proxies: bool) {
        let cameras = &self.doc.project.spec.cameras;
        if self.sent_cameras.as_ref() == Some(cameras) && self.sent_use_proxies == use_proxies && !self.reopen {
            return;
        }
        self.reopen = false;
        // Keep the runtime state of cameras that are still there (by name).
        let mut old: Vec<CameraRuntime> = std::mem::take(&mut self.cameras);
        self.cameras = cameras
            .iter()
            .map(|c| match old.iter().position(|r| r.name == c.name) {
                Some(i) => {
                    let mut r = old.swap_remove(i);
                    r.requested = None;
                    r
                }
                None => CameraRuntime::new(&c.name),
            })
            .collect();
        let source_changed = |c: &CameraSpec| {
            self.sent_cameras.as_ref().and_then(|s| s.iter().find(|o| o.name == c.name)).map(|o| &o.source)
                != Some(&c.source)
        };
        for (rt, c) in self.cameras.iter_mut().zip(cameras) {
            if source_changed(c) {
                rt.source = None;
            }
        }
        self.generation += 1;
        self.sent_cameras = Some(cameras.clone());
        self.sent_use_proxies = use_proxies;
        worker.frames(FrameCommand::SetSources {
            generation: self.generation,
            root: self.doc.project.root.clone(),
            cameras: cameras.clone(),
            use_proxies,
        });
        if self.focused.is_some_and(|f| f >= self.cameras.len()) {
            self.focused = None;
        }
        self.active = None;
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The frame thread reported the sources it opened.
    pub fn sources_opened(
        &mut self,
        generation: u64,
        infos: Vec<Result<SourceInfo, String>>,
        proxies: Vec<Option<PathBuf>>,
    ) {
        if generation != self.generation {
            return;
        }
        for ((rt, info), proxy) in self.cameras.iter_mut().zip(infos).zip(proxies) {
            rt.source = Some(info);
            rt.proxy = proxy;
            rt.requested = None;
        }
        let n = self.frame_count();
        if n > 0 && self.frame >= n {
            self.frame = n - 1;
        }
    }

    /// Asks for the current frame of every camera that does not have it yet.
    pub fn request_frames(&mut self, worker: &Worker) {
        let (generation, frame) = (self.generation, self.frame);
        for (i, rt) in self.cameras.iter_mut().enumerate() {
            if rt.info().is_some() && rt.requested != Some(frame) {
                worker.frames(FrameCommand::Load { generation, camera: i, frame });
                rt.requested = Some(frame);
            }
        }
    }

    /// Opens the cameras' sources again at the next sync (a proxy was made or removed); the
    /// views keep what they show until the new sources answer.
    pub fn reopen_sources(&mut self) {
        self.reopen = true;
    }

    /// The known points clicked in a camera, as PnP input.
    pub fn correspondences(&self, camera: &str) -> Vec<PointCorrespondence> {
        self.doc
            .world_points
            .iter()
            .filter_map(|wp| match self.doc.calibration_clicks.get(camera, &wp.name) {
                Some(ImagePoint::Placed { x_px, y_px }) => Some(PointCorrespondence {
                    name: wp.name.clone(),
                    point_in_world: wp.position(),
                    pixel: Point2::new(x_px, y_px),
                }),
                _ => None,
            })
            .collect()
    }

    /// Makes a view's pose follow its clicks (and solves it now).
    pub fn start_live_solve(&mut self, camera: &str) {
        self.solves.entry(camera.to_string()).or_default().live = true;
        self.solve_inputs.remove(camera);
    }

    /// Sends a PnP solve for every live view whose inputs changed.
    pub fn sync_solves(&mut self, worker: &Worker) {
        let live: Vec<String> = self.solves.iter().filter(|(_, s)| s.live).map(|(c, _)| c.clone()).collect();
        for camera in live {
            let Some(intrinsics) = self.doc.calibration.camera(&camera).cloned() else {
                let status = self.solves.get_mut(&camera).expect("listed above");
                status.pending = None;
                status.result = Some(Err(format!(
                    "{camera} has no intrinsics yet: calibrate with a chessboard, import a calibration, or guess"
                )));
                self.solve_inputs.remove(&camera);
                continue;
            };
            let points = self.correspondences(&camera);
            let mut pose_free = intrinsics.clone();
            pose_free.rvec = nalgebra::Vector3::zeros();
            pose_free.tvec = nalgebra::Vector3::zeros();
            let inputs = SolveInputs {
                intrinsics: pose_free,
                points: points
                    .iter()
                    .map(|p| (p.name.clone(), p.point_in_world.coords.into(), [p.pixel.x, p.pixel.y]))
                    .collect(),
            };
            if self.solve_inputs.get(&camera) == Some(&inputs) {
                continue;
            }
            self.next_key += 1;
            let key = self.next_key;
            self.solves.get_mut(&camera).expect("listed above").pending = Some(key);
            self.solve_inputs.insert(camera.clone(), inputs);
            worker.job(Job::Solve(Box::new(SolveRequest { camera, intrinsics, points, key })));
        }
    }

    /// A PnP answer arrived; a successful one moves the camera's pose (derived state, not an edit:
    /// undoing the clicks re-solves).
    pub fn pose_solved(
        &mut self,
        camera: &str,
        key: u64,
        result: Result<crate::calib::extrinsics::PoseSolution, String>,
        now_secs: f64,
    ) {
        let Some(status) = self.solves.get_mut(camera) else { return };
        if status.pending != Some(key) {
            return;
        }
        status.pending = None;
        let moved_pose = result.as_ref().ok().map(|sol| (sol.rvec, sol.tvec));
        status.result = Some(result);
        if let Some((rvec, tvec)) = moved_pose {
            if let Some(cam) = self.doc.calibration.cameras.iter_mut().find(|c| c.name == camera) {
                let rvec = nalgebra::Vector3::from(rvec);
                let tvec = nalgebra::Vector3::from(tvec);
                if cam.rvec != rvec || cam.tvec != tvec {
                    cam.rvec = rvec;
                    cam.tvec = tvec;
                    self.derived_dirty = true;
                    self.derived_version += 1;
                    self.changed(now_secs);
                }
            }
        }
    }

    /// The bounded Voronoi diagram of a view's placed landmarks, rebuilt when they change (so it
    /// follows a dragged landmark every frame).
    pub fn voronoi(&mut self, camera: usize) -> Result<&VoronoiOverlay, String> {
        let name = self.camera_names().get(camera).cloned().ok_or("no such camera")?;
        let size = self.image_size(camera);
        let placed = self.doc.landmarks.placed(&name);
        let fresh = self.voronoi.get(&name).is_some_and(|c| c.sites == placed);
        if !fresh {
            let sites: Vec<Landmark2d> =
                placed.iter().map(|(n, x, y)| Landmark2d { name: n.clone(), x_px: *x, y_px: *y }).collect();
            let overlay = BoundedVoronoi::new(&sites, size.x as u32, size.y as u32)
                .map(|v| VoronoiOverlay {
                    cells: v.cells().iter().map(|c| (c.name.clone(), c.polygon_px.clone())).collect(),
                    vertices_px: v.vertices_px(),
                    fill: false,
                })
                .map_err(|e| format!("{e:#}"));
            self.voronoi.insert(name.clone(), VoronoiCache { sites: placed, overlay });
        }
        match &self.voronoi[&name].overlay {
            Ok(v) => Ok(v),
            Err(e) => Err(e.clone()),
        }
    }

    /// The chessboard corners found in a camera's current frame by the last video-segment
    /// intrinsics run (they are drawn over the view).
    pub fn board_corners(&self, camera: usize) -> Option<&[[f64; 2]]> {
        let IntrinsicsStatus::Done(o) = &self.intrinsics else { return None };
        let is_video = matches!(o.source, super::worker::ChessboardSource::Video { .. });
        if !is_video || self.camera_names().get(camera) != Some(&o.camera) {
            return None;
        }
        let label = format!("frame {}", self.camera_frame(camera));
        o.detected.views.iter().find(|v| v.label == label).map(|v| v.image_points.as_slice())
    }

    /// Whether any background answer is still awaited.
    pub fn busy(&self) -> bool {
        self.saving.is_some()
            || self.solves.values().any(|s| s.pending.is_some())
            || !self.focal_pending.is_empty()
            || matches!(self.intrinsics, IntrinsicsStatus::Running { .. })
            || matches!(self.refine, RefineStatus::Running)
            || self.run_status.is_running()
            || self.detect_status.is_running()
            || self.run_loading.is_some()
            || self.annotate.export == super::views::annotate::ExportStatus::Running
            || self.proxy_job.is_some()
    }

    /// The point set edited in a mode.
    pub fn selected(&self, set: PointSet) -> Option<&String> {
        match set {
            PointSet::Landmarks => self.selected_landmark.as_ref(),
            PointSet::CalibrationClicks => self.selected_point.as_ref(),
        }
    }

    pub fn select(&mut self, set: PointSet, name: Option<String>) {
        match set {
            PointSet::Landmarks => self.selected_landmark = name,
            PointSet::CalibrationClicks => self.selected_point = name,
        }
    }

    /// The names of a point set, in list order.
    pub fn names(&self, set: PointSet) -> Vec<String> {
        match set {
            PointSet::Landmarks => self.doc.project.spec.landmark_names.clone(),
            PointSet::CalibrationClicks => self.doc.world_points.iter().map(|p| p.name.clone()).collect(),
        }
    }

    /// After the selected name was handled in `camera`, the next name (in list order, wrapping)
    /// that `camera` has neither placed nor skipped.
    pub fn next_unhandled(&self, set: PointSet, camera: &str) -> Option<String> {
        let names = self.names(set);
        let start = self.selected(set).and_then(|s| names.iter().position(|n| n == s)).map(|i| i + 1).unwrap_or(0);
        let points = self.doc.points(set);
        (0..names.len()).map(|k| &names[(start + k) % names.len()]).find(|n| points.get(camera, n).is_none()).cloned()
    }
}
