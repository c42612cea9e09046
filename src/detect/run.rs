//! Running a [`Detector`] over a camera's frames, with the results cached per frame in the
//! project's detection CSV: a sidecar `detections/<camera>.cache.json` records which detector
//! (its [`Detector::fingerprint`]) produced which frames, so a second run skips frames already
//! done and a run with another detector or other settings starts the table afresh.

use super::{BgSubDetector, Detection, DetectionTable, OnnxDetector};
use crate::config::DetectorKind;
use crate::io::{parse_json, read_text, write_atomic};
use crate::project::{CameraSpec, Project};
use crate::video::FrameSource;
use crate::{Error, Result};
use opencv::core::Mat;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Makes bird boxes from one frame (BGR, 8-bit, as [`FrameSource::read`] returns).
pub trait Detector: Send {
    /// A short name for reports (`onnx`, `bgsub`).
    fn name(&self) -> &str;
    /// Changes whenever the detector would give other boxes (model file, settings): the key
    /// of the per-frame cache.
    fn fingerprint(&self) -> String;
    /// The boxes of one frame, pixels of that frame.
    fn detect(&mut self, image: &Mat) -> Result<Vec<Detection>>;
    /// The boxes of several frames of one camera, in order (a model with a dynamic batch runs
    /// them at once; by default one by one).
    fn detect_batch(&mut self, images: &[Mat]) -> Result<Vec<Vec<Detection>>> {
        images.iter().map(|image| self.detect(image)).collect()
    }
    /// How many frames [`detect_camera`] hands to [`Detector::detect_batch`] at once. Default 1.
    fn batch_size(&self) -> usize {
        1
    }
}

/// Which frames of a detection CSV a detector produced.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DetectionCache {
    pub detector: String,
    /// Half-open frame ranges `[start, end)`, sorted and disjoint.
    pub frames: Vec<[usize; 2]>,
}

impl DetectionCache {
    /// The cache file beside a detection CSV.
    pub fn path_for(csv: &Path) -> PathBuf {
        csv.with_extension("cache.json")
    }

    /// Reads the cache of `csv`; none when absent.
    pub fn load(csv: &Path) -> Result<Option<Self>> {
        let path = Self::path_for(csv);
        if !path.exists() {
            return Ok(None);
        }
        let text = read_text(&path)?;
        Ok(Some(parse_json(&path, &text)?))
    }

    pub fn save(&self, csv: &Path) -> Result<()> {
        let path = Self::path_for(csv);
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::Write { path: path.clone(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(&path, text.as_bytes())
    }

    pub fn contains(&self, frame: usize) -> bool {
        self.frames.iter().any(|[a, b]| (*a..*b).contains(&frame))
    }

    /// Marks one frame as done (merging adjacent ranges).
    pub fn insert(&mut self, frame: usize) {
        if self.contains(frame) {
            return;
        }
        self.frames.push([frame, frame + 1]);
        self.frames.sort();
        let mut merged: Vec<[usize; 2]> = Vec::with_capacity(self.frames.len());
        for r in self.frames.drain(..) {
            match merged.last_mut() {
                Some(last) if last[1] >= r[0] => last[1] = last[1].max(r[1]),
                _ => merged.push(r),
            }
        }
        self.frames = merged;
    }
}

/// What one camera's detection run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraDetectionSummary {
    pub camera: String,
    pub detector: String,
    pub csv: PathBuf,
    /// Frames asked for (camera frame indices, end exclusive).
    pub frames: [usize; 2],
    pub frames_detected: usize,
    /// Frames skipped because the cache already held them for this detector.
    pub frames_cached: usize,
    /// Boxes in the asked frames.
    pub boxes: usize,
    /// Boxes in the whole CSV after the run.
    pub boxes_total: usize,
    /// The CSV held boxes of another detector (or of unknown origin) that were replaced.
    pub replaced_previous: bool,
    /// Mean time to decode a frame, milliseconds (0 when no frame was detected).
    pub decode_ms_per_frame: f64,
    /// Mean time of the detector on a frame, milliseconds.
    pub detect_ms_per_frame: f64,
}

/// A camera's run: its summary and the camera's whole table afterwards.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraDetection {
    pub summary: CameraDetectionSummary,
    pub table: DetectionTable,
}

