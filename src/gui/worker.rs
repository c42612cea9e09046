//! Background threads: the UI thread only draws and handles input. It sends commands and drains
//! [`Event`]s each frame; every event wakes it with `request_repaint`.
//!
//! - The frame thread owns the frame sources, a decoded-frame cache ([`FrameCache`]) and reads
//!   ahead (and a little behind) of the frames asked for while it has nothing else to do.
//! - The job thread opens and saves projects, probes sources, solves poses (PnP, coalesced per
//!   camera so a drag only solves the newest clicks) and runs imports/exports; long jobs
//!   (chessboard intrinsics, bundle adjustment) get a thread of their own.
//! - The match thread runs the engine's matching of one camera pair in one frame for the match
//!   view; of several waiting requests only the newest is computed.

use super::document::{discard_recovery, load_recovery, Document, Recovery};
use super::frame_cache::{FrameCache, FrameKey};
use super::runs::{list_runs, load_run, LoadedRun, RunEntry};
use super::state::State;
use crate::calib::bundle::{adjust, BundleReport, Observation};
use crate::calib::extrinsics::{estimate_focal_and_pose, solve_pose, FocalEstimate, PointCorrespondence, PoseSolution};
use crate::calib::intrinsics::IntrinsicsResult;
use crate::calib::intrinsics::{calibrate, corners_from_images, corners_from_video, Chessboard, DetectedCorners};
use crate::calib::CalibrationSet;
use crate::config::CalibrationConfig;
use crate::detect::DetectionTable;
use crate::features::FeatureExtractor;
use crate::geometry::Camera;
use crate::matching::stats::{pair_stats, MatchStats};
use crate::matching::PairMatches;
use crate::pipeline::run::{is_cancelled, run_engine, RunProgress};
use crate::pipeline::Pipeline;
use crate::project::{CameraSpec, Project};
use crate::video::proxy::{open_for_viewing, ready_proxy};
use crate::video::{open_source, read_each_at_once, seeking_threads, to_rgba, FrameSource, SourceInfo};
use crossbeam_channel::{Receiver, Sender, TryRecvError};
use egui::ColorImage;
use nalgebra::Point3;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Commands for the frame thread.
#[derive(Debug)]
pub enum FrameCommand {
    /// The project's cameras changed (opened, added, offsets): reopen what changed.
    SetSources {
        generation: u64,
        root: PathBuf,
        cameras: Vec<CameraSpec>,
        /// Show each camera's seeking proxy when it has a ready one (`video::proxy`).
        use_proxies: bool,
    },
    /// Decode `camera`'s frame for project frame `frame` (the camera's offset is applied here).
    Load {
        generation: u64,
        camera: usize,
        frame: usize,
    },
    Configure {
        cache_bytes: usize,
        read_ahead: usize,
    },
}

/// Where a chessboard is looked for.
#[derive(Debug, Clone, PartialEq)]
pub enum ChessboardSource {
    ImageFolder(PathBuf),
    /// A segment of a video (or frame folder), in the source's own frame indices.
    Video {
        path: PathBuf,
        frames: std::ops::Range<usize>,
    },
}

#[derive(Debug, Clone)]
pub struct EstimateFocalRequest {
    pub camera: String,
    pub width: u32,
    pub height: u32,
    pub points: Vec<PointCorrespondence>,
}

#[derive(Debug, Clone)]
pub struct SolveRequest {
    pub camera: String,
    /// Intrinsics and distortion to solve with (its pose is ignored).
    pub intrinsics: Camera,
    pub points: Vec<PointCorrespondence>,
    /// Echoed back, so the app can drop stale answers.
    pub key: u64,
}

#[derive(Debug, Clone)]
pub struct IntrinsicsRequest {
    pub camera: String,
    pub source: ChessboardSource,
    pub board: Chessboard,
    pub config: CalibrationConfig,
}

#[derive(Debug, Clone)]
pub struct IntrinsicsOutcome {
    pub camera: String,
    pub source: ChessboardSource,
    pub detected: DetectedCorners,
    pub result: IntrinsicsResult,
}

#[derive(Debug, Clone)]
pub struct RefineRequest {
    pub cameras: Vec<Camera>,
    pub known: BTreeMap<String, Point3<f64>>,
    pub observations: Vec<Observation>,
    pub config: CalibrationConfig,
}

#[derive(Debug, Clone)]
pub struct RefineOutcome {
    pub cameras: Vec<Camera>,
    pub report: BundleReport,
}

/// Jobs for the job thread.
#[derive(Debug)]
pub enum Job {
    Open(PathBuf),
    Create {
        dir: PathBuf,
        name: String,
    },
    Save {
        doc: Box<Document>,
        serial: Option<u64>,
    },
    Autosave {
        doc: Box<Document>,
        serial: Option<u64>,
    },
    DiscardRecovery(PathBuf),
    /// Opens a source to learn its size, frame rate and length (for adding a camera).
    Probe(PathBuf),
    Solve(Box<SolveRequest>),
    /// A view's focal length with its pose from its clicked known points.
    EstimateFocal(Box<EstimateFocalRequest>),
    Intrinsics(Box<IntrinsicsRequest>),
    Refine(Box<RefineRequest>),
    ImportCalibration(PathBuf),
    ExportCalibration {
        path: PathBuf,
        set: CalibrationSet,
    },
    /// Decodes an image file for a preview.
    LoadImage(PathBuf),
    SaveState {
        dir: PathBuf,
        state: Box<State>,
    },
    WriteScreenshot {
        path: PathBuf,
        image: Arc<ColorImage>,
    },
    /// Runs the engine on a thread of its own (the project as saved, with these parameters).
    Run(Box<RunRequest>),
    /// Lists the run folders of a project.
    ListRuns(PathBuf),
    /// Reads a run folder's results.
    LoadRun(PathBuf),
    /// Writes a run's trajectories with the corrections applied.
    ExportCorrected {
        run: crate::project::layout::RunLayout,
        rows: Vec<crate::track::output::TrajectoryRow>,
        corrections: Vec<crate::track::corrections::Correction>,
    },
    /// Writes the project's saved box annotations as a YOLO training set.
    ExportDataset {
        project: Box<Project>,
        out_dir: PathBuf,
        options: crate::detect::dataset::ExportOptions,
    },
    /// Scores a run's corrected trajectories against the project's ground truth.
    EvaluateCorrected(Box<super::runs::CorrectedEvaluationRequest>),
    /// Runs a detector over cameras of the saved project (their boxes land in its files).
    Detect(Box<DetectJob>),
    /// Makes the seeking proxies of the saved project's cameras that have none (on a thread of
    /// its own; Cancel stops the camera being encoded and leaves it without one).
    MakeProxies(Box<ProjectJob>),
    /// Reads the leg bands in every box of each camera with detections (`aviary bands`) and
    /// writes `detections/<camera>_bands.csv`; Cancel stops the camera being read (those done
    /// before are kept).
    ReadBands(Box<ProjectJob>),
    /// Imports another tool's boxes (format guessed from the file) as a camera's detections.
    ImportBoxes {
        project: Box<Project>,
        camera: String,
        path: PathBuf,
    },
}