/// How [`detect_camera`] treats the project's files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DetectOptions {
    /// Detect every frame again even when the cache holds it.
    pub force: bool,
    /// Only measure: neither read nor write the CSV and its cache (benchmarks).
    pub dry_run: bool,
}

/// Runs `detector` over `frames` of `source` and stores the boxes in `csv` (atomically, every
/// 300 detected frames and at the end), skipping frames the cache holds for this detector
/// unless `options.force`. `progress(done, total)` is called after each frame; when it returns
/// `false` the run stops there, stores the frames detected so far (the cache lets the next run
/// go on from them) and returns the error [`is_detection_cancelled`] recognises.
pub fn detect_camera(
    camera: &str,
    csv: &Path,
    detector: &mut dyn Detector,
    source: &mut dyn FrameSource,
    frames: Range<usize>,
    options: DetectOptions,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<CameraDetection> {
    const SAVE_EVERY: usize = 300;
    let fingerprint = detector.fingerprint();
    let force = options.force || options.dry_run;
    let write = !options.dry_run;
    let cache = if write { DetectionCache::load(csv)? } else { None };
    let same_detector = cache.as_ref().is_some_and(|c| c.detector == fingerprint);
    let (mut table, mut cache, replaced_previous) = if same_detector {
        (DetectionTable::load(csv)?, cache.unwrap_or_default(), false)
    } else {
        let existed = write && csv.exists();
        (DetectionTable::default(), DetectionCache { detector: fingerprint, frames: Vec::new() }, existed)
    };
    let frames = frames.start.min(source.info().frame_count)..frames.end.min(source.info().frame_count);
    let total = frames.len();
    let (mut detected, mut cached) = (0usize, 0usize);
    let (mut decode_secs, mut detect_secs) = (0.0, 0.0);
    // Frames to detect wait here until a batch is full (or the range ends).
    let batch = detector.batch_size().max(1);
    let mut pending: Vec<(usize, Mat)> = Vec::with_capacity(batch);
    let mut done = 0usize;
    let last = frames.end.saturating_sub(1);
    let mut cancelled = false;
    for f in frames.clone() {
        if cancelled {
            break;
        }
        if !force && cache.contains(f) {
            cached += 1;
            done += 1;
            cancelled = !progress(done, total);
        } else {
            let t0 = Instant::now();
            pending.push((f, source.read(f)?));
            decode_secs += t0.elapsed().as_secs_f64();
        }
        if pending.len() < batch && f != last {
            continue;
        }
        if pending.is_empty() {
            continue;
        }
        let t1 = Instant::now();
        let (batch_frames, images): (Vec<usize>, Vec<Mat>) = pending.drain(..).unzip();
        let results = detector.detect_batch(&images)?;
        detect_secs += t1.elapsed().as_secs_f64();
        if results.len() != batch_frames.len() {
            return Err(Error::Usage(format!(
                "detector {} returned {} results for {} frames",
                detector.name(),
                results.len(),
                batch_frames.len()
            )));
        }
        for (f, boxes) in batch_frames.into_iter().zip(results) {
            if boxes.is_empty() {
                table.frames.remove(&f);
            } else {
                table.frames.insert(f, boxes);
            }
            cache.insert(f);
            detected += 1;
            if write && detected % SAVE_EVERY == 0 {
                table.save(csv)?;
                cache.save(csv)?;
            }
            done += 1;
            cancelled |= !progress(done, total);
        }
    }
    if write && (detected > 0 || replaced_previous || !csv.exists()) {
        table.save(csv)?;
        cache.save(csv)?;
    }
    if cancelled {
        return Err(Error::Usage(DETECTION_CANCELLED.into()));
    }
    let per = |s: f64| if detected > 0 { 1000.0 * s / detected as f64 } else { 0.0 };
    let summary = CameraDetectionSummary {
        camera: camera.to_string(),
        detector: detector.name().to_string(),
        csv: csv.to_path_buf(),
        frames: [frames.start, frames.end],
        frames_detected: detected,
        frames_cached: cached,
        boxes: frames.clone().map(|f| table.frame(f).len()).sum(),
        boxes_total: table.frames.values().map(Vec::len).sum(),
        replaced_previous,
        decode_ms_per_frame: per(decode_secs),
        detect_ms_per_frame: per(detect_secs),
    };
    Ok(CameraDetection { summary, table })
}

/// The message of the error a cancelled detection returns.
pub const DETECTION_CANCELLED: &str = "the detection was cancelled (the frames detected so far are kept)";

/// Whether an error is the one a cancelled detection returns.
pub fn is_detection_cancelled(error: &Error) -> bool {
    matches!(error, Error::Usage(m) if m == DETECTION_CANCELLED)
}

/// What [`detect_project`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectRequest {
    /// `Onnx` or `Bgsub` (imported boxes have nothing to run).
    pub kind: DetectorKind,
    /// The cameras, by name, in this order.
    pub cameras: Vec<String>,
    /// Project frames (each camera's frame offset applies; end exclusive); `None`: every frame
    /// of each camera's video.
    pub frames: Option<Range<usize>>,
    /// The ONNX model (default: the project's `[detector.onnx] model`).
    pub model: Option<PathBuf>,
    pub options: DetectOptions,
}