/// A detection started from the app.
#[derive(Debug, Clone)]
pub struct DetectJob {
    pub project: Project,
    pub request: crate::detect::run::DetectRequest,
    /// Set by Cancel; the detection stops after the current frame.
    pub cancel: Arc<AtomicBool>,
}

/// A job over the saved project's cameras started from the app (seeking proxies, reading leg
/// bands).
#[derive(Debug, Clone)]
pub struct ProjectJob {
    pub project: Project,
    /// Set by Cancel.
    pub cancel: Arc<AtomicBool>,
}

/// How a detection ended.
#[derive(Debug, Clone, PartialEq)]
pub enum DetectEnd {
    Done(Vec<crate::detect::CameraDetectionSummary>),
    Cancelled,
    Failed(String),
}

/// A run of the engine started from the app.
#[derive(Debug, Clone)]
pub struct RunRequest {
    pub project: Project,
    pub frames: std::ops::Range<usize>,
    /// Set by Cancel; the run stops before its next frame.
    pub cancel: Arc<AtomicBool>,
    /// Run the whole project as a local batch of overlapping chunks instead (as `aviary batch
    /// plan` + `local`), stitched into one run folder.
    pub batch: Option<BatchRequest>,
}

/// A local batch started from the app.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchRequest {
    pub chunk_secs: f64,
    pub overlap_secs: f64,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    Done(PathBuf),
    Cancelled,
    Failed(String),
}

/// The match view's request: one pair of cameras in one project frame, with the project's
/// (possibly unsaved) parameters; landmarks, calibration and detections are read from its files.
#[derive(Debug, Clone)]
pub struct MatchRequest {
    /// Echoed back, so the app can drop stale answers.
    pub key: u64,
    pub project: Project,
    pub frame: usize,
    /// Project camera indices, `camera_a < camera_b`.
    pub camera_a: usize,
    pub camera_b: usize,
}

/// What the engine's matching found for a [`MatchRequest`].
#[derive(Debug, Clone)]
pub struct MatchOutcome {
    pub key: u64,
    pub frame: usize,
    pub camera_a: usize,
    pub camera_b: usize,
    /// The two decoded frames the matching ran on (`None`: the camera has no such frame).
    pub image_a: Option<Arc<ColorImage>>,
    pub image_b: Option<Arc<ColorImage>>,
    /// Keypoint positions of each view, pixels.
    pub keypoints_a: Vec<[f64; 2]>,
    pub keypoints_b: Vec<[f64; 2]>,
    /// The Canny masks SIFT ran in (one patch per detection box) of each view.
    pub masks_a: Vec<MaskPatch>,
    pub masks_b: Vec<MaskPatch>,
    /// The pair's putative matches with their fates and its box correspondences.
    pub pair: PairMatches,
    /// The pair's counts (precision when the project has ground truth).
    pub stats: MatchStats,
    /// Why a rule was skipped for this pair, and similar notices.
    pub warnings: Vec<String>,
    /// The matching parameters it ran with (the thresholds the fates came from).
    pub matching: crate::config::MatchingConfig,
}

/// The feature mask of one detection box: an overlay the size of the box (mask pixels tinted,
/// the rest transparent) and where its top-left corner lies in the frame, pixels.
#[derive(Debug, Clone)]
pub struct MaskPatch {
    pub origin_px: [usize; 2],
    pub image: Arc<ColorImage>,
}

/// The tint of mask pixels in [`MaskPatch`] overlays (RGBA, unmultiplied).
pub const MASK_TINT: [u8; 4] = [0, 210, 255, 110];

/// The mask patches of `boxes` in a frame: the same Canny fill the feature extractor uses.
fn mask_patches(
    image: &opencv::core::Mat,
    boxes: &[crate::detect::Detection],
    features: &crate::config::FeatureConfig,
) -> crate::Result<Vec<MaskPatch>> {
    use opencv::core::MatTraitConstManual;
    let grey = FeatureExtractor::grey(image)?;
    let mut patches = Vec::new();
    for det in boxes {
        let Some((r, fill)) = crate::features::mask::box_mask(&grey, det, features.canny_low, features.canny_high)?
        else {
            continue;
        };
        // The fill is a continuous 0/255 Mat of the rectangle's size.
        let pixels: Vec<u8> =
            fill.data_bytes()?.iter().flat_map(|&v| if v > 0 { MASK_TINT } else { [0, 0, 0, 0] }).collect();
        patches.push(MaskPatch {
            origin_px: [r.x as usize, r.y as usize],
            image: Arc::new(ColorImage::from_rgba_unmultiplied([r.width as usize, r.height as usize], &pixels)),
        });
    }
    Ok(patches)
}

/// A decoded frame for a camera view.
#[derive(Debug, Clone)]
pub struct FrameImage {
    pub generation: u64,
    pub camera: usize,
    /// The project frame it shows.
    pub frame: usize,
    pub image: Arc<ColorImage>,
}

/// What the threads report.
#[derive(Debug)]
pub enum Event {
    ProjectLoaded {
        doc: Box<Document>,
        recovery: Option<Box<Recovery>>,
        detections: BTreeMap<String, DetectionTable>,
        problems: Vec<String>,
    },
    SourcesOpened {
        generation: u64,
        infos: Vec<Result<SourceInfo, String>>,
        /// Per camera, the seeking proxy opened instead of its source.
        proxies: Vec<Option<PathBuf>>,
    },
    Frame(FrameImage),
    FrameError {
        generation: u64,
        camera: usize,
        frame: usize,
        message: String,
    },
    Saved {
        root: PathBuf,
        serial: Option<u64>,
    },
    Autosaved {
        serial: Option<u64>,
    },
    Probed {
        path: PathBuf,
        result: Result<SourceInfo, String>,
    },
    PoseSolved {
        camera: String,
        key: u64,
        result: Result<PoseSolution, String>,
    },
    FocalEstimated {
        camera: String,
        result: Result<Box<(Camera, FocalEstimate)>, String>,
    },
    IntrinsicsProgress {
        done: usize,
        total: usize,
    },
    IntrinsicsDone(Result<Box<IntrinsicsOutcome>, String>),
    Refined(Result<Box<RefineOutcome>, String>),
    CalibrationImported {
        path: PathBuf,
        result: Result<CalibrationSet, String>,
    },
    ImageLoaded {
        path: PathBuf,
        result: Result<Arc<ColorImage>, String>,
    },
    RunProgress(RunProgress),
    RunFinished(RunEnd),
    RunsListed {
        runs_dir: PathBuf,
        result: Result<Vec<RunEntry>, String>,
    },
    RunLoaded(Result<Box<LoadedRun>, String>),
    /// The metrics of a run's corrected trajectories.
    CorrectedEvaluated {
        run_dir: PathBuf,
        evaluation: Box<super::runs::CorrectedEvaluation>,
    },
    /// The match view's answer (`key` of the request it answers).
    Matched {
        key: u64,
        result: Result<Box<MatchOutcome>, String>,
    },
    /// A detection's progress: frames of the camera being detected now.
    DetectProgress {
        camera: String,
        done: usize,
        total: usize,
    },
    /// A detection ended; `tables` are the asked cameras' detection files as they now are
    /// (`None`: the camera has none; an error: the file cannot be read).
    DetectFinished {
        /// The project it ran on.
        root: PathBuf,
        end: DetectEnd,
        tables: Vec<(String, Result<Option<DetectionTable>, String>)>,
    },
    /// An import of boxes ended: the format read and the camera's new table (as saved).
    BoxesImported {
        root: PathBuf,
        camera: String,
        path: PathBuf,
        result: Result<(crate::detect::ImportFormat, DetectionTable), String>,
    },
    /// Making proxies: frames of the camera being encoded now.
    ProxyProgress {
        camera: String,
        done: usize,
        total: usize,
    },
    /// Making proxies ended: a line per camera done, or the error; `cancelled` if stopped.
    ProxiesFinished {
        root: PathBuf,
        result: Result<Vec<String>, String>,
        cancelled: bool,
    },
    /// Reading leg bands: frames of the camera being read now.
    BandsProgress {
        camera: String,
        done: usize,
        total: usize,
    },
    /// Reading leg bands ended: a line per camera read, or the error; `cancelled` if stopped.
    BandsFinished {
        root: PathBuf,
        result: Result<Vec<String>, String>,
        cancelled: bool,
    },
    /// A training-set export finished.
    DatasetExported(Result<crate::detect::dataset::ExportSummary, String>),
    /// Something finished that the user should hear about.
    Info(String),
    Error(String),
}

/// The UI's end of the background threads.
pub struct Worker {
    frames: Sender<FrameCommand>,
    jobs: Sender<Job>,
    matches: Sender<MatchRequest>,
    pub events: Receiver<Event>,
}

impl Worker {
    /// Starts the threads; `wake` is called after each event (the UI's repaint request).
    pub fn spawn(wake: impl Fn() + Send + Sync + 'static) -> Self {
        let wake: Arc<dyn Fn() + Send + Sync> = Arc::new(wake);
        let (frame_tx, frame_rx) = crossbeam_channel::unbounded();
        let (job_tx, job_rx) = crossbeam_channel::unbounded();
        let (event_tx, event_rx) = crossbeam_channel::unbounded();
        let sink = EventSink { events: event_tx, wake };
        let frame_sink = sink.clone();
        let match_sink = sink.clone();
        let (match_tx, match_rx) = crossbeam_channel::unbounded();
        std::thread::Builder::new()
            .name("aviary-matches".into())
            .spawn(move || match_loop(match_rx, match_sink))
            .expect("spawn the match thread");
        std::thread::Builder::new()
            .name("aviary-frames".into())
            .spawn(move || FrameWorker::new(frame_sink).run(frame_rx))
            .expect("spawn the frame thread");
        std::thread::Builder::new()
            .name("aviary-jobs".into())
            .spawn(move || job_loop(job_rx, sink))
            .expect("spawn the job thread");
        Self { frames: frame_tx, jobs: job_tx, matches: match_tx, events: event_rx }
    }

    pub fn frames(&self, command: FrameCommand) {
        let _ = self.frames.send(command);
    }

    pub fn job(&self, job: Job) {
        let _ = self.jobs.send(job);
    }

    /// Asks for a pair's matches; a newer request supersedes any still waiting.
    pub fn matches(&self, request: MatchRequest) {
        let _ = self.matches.send(request);
    }
}

#[derive(Clone)]
struct EventSink {
    events: Sender<Event>,
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl EventSink {
    fn send(&self, event: Event) {
        let _ = self.events.send(event);
        (self.wake)();
    }
}

struct OpenSource {
    key: String,
    source: Box<dyn FrameSource>,
}

struct FrameWorker {
    sink: EventSink,
    generation: u64,
    cameras: Vec<CameraSpec>,
    sources: Vec<Option<OpenSource>>,
    cache: FrameCache,
    read_ahead: usize,
    /// Per camera, the source frames still to decode ahead (and behind) of the last request.
    ahead: Vec<VecDeque<usize>>,
}

/// Frames decoded behind the requested one (stepping back would otherwise seek every time).
const READ_BEHIND_FRAMES: usize = 2;

impl FrameWorker {
    fn new(sink: EventSink) -> Self {
        Self {
            sink,
            generation: 0,
            cameras: Vec::new(),
            sources: Vec::new(),
            cache: FrameCache::new(State::default().frame_cache_mib << 20),
            read_ahead: State::default().read_ahead_frames,
            ahead: Vec::new(),
        }
    }

    fn run(mut self, commands: Receiver<FrameCommand>) {
        loop {
            let idle = self.ahead.iter().all(VecDeque::is_empty);
            let first = if idle {
                match commands.recv() {
                    Ok(c) => Some(c),
                    Err(_) => return,
                }
            } else {
                match commands.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            };
            match first {
                Some(first) => {
                    let mut batch = vec![first];
                    batch.extend(commands.try_iter());
                    self.handle(batch);
                }
                None => self.read_ahead_step(),
            }
        }
    }