/// Runs the requested detector over each requested camera of the project and stores each
/// camera's boxes in `detections/<camera>.csv` (see [`detect_camera`]), one camera after
/// another. `progress(camera, done, total)` is called after each frame; returning `false`
/// cancels (the cameras done and the frames of the current one stay stored).
pub fn detect_project(
    project: &Project,
    request: &DetectRequest,
    progress: &mut dyn FnMut(&str, usize, usize) -> bool,
) -> Result<Vec<CameraDetection>> {
    let cameras =
        request.cameras.iter().map(|name| project.camera(name).cloned()).collect::<Result<Vec<CameraSpec>>>()?;
    if cameras.is_empty() {
        return Err(Error::Usage("no camera to detect boxes in".into()));
    }
    let mut onnx = match request.kind {
        DetectorKind::Onnx => {
            let model = match &request.model {
                Some(m) => m.clone(),
                None if !project.spec.detector.onnx.model.is_empty() => {
                    project.resolve(&project.spec.detector.onnx.model)
                }
                None => {
                    return Err(Error::Usage(
                        "no ONNX model: give --model PATH or set [detector.onnx] model in project.toml".into(),
                    ))
                }
            };
            Some(OnnxDetector::new(&model, &project.spec.detector.onnx)?)
        }
        DetectorKind::Bgsub => None,
        DetectorKind::Csv => {
            return Err(Error::Usage(
                "imported boxes (detector kind \"csv\") have no detector to run: import them with \
                 aviary detect --detector csv --from FILE --camera NAME"
                    .into(),
            ))
        }
    };
    let layout = project.layout();
    let mut results = Vec::with_capacity(cameras.len());
    for cam in &cameras {
        let mut source = crate::video::open_camera(project, cam)?;
        let count = source.info().frame_count;
        let frames = match &request.frames {
            Some(r) => {
                let map = |f: usize| (f as i64 + cam.frame_offset).clamp(0, count as i64) as usize;
                map(r.start)..map(r.end)
            }
            None => 0..count,
        };
        let mut bgsub;
        let detector: &mut dyn Detector = match &mut onnx {
            Some(d) => d,
            None => {
                let scale = source.info().width as f64 / 1920.0;
                let config = project.spec.detector.bgsub.scaled(scale);
                bgsub = BgSubDetector::from_source(source.as_mut(), &config)?;
                &mut bgsub
            }
        };
        let csv = layout.detections(&cam.name);
        let mut camera_progress = |done: usize, total: usize| progress(&cam.name, done, total);
        results.push(detect_camera(
            &cam.name,
            &csv,
            detector,
            source.as_mut(),
            frames,
            request.options,
            &mut camera_progress,
        )?);
    }
    Ok(results)
}

/// Writes imported boxes as a camera's detection CSV (atomically) and drops its cache: the
/// boxes come from no detector this build can rerun.
pub fn store_imported(csv: &Path, table: &DetectionTable) -> Result<()> {
    table.save(csv)?;
    let cache = DetectionCache::path_for(csv);
    if cache.exists() {
        std::fs::remove_file(&cache).map_err(|source| Error::Write { path: cache, source })?;
    }
    Ok(())
}