    fn handle(&mut self, batch: Vec<FrameCommand>) {
        // Of several requests for one camera only the newest matters.
        let mut wanted: BTreeMap<usize, usize> = BTreeMap::new();
        for command in batch {
            match command {
                FrameCommand::SetSources { generation, root, cameras, use_proxies } => {
                    wanted.clear();
                    self.set_sources(generation, &root, cameras, use_proxies);
                }
                FrameCommand::Load { generation, camera, frame } => {
                    if generation == self.generation {
                        wanted.insert(camera, frame);
                    }
                }
                FrameCommand::Configure { cache_bytes, read_ahead } => {
                    self.cache.set_budget(cache_bytes);
                    self.read_ahead = read_ahead;
                }
            }
        }
        self.serve(wanted);
    }

    fn set_sources(&mut self, generation: u64, root: &Path, cameras: Vec<CameraSpec>, use_proxies: bool) {
        let project_root = Project { root: root.to_path_buf(), spec: crate::project::ProjectSpec::new("") };
        let mut old: Vec<OpenSource> = self.sources.drain(..).flatten().collect();
        let mut infos = Vec::new();
        let mut proxies = Vec::new();
        for cam in &cameras {
            let path = project_root.resolve(&cam.source);
            // What this camera shows: its ready proxy, or the source itself.
            let proxy = use_proxies.then(|| ready_proxy(root, &cam.name, &path)).flatten();
            let key = proxy.as_deref().unwrap_or(&path).to_string_lossy().to_string();
            let reused = old.iter().position(|s| s.key == key).map(|i| old.swap_remove(i));
            let threads = seeking_threads(cameras.len());
            let opened = match reused {
                Some(s) => Ok((s, proxy)),
                // A proxy that does not open is passed over: the source shows.
                None => open_for_viewing(&path, proxy, threads).map(|(source, proxy)| {
                    let key = proxy.as_deref().unwrap_or(&path).to_string_lossy().to_string();
                    (OpenSource { key, source }, proxy)
                }),
            };
            match opened.map_err(|e| format!("{e:#}")) {
                Ok((s, proxy)) => {
                    infos.push(Ok(s.source.info().clone()));
                    proxies.push(proxy);
                    self.sources.push(Some(s));
                }
                Err(e) => {
                    infos.push(Err(e));
                    proxies.push(None);
                    self.sources.push(None);
                }
            }
        }
        for gone in old {
            self.cache.remove_source(&gone.key);
        }
        self.generation = generation;
        self.ahead = vec![VecDeque::new(); cameras.len()];
        self.cameras = cameras;
        self.sink.send(Event::SourcesOpened { generation, infos, proxies });
    }

    /// The source index of a project frame, or why there is none.
    fn source_index(&self, camera: usize, frame: usize) -> Result<usize, String> {
        let spec = &self.cameras[camera];
        let source = self.sources[camera].as_ref().ok_or_else(|| format!("camera {}: no usable source", spec.name))?;
        let index = frame as i64 + spec.frame_offset;
        let count = source.source.info().frame_count as i64;
        if index < 0 || index >= count {
            return Err(format!(
                "camera {} has no frame for project frame {frame} (its frame {index}; it has {count} frames, offset {})",
                spec.name, spec.frame_offset
            ));
        }
        Ok(index as usize)
    }

    /// Sends each camera its frame: from the cache, or decoded — the cameras that need a
    /// decode (a jump usually means a seek in each video) read at once, one thread each, and
    /// every frame goes out as soon as it is decoded. Then queues each camera's read-ahead.
    fn serve(&mut self, wanted: BTreeMap<usize, usize>) {
        let generation = self.generation;
        let mut misses: BTreeMap<usize, (usize, usize)> = BTreeMap::new(); // camera -> (frame, index)
        for (camera, frame) in wanted {
            if camera >= self.cameras.len() {
                continue;
            }
            let cached = self.source_index(camera, frame).map(|index| {
                let key = self.sources[camera].as_ref().map(|open| FrameKey { source: open.key.clone(), index });
                (index, key.and_then(|key| self.cache.get(&key)))
            });
            match cached {
                Ok((index, Some(image))) => self.served(camera, frame, index, Ok(image)),
                Ok((index, None)) => {
                    misses.insert(camera, (frame, index));
                }
                Err(message) => self.served(camera, frame, 0, Err(message)),
            }
        }
        if misses.is_empty() {
            return;
        }
        let indices = misses.iter().map(|(&camera, &(_, index))| (camera, index)).collect();
        let sink = self.sink.clone();
        let decoded = self.decode_at_once(&indices, |camera, image| {
            let frame = misses[&camera].0;
            sink.send(Event::Frame(FrameImage { generation, camera, frame, image: image.clone() }));
        });
        for (camera, image) in decoded {
            // A decoded frame was sent by its reading thread already.
            let (frame, index) = misses[&camera];
            self.queue_ahead(camera, frame, index, image);
        }
    }

    /// Decodes frame `indices[camera]` of each camera at once (one thread each) into the cache;
    /// `decoded` runs on the reading thread as soon as a camera's image is ready.
    fn decode_at_once(
        &mut self,
        indices: &BTreeMap<usize, usize>,
        decoded: impl Fn(usize, &Arc<ColorImage>) + Sync,
    ) -> Vec<(usize, Result<Arc<ColorImage>, String>)> {
        let reads: Vec<(usize, &mut dyn FrameSource, usize)> = self
            .sources
            .iter_mut()
            .enumerate()
            .filter_map(|(camera, open)| {
                let &index = indices.get(&camera)?;
                Some((camera, open.as_mut()?.source.as_mut() as &mut dyn FrameSource, index))
            })
            .collect();
        let cameras: Vec<usize> = reads.iter().map(|r| r.0).collect();
        let images =
            read_each_at_once(reads.into_iter().map(|(_, source, index)| (source, index)).collect(), |k, read| {
                let camera = cameras[k];
                let image = read.and_then(|m| display_image(&m)).map_err(|e| read_error(camera, e));
                if let Ok(image) = &image {
                    decoded(camera, image);
                }
                image
            });
        for (&camera, image) in cameras.iter().zip(&images) {
            if let (Ok(image), Some(open)) = (image, self.sources[camera].as_ref()) {
                self.cache.insert(FrameKey { source: open.key.clone(), index: indices[&camera] }, image.clone());
            }
        }
        cameras.into_iter().zip(images).collect()
    }

    /// One camera's frame served from the cache, or the reason it has none.
    fn served(&mut self, camera: usize, frame: usize, index: usize, image: Result<Arc<ColorImage>, String>) {
        if let Ok(image) = &image {
            let generation = self.generation;
            self.sink.send(Event::Frame(FrameImage { generation, camera, frame, image: image.clone() }));
        }
        self.queue_ahead(camera, frame, index, image);
    }

    /// After a camera's frame `index` was served: queue the frames around it for reading ahead,
    /// or report why there is none.
    fn queue_ahead(&mut self, camera: usize, frame: usize, index: usize, image: Result<Arc<ColorImage>, String>) {
        match image {
            Ok(_) => {
                let count = self.sources[camera].as_ref().map(|s| s.source.info().frame_count).unwrap_or(0);
                let forward = (index + 1..count).take(self.read_ahead);
                // Oldest first: one seek, then sequential reads (newest first would seek for each).
                let behind = index.saturating_sub(READ_BEHIND_FRAMES)..index;
                self.ahead[camera] = forward.chain(behind).collect();
            }
            Err(message) => {
                self.ahead[camera].clear();
                let generation = self.generation;
                self.sink.send(Event::FrameError { generation, camera, frame, message });
            }
        }
    }

    /// Decodes the next frame ahead of every camera that has one queued, the cameras at once.
    fn read_ahead_step(&mut self) {
        let mut next = BTreeMap::new();
        for camera in 0..self.ahead.len() {
            let Some(open) = self.sources[camera].as_ref() else {
                self.ahead[camera].clear();
                continue;
            };
            while let Some(index) = self.ahead[camera].pop_front() {
                if !self.cache.contains(&FrameKey { source: open.key.clone(), index }) {
                    next.insert(camera, index);
                    break;
                }
            }
        }
        for (camera, image) in self.decode_at_once(&next, |_, _| ()) {
            if image.is_err() {
                self.ahead[camera].clear();
            }
        }
    }
}

/// A decoded frame as the image the views show. BGR frames (what every source decodes) become
/// opaque pixels in one pass; anything else goes through OpenCV's conversion.
fn display_image(frame: &opencv::core::Mat) -> crate::Result<Arc<ColorImage>> {
    use opencv::core::{MatTraitConst, MatTraitConstManual};
    let size = [frame.cols().max(0) as usize, frame.rows().max(0) as usize];
    if frame.typ() == opencv::core::CV_8UC3 && frame.is_continuous() {
        let bgr = frame.data_bytes()?;
        let pixels = bgr.chunks_exact(3).map(|p| egui::Color32::from_rgb(p[2], p[1], p[0])).collect();
        return Ok(Arc::new(ColorImage::new(size, pixels)));
    }
    let (width, height, rgba) = to_rgba(frame)?;
    Ok(Arc::new(ColorImage::from_rgba_unmultiplied([width as usize, height as usize], &rgba)))
}

/// The message a camera's failed read shows in its view.
fn read_error(camera: usize, error: crate::Error) -> String {
    format!("camera {}: {error:#}", camera + 1)
}

fn job_loop(jobs: Receiver<Job>, sink: EventSink) {
    while let Ok(first) = jobs.recv() {
        let mut batch = vec![first];
        batch.extend(jobs.try_iter());
        // A drag sends a solve per frame: keep only the newest per camera.
        let mut newest_solve: BTreeMap<String, usize> = BTreeMap::new();
        for (i, job) in batch.iter().enumerate() {
            if let Job::Solve(r) = job {
                newest_solve.insert(r.camera.clone(), i);
            }
        }
        for (i, job) in batch.into_iter().enumerate() {
            if let Job::Solve(r) = &job {
                if newest_solve.get(&r.camera) != Some(&i) {
                    continue;
                }
            }
            run_job(job, &sink);
        }
    }
}

/// Starts a named background thread for a long job (a run, a detection); the error says why it
/// could not be started (the process is out of threads or memory), for the job's own failure.
fn spawn_named(name: &str, job: impl FnOnce() + Send + 'static) -> Result<(), String> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(job)
        .map(drop)
        .map_err(|e| format!("cannot start a background thread: {e}"))
}

fn text<T>(r: crate::Result<T>) -> Result<T, String> {
    r.map_err(|e| format!("{e:#}"))
}

fn open_project(path: &Path, sink: &EventSink) {
    let doc = match Document::load(path) {
        Ok(d) => d,
        Err(e) => return sink.send(Event::Error(format!("cannot open the project: {e:#}"))),
    };
    let mut problems = Vec::new();
    // The saved state to compare with: the project's files and its runs' saved corrections.
    let saved_corrections = |r: &Recovery| {
        let mut saved = doc.clone();
        for run in r.doc.corrections.keys() {
            let path = crate::track::corrections::corrections_path(&crate::project::layout::RunLayout::new(run));
            let list = crate::track::corrections::load_corrections(&path).unwrap_or_default();
            saved.corrections.insert(run.clone(), list);
        }
        saved
    };
    let recovery = match load_recovery(&doc.project.root) {
        Ok(Some(r)) if r.doc != saved_corrections(&r) => Some(Box::new(r)),
        Ok(_) => None,
        Err(e) => {
            problems.push(format!("the autosaved copy could not be read and is ignored: {e:#}"));
            None
        }
    };
    let layout = doc.project.layout();
    let mut detections = BTreeMap::new();
    for cam in &doc.project.spec.cameras {
        let path = layout.detections(&cam.name);
        if path.exists() {
            match DetectionTable::load(&path) {
                Ok(d) => {
                    detections.insert(cam.name.clone(), d);
                }
                Err(e) => problems.push(format!("detections of {}: {e:#}", cam.name)),
            }
        }
    }
    sink.send(Event::ProjectLoaded { doc: Box::new(doc), recovery, detections, problems });
}

fn run_job(job: Job, sink: &EventSink) {
    match job {
        Job::Open(path) => open_project(&path, sink),
        Job::Create { dir, name } => match Project::create(&dir, &name) {
            Ok(p) => open_project(&p.root, sink),
            Err(e) => sink.send(Event::Error(format!("cannot create the project: {e:#}"))),
        },
        Job::Save { doc, serial } => {
            let root = doc.project.root.clone();
            match doc.save().and_then(|_| discard_recovery(&root)) {
                Ok(()) => sink.send(Event::Saved { root, serial }),
                Err(e) => sink.send(Event::Error(format!("the project was not saved: {e:#}"))),
            }
        }
        Job::Autosave { doc, serial } => match doc.save_recovery() {
            Ok(()) => sink.send(Event::Autosaved { serial }),
            Err(e) => sink.send(Event::Error(format!("autosave failed: {e:#}"))),
        },
        Job::DiscardRecovery(root) => {
            if let Err(e) = discard_recovery(&root) {
                sink.send(Event::Error(format!("{e:#}")));
            }
        }
        Job::Probe(path) => {
            let result = text(open_source(&path).map(|s| s.info().clone()));
            sink.send(Event::Probed { path, result });
        }
        Job::Solve(r) => {
            let result = text(solve_pose(&r.intrinsics, &r.points));
            sink.send(Event::PoseSolved { camera: r.camera, key: r.key, result });
        }
        Job::EstimateFocal(r) => {
            let result = text(estimate_focal_and_pose(&r.camera, r.width, r.height, &r.points)).map(Box::new);
            sink.send(Event::FocalEstimated { camera: r.camera, result });
        }
        Job::Intrinsics(r) => {
            let sink = sink.clone();
            std::thread::spawn(move || {
                let result = run_intrinsics(&r, &sink).map(Box::new);
                sink.send(Event::IntrinsicsDone(result));
            });
        }
        Job::Refine(r) => {
            let sink = sink.clone();
            std::thread::spawn(move || {
                let mut cameras = r.cameras.clone();
                let result = text(adjust(&mut cameras, &r.known, &r.observations, &r.config))
                    .map(|report| Box::new(RefineOutcome { cameras, report }));
                sink.send(Event::Refined(result));
            });
        }
        Job::ImportCalibration(path) => {
            let result = text(CalibrationSet::load(&path));
            sink.send(Event::CalibrationImported { path, result });
        }
        Job::ExportCalibration { path, set } => match set.save(&path) {
            Ok(()) => sink.send(Event::Info(format!("wrote {} camera(s) to {}", set.cameras.len(), path.display()))),
            Err(e) => sink.send(Event::Error(format!("export failed: {e:#}"))),
        },
        Job::LoadImage(path) => {
            let result = text(
                open_source(&path).and_then(|mut s| s.read(0)).and_then(|m| to_rgba(&m)).or_else(|_| load_image(&path)),
            )
            .map(|(w, h, rgba)| Arc::new(ColorImage::from_rgba_unmultiplied([w as usize, h as usize], &rgba)));
            sink.send(Event::ImageLoaded { path, result });
        }
        Job::SaveState { dir, state } => {
            if let Err(e) = state.save(&dir) {
                sink.send(Event::Error(format!("cannot remember the interface settings: {e:#}")));
            }
        }
        Job::WriteScreenshot { path, image } => match write_png(&path, &image) {
            Ok(()) => sink.send(Event::Info(format!("screenshot written to {}", path.display()))),
            Err(e) => sink.send(Event::Error(format!("{e:#}"))),
        },
        Job::Run(r) => {
            let job_sink = sink.clone();
            if let Err(e) = spawn_named("aviary-run", move || run_in_background(&r, &job_sink)) {
                sink.send(Event::RunFinished(RunEnd::Failed(e)));
            }
        }
        Job::Detect(r) => {
            let (job_sink, root) = (sink.clone(), r.project.root.clone());
            if let Err(e) = spawn_named("aviary-detect", move || detect_in_background(&r, &job_sink)) {
                sink.send(Event::DetectFinished { root, end: DetectEnd::Failed(e), tables: Vec::new() });
            }
        }
        Job::MakeProxies(r) => {
            let (job_sink, root) = (sink.clone(), r.project.root.clone());
            if let Err(e) = spawn_named("aviary-proxies", move || make_proxies_in_background(&r, &job_sink)) {
                sink.send(Event::ProxiesFinished { root, result: Err(e), cancelled: false });
            }
        }
        Job::ReadBands(r) => {
            let (job_sink, root) = (sink.clone(), r.project.root.clone());
            if let Err(e) = spawn_named("aviary-bands", move || read_bands_in_background(&r, &job_sink)) {
                sink.send(Event::BandsFinished { root, result: Err(e), cancelled: false });
            }
        }
        Job::ImportBoxes { project, camera, path } => {
            let result = text(import_boxes(&project, &camera, &path));
            sink.send(Event::BoxesImported { root: project.root.clone(), camera, path, result });
        }
        Job::ListRuns(runs_dir) => {
            let result = text(list_runs(&runs_dir));
            sink.send(Event::RunsListed { runs_dir, result });
        }
        Job::ExportCorrected { run, rows, corrections } => {
            match crate::track::corrections::export_corrected(&run, &rows, &corrections) {
                Ok(path) => sink.send(Event::Info(format!("wrote {}", path.display()))),
                Err(e) => sink.send(Event::Error(format!("export failed: {e:#}"))),
            }
        }
        Job::LoadRun(dir) => sink.send(Event::RunLoaded(text(load_run(&dir)).map(Box::new))),
        Job::ExportDataset { project, out_dir, options } => {
            let result = text(crate::detect::dataset::export_dataset(&project, &out_dir, &options));
            sink.send(Event::DatasetExported(result));
        }
        // HOTA over a long run takes a while: not in the way of saves and loads.
        Job::EvaluateCorrected(r) => {
            let sink = sink.clone();
            std::thread::spawn(move || {
                let evaluation = Box::new(r.evaluate());
                sink.send(Event::CorrectedEvaluated { run_dir: r.run_dir.clone(), evaluation });
            });
        }
    }
}

fn match_loop(requests: Receiver<MatchRequest>, sink: EventSink) {
    while let Ok(first) = requests.recv() {
        let newest = requests.try_iter().last().unwrap_or(first);
        let key = newest.key;
        let result = text(compute_matches(&newest)).map(Box::new);
        sink.send(Event::Matched { key, result });
    }
}

/// Runs the engine's own per-frame processing limited to the request's pair and returns that
/// pair's matches, the keypoints of both views and the frames they came from.
pub fn compute_matches(r: &MatchRequest) -> crate::Result<MatchOutcome> {
    let (a, b) = (r.camera_a.min(r.camera_b), r.camera_a.max(r.camera_b));
    let n = r.project.spec.cameras.len();
    if a == b || b >= n {
        return Err(crate::Error::Usage(format!("cameras {a} and {b}: choose two different cameras of the {n}")));
    }
    let mut pipeline = Pipeline::new(&r.project, Some((a, b)))?;
    // The pipeline's pixels (grey, read as `aviary run` reads them) and the colour frame shown.
    let mut images: Vec<Option<opencv::core::Mat>> = (0..n).map(|_| None).collect();
    let mut colour: Vec<Option<opencv::core::Mat>> = (0..n).map(|_| None).collect();
    let decoding = crate::video::PipelineDecoding::default();
    for c in [a, b] {
        let Some(index) = pipeline.camera_frame(c, r.frame) else { continue };
        let mut source = crate::video::open_camera_for_pipeline(&r.project, &r.project.spec.cameras[c], decoding)?;
        if index < source.info().frame_count {
            let (shown, image) = crate::video::read_colour_and_pipeline(source.as_mut(), index)?;
            images[c] = Some(image);
            colour[c] = Some(shown);
        }
    }
    let result = pipeline.process(r.frame, &images)?;
    let pair = result.pairs.iter().find(|p| p.camera_a == a && p.camera_b == b).cloned().unwrap_or(PairMatches {
        camera_a: a,
        camera_b: b,
        matches: Vec::new(),
        correspondences: Vec::new(),
    });
    let frame = r.frame;
    let stats = pair_stats(&pair, &|c, i| pipeline.truth_of(frame, c, i));
    // The same extractor settings on the same crops give the pipeline's keypoints.
    let mut keypoints = [Vec::new(), Vec::new()];
    let mut masks = [Vec::new(), Vec::new()];
    let mut rgba = [None, None];
    for (k, c) in [a, b].into_iter().enumerate() {
        let Some(image) = &images[c] else { continue };
        if pipeline.needs_images() {
            let mut extractor = FeatureExtractor::new(&pipeline.config.features)?;
            let features = extractor.extract(image, &result.boxes[c])?;
            keypoints[k] = features.keypoints.iter().map(|p| [p.x_px, p.y_px]).collect();
            masks[k] = mask_patches(image, &result.boxes[c], &pipeline.config.features)?;
        }
        let (w, h, pixels) = to_rgba(colour[c].as_ref().unwrap_or(image))?;
        rgba[k] = Some(Arc::new(ColorImage::from_rgba_unmultiplied([w as usize, h as usize], &pixels)));
    }
    let [keypoints_a, keypoints_b] = keypoints;
    let [masks_a, masks_b] = masks;
    let [image_a, image_b] = rgba;
    Ok(MatchOutcome {
        key: r.key,
        frame,
        camera_a: a,
        camera_b: b,
        image_a,
        image_b,
        keypoints_a,
        keypoints_b,
        masks_a,
        masks_b,
        pair,
        stats,
        warnings: pipeline.warnings.clone(),
        matching: r.project.spec.params.matching.clone(),
    })
}

/// Progress events are sent at most this often (a fast run does thousands of frames a second).
const RUN_PROGRESS_INTERVAL_SECS: f64 = 0.05;

/// Thins a background job's progress reports to one per [`RUN_PROGRESS_INTERVAL_SECS`], always
/// letting the first and the last through.
struct ProgressThrottle {
    last: std::time::Instant,
}

impl ProgressThrottle {
    fn new() -> Self {
        Self { last: std::time::Instant::now() }
    }

    /// Whether this report is to be sent (`edge`: it is the first or the last).
    fn due(&mut self, edge: bool) -> bool {
        let due = edge || self.last.elapsed().as_secs_f64() >= RUN_PROGRESS_INTERVAL_SECS;
        if due {
            self.last = std::time::Instant::now();
        }
        due
    }
}

fn run_in_background(r: &RunRequest, sink: &EventSink) {
    let mut throttle = ProgressThrottle::new();
    let mut progress = |p: RunProgress| {
        if throttle.due(p.frames_done == 0 || p.frames_done == p.frames_total) {
            sink.send(Event::RunProgress(p));
        }
    };
    let end = match r.batch {
        Some(b) => match run_batch(&r.project, b, &mut progress, &r.cancel) {
            Ok(Some(dir)) => RunEnd::Done(dir),
            Ok(None) => RunEnd::Cancelled,
            Err(e) => RunEnd::Failed(format!("{e:#}")),
        },
        None => match run_engine(&r.project, Some(r.frames.clone()), None, &mut progress, &r.cancel) {
            Ok(outcome) => RunEnd::Done(outcome.dir),
            Err(e) if is_cancelled(&e) => RunEnd::Cancelled,
            Err(e) => RunEnd::Failed(format!("{e:#}")),
        },
    };
    if let RunEnd::Done(dir) = &end {
        sink.send(Event::RunLoaded(text(load_run(dir)).map(Box::new)));
    }
    sink.send(Event::RunFinished(end));
    let runs_dir = r.project.layout().runs_dir;
    let result = text(list_runs(&runs_dir));
    sink.send(Event::RunsListed { runs_dir, result });
}

/// Imports `path` (format guessed from it; YOLO txt coordinates scaled by the camera's size) as
/// the camera's detections and saves them (atomically; the camera's detector cache is dropped).
fn import_boxes(
    project: &Project,
    camera: &str,
    path: &Path,
) -> crate::Result<(crate::detect::ImportFormat, DetectionTable)> {
    let cam = project.camera(camera)?;
    let format = crate::detect::ImportFormat::guess(path)?;
    let options = crate::detect::ImportOptions { image_size_px: Some((cam.width, cam.height)), ..Default::default() };
    let table = crate::detect::import(path, format, &options)?;
    crate::detect::run::store_imported(&project.layout().detections(camera), &table)?;
    Ok((format, table))
}

fn read_bands_in_background(r: &ProjectJob, sink: &EventSink) {
    use crate::detect::bands::{is_band_reading_cancelled, read_project_bands};
    let layout = r.project.layout();
    // The cameras with boxes to read.
    let cameras: Vec<String> =
        r.project.spec.cameras.iter().filter(|c| layout.detections(&c.name).exists()).map(|c| c.name.clone()).collect();
    let mut throttle = ProgressThrottle::new();
    let mut progress = |camera: &str, done: usize, total: usize| {
        if throttle.due(done <= 1 || done == total) {
            sink.send(Event::BandsProgress { camera: camera.to_string(), done, total });
        }
        !r.cancel.load(std::sync::atomic::Ordering::Relaxed)
    };
    let (result, cancelled) = if cameras.is_empty() {
        (Err("no camera has detections yet: detect or import boxes first".to_string()), false)
    } else {
        match read_project_bands(&r.project, &cameras, &mut progress) {
            Ok(done) => (Ok(done.iter().map(|c| c.describe()).collect()), false),
            Err(e) if is_band_reading_cancelled(&e) => (Ok(Vec::new()), true),
            Err(e) => (Err(format!("{e:#}")), false),
        }
    };
    sink.send(Event::BandsFinished { root: r.project.root.clone(), result, cancelled });
}

fn make_proxies_in_background(r: &ProjectJob, sink: &EventSink) {
    use crate::video::proxy::{make_project_proxies, ProxyOutcome};
    let mut throttle = ProgressThrottle::new();
    let mut progress = |camera: &str, done: usize, total: usize| {
        if throttle.due(done <= 1 || done == total) {
            sink.send(Event::ProxyProgress { camera: camera.to_string(), done, total });
        }
    };
    let result = make_project_proxies(&r.project, &[], false, &mut progress, &r.cancel).map(|outcomes| {
        outcomes
            .into_iter()
            .map(|(camera, outcome)| match outcome {
                ProxyOutcome::Made(m) => {
                    format!("{camera}: proxy made ({} frames, {:.0} MB)", m.frames, m.bytes as f64 / 1e6)
                }
                ProxyOutcome::Ready(_) => format!("{camera}: proxy ready already"),
                ProxyOutcome::FrameFolder => format!("{camera}: a frame folder, no proxy needed"),
            })
            .collect()
    });
    let cancelled = r.cancel.load(std::sync::atomic::Ordering::Relaxed);
    sink.send(Event::ProxiesFinished { root: r.project.root.clone(), result: text(result), cancelled });
}

fn detect_in_background(r: &DetectJob, sink: &EventSink) {
    use crate::detect::run::{detect_project, is_detection_cancelled};
    let mut throttle = ProgressThrottle::new();
    let mut progress = |camera: &str, done: usize, total: usize| {
        if throttle.due(done <= 1 || done == total) {
            sink.send(Event::DetectProgress { camera: camera.to_string(), done, total });
        }
        !r.cancel.load(std::sync::atomic::Ordering::Relaxed)
    };
    let end = match detect_project(&r.project, &r.request, &mut progress) {
        Ok(done) => DetectEnd::Done(done.into_iter().map(|d| d.summary).collect()),
        Err(e) if is_detection_cancelled(&e) => DetectEnd::Cancelled,
        Err(e) => DetectEnd::Failed(format!("{e:#}")),
    };
    // What the files now hold (a cancelled or failed detection keeps the frames it stored).
    let layout = r.project.layout();
    let tables = r
        .request
        .cameras
        .iter()
        .map(|camera| {
            let path = layout.detections(camera);
            let table = if path.exists() { text(DetectionTable::load(&path)).map(Some) } else { Ok(None) };
            (camera.clone(), table)
        })
        .collect();
    sink.send(Event::DetectFinished { root: r.project.root.clone(), end, tables });
}

/// Plans the saved project as a batch under its runs folder (`batch-<time>`), runs the chunks
/// one after another (progress in frames of the chunks' cores; Cancel stops between chunks and
/// leaves the batch folder, whose finished chunks `aviary batch local` can reuse), stitches, and
/// returns the stitched run folder (`None` when cancelled).
fn run_batch(
    project: &Project,
    b: BatchRequest,
    progress: &mut dyn FnMut(RunProgress),
    cancel: &AtomicBool,
) -> anyhow::Result<Option<PathBuf>> {
    use crate::batch::{manifest::PlanOptions, run_chunk, stitch, RunChunkOptions, StitchOptions};
    let fast = project.spec.params.matching.box_centre_association;
    let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let dir = project.layout().runs_dir.join(format!("batch-{stamp}"));
    let options = PlanOptions { chunk_secs: b.chunk_secs, overlap_secs: b.overlap_secs, fast };
    let manifest = crate::batch::manifest::plan(&project.root, &options, &dir)?;
    let total: usize = manifest.chunks.iter().map(|c| c.core[1] - c.core[0]).sum();
    let mut done = 0;
    progress(RunProgress { frames_done: 0, frames_total: total, vote_passes: None });
    for chunk in &manifest.chunks {
        if cancel.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(None);
        }
        run_chunk(&dir, chunk.index, RunChunkOptions::default())?;
        done += chunk.core[1] - chunk.core[0];
        progress(RunProgress { frames_done: done, frames_total: total, vote_passes: None });
    }
    let report = stitch(&dir, StitchOptions { ignore_project_changes: false, allow_missing: false })?;
    report.stitched.map(Some).ok_or_else(|| anyhow::anyhow!("the batch in {} stitched nothing", dir.display()))
}

fn load_image(path: &Path) -> crate::Result<(u32, u32, Vec<u8>)> {
    let m = opencv::imgcodecs::imread(path, opencv::imgcodecs::IMREAD_COLOR)?;
    to_rgba(&m)
}

fn run_intrinsics(r: &IntrinsicsRequest, sink: &EventSink) -> Result<IntrinsicsOutcome, String> {
    let detected = match &r.source {
        ChessboardSource::ImageFolder(dir) => text(corners_from_images(dir, &r.board, &r.config))?,
        ChessboardSource::Video { path, frames } => {
            text(corners_from_video(path, Some(frames.clone()), &r.board, &r.config, &|done, total| {
                sink.send(Event::IntrinsicsProgress { done, total })
            }))?
        }
    };
    let result = text(calibrate(&detected.views, detected.image_size, detected.missing.clone()))?;
    Ok(IntrinsicsOutcome { camera: r.camera.clone(), source: r.source.clone(), detected, result })
}

/// Encodes an RGBA image as PNG and writes it atomically.
pub fn write_png(path: &Path, image: &ColorImage) -> crate::Result<()> {
    let [w, h] = image.size;
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_srgba_unmultiplied()).collect();
    let buffer = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| crate::Error::Usage("screenshot buffer has the wrong size".into()))?;
    let mut png = Vec::new();
    buffer
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| crate::Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    crate::io::write_atomic(path, &png)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Mat, MatTrait, Scalar, Vec3b, CV_8UC3};

    /// The one-pass conversion shows the pixels OpenCV's BGR → RGBA conversion gives.
    #[test]
    fn a_bgr_frame_shows_the_pixels_of_opencv_s_rgba_conversion() {
        let mut frame = Mat::new_rows_cols_with_default(5, 7, CV_8UC3, Scalar::all(0.0)).unwrap();
        for y in 0..5 {
            for x in 0..7 {
                *frame.at_2d_mut::<Vec3b>(y, x).unwrap() =
                    Vec3b::from([(x * 30) as u8, (y * 50) as u8, (x * y * 7 + 1) as u8]);
            }
        }
        let (w, h, rgba) = to_rgba(&frame).unwrap();
        let expected = ColorImage::from_rgba_unmultiplied([w as usize, h as usize], &rgba);
        let shown = display_image(&frame).unwrap();
        assert_eq!(shown.size, [7, 5]);
        assert_eq!(shown.size, expected.size);
        assert_eq!(shown.pixels, expected.pixels);
        let p = display_image(&frame).unwrap().pixels[2 * 7 + 3];
        assert_eq!((p.r(), p.g(), p.b(), p.a()), (2 * 3 * 7 + 1, 100, 90, 255));
    }
}
