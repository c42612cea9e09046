//! Frame sources: video files through OpenCV videoio (MP4/MOV as GoPros write them) or the FFmpeg
//! shim ([`FfmpegVideo`]: the app's scrubbing, and the batch pipeline's grey decoding), and folders
//! of JPG/PNG frames, with frame-accurate random access by index.

use crate::project::{CameraSpec, Project};
use crate::{Error, Result};
use opencv::core::{Mat, MatTraitConst};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, videoio};
use std::path::{Path, PathBuf};

pub mod ffmpeg;
pub mod proxy;
pub use ffmpeg::{FfmpegVideo, ReadCost};

/// What a source says about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    pub path: PathBuf,
    pub frame_count: usize,
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    /// A folder of frames or a frame pattern (each frame its own image file), not a video.
    pub frame_folder: bool,
}

/// A source of frames addressed by index (BGR, 8-bit, as OpenCV decodes). An implementation
/// provides at least one of `read` and `read_into` (each defaults to the other).
pub trait FrameSource: Send {
    fn info(&self) -> &SourceInfo;
    /// Decodes frame `index` (0-based). Sequential reads are cheap; a jump seeks.
    fn read(&mut self, index: usize) -> Result<Mat> {
        let mut frame = Mat::default();
        self.read_into(index, &mut frame)?;
        Ok(frame)
    }
    /// As [`Self::read`], decoding into `frame` (its buffer is reused when it has the frame's
    /// size and type and no other owner).
    fn read_into(&mut self, index: usize, frame: &mut Mat) -> Result<()> {
        *frame = self.read(index)?;
        Ok(())
    }
    /// Frame `index` as 8-bit grey (what SIFT, Canny and background subtraction work on), into
    /// `frame`. Sources that can give grey without decoding colour first ([`FfmpegVideo`]: the
    /// luma plane) override this; the default converts the BGR frame as OpenCV does.
    fn read_grey_into(&mut self, index: usize, frame: &mut Mat) -> Result<()> {
        let colour = self.read(index)?;
        imgproc::cvt_color_def(&colour, frame, imgproc::COLOR_BGR2GRAY)?;
        Ok(())
    }
    /// Whether [`Self::read_grey_into`] reads grey from the decoder itself (and so can differ from
    /// converting [`Self::read`]'s BGR frame by a grey level); false: it converts that frame.
    fn decodes_grey(&self) -> bool {
        false
    }
}

/// How the engine's batch pipeline decodes its frames (`aviary run`, `aviary bench`, the app's
/// match view: all read a frame the same way, so they see the same pixels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PipelineDecoding {
    /// Video files through the FFmpeg reader as grey (the luma plane; no colour conversion, one
    /// decoding thread per camera), frame folders and files it cannot open through OpenCV.
    #[default]
    Grey,
    /// Every source through OpenCV's `VideoCapture` as BGR (the reader before grey decoding; kept
    /// for comparison in `aviary bench --decoding opencv-bgr`).
    OpencvBgr,
}

/// Opens a camera's source for the batch pipeline as `decoding` says (see [`PipelineDecoding`]).
pub fn open_camera_for_pipeline(
    project: &Project,
    camera: &CameraSpec,
    decoding: PipelineDecoding,
) -> Result<Box<dyn FrameSource>> {
    if decoding == PipelineDecoding::Grey {
        if let Some(video) = open_with_shim(&project.resolve(&camera.source), 1) {
            return Ok(Box::new(video));
        }
    }
    open_camera(project, camera)
}

/// `path` opened by the FFmpeg shim on `threads` threads when it is an existing video file the
/// shim can open; `None` for frame folders and patterns, missing files and files it cannot open
/// (the callers then use OpenCV's reader, whose error the user sees when neither can).
fn open_with_shim(path: &Path, threads: usize) -> Option<FfmpegVideo> {
    if is_frame_folder(path) || !path.exists() {
        return None;
    }
    FfmpegVideo::open(path, threads).ok()
}

/// Decoding threads for a seeking reader of one of `cameras` sources shown together: one each
/// when there are several (they are read at once, [`read_each_at_once`]: one thread per video
/// keeps both cores busy without the frame threads' hand-over costs), as many as the machine has
/// for a single video.
pub fn seeking_threads(cameras: usize) -> usize {
    if cameras > 1 {
        1
    } else {
        0
    }
}

/// Reads one frame of each of several sources at once, one thread per source, so that a jump of
/// every camera to a new frame costs about its slowest seek instead of the sum of them. `each`
/// runs on the reading thread as soon as its frame is read (with the read's position in `reads`),
/// so a caller can show the first frames while the others decode; the results come back in
/// `reads`' order. A single read runs on the calling thread; a read whose thread cannot be
/// started (the process is out of threads) fails with that reason.
pub fn read_each_at_once<T: Send>(
    reads: Vec<(&mut dyn FrameSource, usize)>,
    each: impl Fn(usize, Result<Mat>) -> T + Sync,
) -> Vec<T> {
    if reads.len() == 1 {
        return reads.into_iter().map(|(source, index)| each(0, source.read(index))).collect();
    }
    let each = &each;
    std::thread::scope(|scope| {
        let running: Vec<_> = reads
            .into_iter()
            .enumerate()
            .map(|(k, (source, index))| {
                let path = source.info().path.clone();
                std::thread::Builder::new()
                    .name(format!("read-{k}"))
                    .spawn_scoped(scope, move || each(k, source.read(index)))
                    .map_err(|e| (k, Error::video(path, format!("cannot start a thread to read frame {index}: {e}"))))
            })
            .collect();
        running
            .into_iter()
            .map(|started| match started {
                Ok(handle) => handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
                Err((k, error)) => each(k, Err(error)),
            })
            .collect()
    })
}

/// Frame `index` of `source` in colour (BGR, for display) and as the pipeline takes it under the
/// default [`PipelineDecoding`] (grey), decoding it once.
pub fn read_colour_and_pipeline(source: &mut dyn FrameSource, index: usize) -> Result<(Mat, Mat)> {
    let colour = source.read(index)?;
    let mut grey = Mat::default();
    if source.decodes_grey() {
        // The frame just decoded: converted again, not decoded again.
        source.read_grey_into(index, &mut grey)?;
    } else {
        imgproc::cvt_color_def(&colour, &mut grey, imgproc::COLOR_BGR2GRAY)?;
    }
    Ok((colour, grey))
}

/// Reads frame `index` of `source` as the pipeline takes it under `decoding`: grey, or BGR.
pub fn read_for_pipeline(
    source: &mut dyn FrameSource,
    index: usize,
    decoding: PipelineDecoding,
    frame: &mut Mat,
) -> Result<()> {
    match decoding {
        PipelineDecoding::Grey => source.read_grey_into(index, frame),
        PipelineDecoding::OpencvBgr => source.read_into(index, frame),
    }
}

/// An error naming the video unless `index` is one of its frames.
fn check_index(info: &SourceInfo, index: usize) -> Result<()> {
    if index >= info.frame_count {
        return Err(Error::video(
            &info.path,
            format!("frame {index} is past the end (the video has {} frames)", info.frame_count),
        ));
    }
    Ok(())
}

/// Opens a camera's source as the project describes it.
pub fn open_camera(project: &Project, camera: &CameraSpec) -> Result<Box<dyn FrameSource>> {
    open_source(&project.resolve(&camera.source)).map_err(|e| match e {
        Error::Video { path, message } => {
            Error::Video { path, message: format!("camera '{}': {message}", camera.name) }
        }
        other => other,
    })
}

/// Whether a source path names a folder of frames or a frame pattern (`frames/%06d.jpg`), not a
/// video file.
pub(crate) fn is_frame_folder(path: &Path) -> bool {
    path.is_dir() || path.to_string_lossy().contains('%')
}

/// Opens a video file, a frame folder, or a printf-style frame pattern (`dir/%06d.jpg`).
pub fn open_source(path: &Path) -> Result<Box<dyn FrameSource>> {
    let text = path.to_string_lossy();
    if text.contains('%') {
        return Ok(Box::new(FrameFolder::from_pattern(path)?));
    }
    if path.is_dir() {
        return Ok(Box::new(FrameFolder::from_dir(path)?));
    }
    Ok(Box::new(VideoFile::open(path)?))
}

/// As [`open_source`], but video files open with the FFmpeg reader made for random access
/// ([`FfmpegVideo`], decoding on `threads` threads, 0 = all cores) — for scrubbing in the app.
/// Falls back to OpenCV's reader for a file FFmpeg's shim cannot open, so that reader's error
/// message is the one the user sees when neither can.
pub fn open_source_for_seeking(path: &Path, threads: usize) -> Result<Box<dyn FrameSource>> {
    match open_with_shim(path, threads) {
        Some(video) => Ok(Box::new(video)),
        None => open_source(path),
    }
}

/// A video file decoded by OpenCV.
pub struct VideoFile {
    info: SourceInfo,
    capture: videoio::VideoCapture,
    /// Index of the frame the next `read()` of the capture returns.
    next_index: usize,
}

impl VideoFile {
    pub fn open(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Err(Error::video(path, "file not found"));
        }
        std::fs::File::open(path).map_err(|source| Error::Read { path: path.to_path_buf(), source })?;
        let capture = videoio::VideoCapture::from_file(path, videoio::CAP_FFMPEG)
            .or_else(|_| videoio::VideoCapture::from_file(path, videoio::CAP_ANY))?;
        if !capture.is_opened()? {
            return Err(Error::video(
                path,
                "cannot be opened as a video (unknown container or codec, or a damaged file)",
            ));
        }
        let frame_count = capture.get(videoio::CAP_PROP_FRAME_COUNT)?;
        let fps = capture.get(videoio::CAP_PROP_FPS)?;
        let width = capture.get(videoio::CAP_PROP_FRAME_WIDTH)?;
        let height = capture.get(videoio::CAP_PROP_FRAME_HEIGHT)?;
        if !(frame_count.is_finite() && frame_count >= 1.0) || width < 1.0 || height < 1.0 {
            return Err(Error::video(path, "the container reports no frames (truncated or damaged file?)"));
        }
        let info = SourceInfo {
            path: path.to_path_buf(),
            frame_count: frame_count as usize,
            fps,
            width: width as u32,
            height: height as u32,
            frame_folder: false,
        };
        Ok(Self { info, capture, next_index: 0 })
    }

    /// Decodes every frame (grab only, no colour conversion) and returns how many there are; use
    /// it to check the container's frame count.
    pub fn count_decodable_frames(&mut self) -> Result<usize> {
        self.capture.set(videoio::CAP_PROP_POS_FRAMES, 0.0)?;
        let mut n = 0;
        while self.capture.grab()? {
            n += 1;
        }
        self.next_index = n;
        Ok(n)
    }
}

impl FrameSource for VideoFile {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_into(&mut self, index: usize, frame: &mut Mat) -> Result<()> {
        check_index(&self.info, index)?;
        if index != self.next_index {
            // Short forward jumps are cheaper to decode through than to seek.
            if index > self.next_index && index - self.next_index <= 15 {
                while self.next_index < index {
                    if !self.capture.grab()? {
                        return Err(Error::video(&self.info.path, format!("cannot decode frame {}", self.next_index)));
                    }
                    self.next_index += 1;
                }
            } else {
                self.capture.set(videoio::CAP_PROP_POS_FRAMES, index as f64)?;
                self.next_index = index;
            }
        }
        let ok = self.capture.read(frame)?;
        if !ok || frame.empty() {
            // After a failed read FFmpeg's capture often stays failed (even for good frames after a
            // damaged stretch): start a fresh one so the next frame gets its own chance.
            if let Ok(fresh) = videoio::VideoCapture::from_file(&self.info.path, videoio::CAP_FFMPEG) {
                if fresh.is_opened().unwrap_or(false) {
                    self.capture = fresh;
                    self.next_index = 0;
                } else {
                    self.next_index = usize::MAX;
                }
            } else {
                self.next_index = usize::MAX;
            }
            return Err(Error::video(
                &self.info.path,
                format!("cannot decode frame {index} (damaged or truncated stream)"),
            ));
        }
        self.next_index = index + 1;
        Ok(())
    }
}

/// A folder of numbered image frames.
pub struct FrameFolder {
    info: SourceInfo,
    files: Vec<PathBuf>,
}

const IMAGE_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "png", "bmp", "tif", "tiff"];

fn trailing_number(stem: &str) -> Option<u64> {
    let digits: String =
        stem.chars().rev().take_while(|c| c.is_ascii_digit()).collect::<Vec<_>>().into_iter().rev().collect();
    digits.parse().ok()
}

impl FrameFolder {
    /// Every image in `dir` whose name ends in a frame number; the numbers must be contiguous.
    pub fn from_dir(dir: &Path) -> Result<Self> {
        let entries = std::fs::read_dir(dir).map_err(|source| Error::Read { path: dir.to_path_buf(), source })?;
        let mut numbered = Vec::new();
        for entry in entries.flatten() {
            let path = entry.path();
            let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
            if !ext.is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.as_str())) {
                continue;
            }
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            if let Some(n) = trailing_number(stem) {
                numbered.push((n, path));
            }
        }
        if numbered.is_empty() {
            return Err(Error::video(dir, "the frame folder holds no numbered JPG/PNG images"));
        }
        numbered.sort();
        for pair in numbered.windows(2) {
            if pair[1].0 == pair[0].0 {
                return Err(Error::video(
                    dir,
                    format!(
                        "two frames share number {}: {} and {}",
                        pair[0].0,
                        pair[0].1.display(),
                        pair[1].1.display()
                    ),
                ));
            }
            if pair[1].0 != pair[0].0 + 1 {
                return Err(Error::video(
                    dir,
                    format!(
                        "the frame folder has a gap: frames {}..{} are missing (after {})",
                        pair[0].0 + 1,
                        pair[1].0 - 1,
                        pair[0].1.file_name().unwrap_or_default().to_string_lossy()
                    ),
                ));
            }
        }
        Self::from_files(dir, numbered.into_iter().map(|(_, p)| p).collect())
    }

    /// A printf-style pattern such as `frames/%06d.jpg`, numbered from 0 or 1.
    pub fn from_pattern(pattern: &Path) -> Result<Self> {
        let text = pattern.to_string_lossy().to_string();
        let format = |n: usize| -> Option<PathBuf> {
            let start = text.find('%')?;
            let end = start + text[start..].find('d')?;
            let spec = &text[start + 1..end];
            let width: usize = spec.trim_start_matches('0').parse().unwrap_or(0);
            let num = if spec.starts_with('0') { format!("{n:0width$}") } else { format!("{n}") };
            Some(PathBuf::from(format!("{}{}{}", &text[..start], num, &text[end + 1..])))
        };
        if format(0).is_none() {
            return Err(Error::video(pattern, "a frame pattern needs a %d (for example %06d) for the frame number"));
        }
        let first = if format(0).is_some_and(|p| p.exists()) { 0 } else { 1 };
        let mut files = Vec::new();
        let mut n = first;
        while let Some(p) = format(n).filter(|p| p.exists()) {
            files.push(p);
            n += 1;
        }
        if files.is_empty() {
            return Err(Error::video(pattern, "no frame matches the pattern (tried numbers 0 and 1)"));
        }
        // A later frame after a hole is a gap, not the end.
        for probe in n + 1..n + 50 {
            if format(probe).is_some_and(|p| p.exists()) {
                return Err(Error::video(
                    pattern,
                    format!("the frame folder has a gap: frame {n} is missing but frame {probe} exists"),
                ));
            }
        }
        let dir = pattern.parent().unwrap_or(Path::new(".")).to_path_buf();
        Self::from_files(&dir, files)
    }

    fn from_files(dir: &Path, files: Vec<PathBuf>) -> Result<Self> {
        let first = imgcodecs::imread(&files[0], imgcodecs::IMREAD_COLOR)?;
        if first.empty() {
            return Err(Error::video(&files[0], "cannot be decoded as an image"));
        }
        let info = SourceInfo {
            path: dir.to_path_buf(),
            frame_count: files.len(),
            fps: 0.0,
            width: first.cols() as u32,
            height: first.rows() as u32,
            frame_folder: true,
        };
        Ok(Self { info, files })
    }
}

impl FrameSource for FrameFolder {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read(&mut self, index: usize) -> Result<Mat> {
        let path = self.files.get(index).ok_or_else(|| {
            Error::video(
                &self.info.path,
                format!("frame {index} is past the end (the folder has {} frames)", self.files.len()),
            )
        })?;
        let frame = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR)?;
        if frame.empty() {
            return Err(Error::video(path, "cannot be decoded as an image"));
        }
        if frame.cols() as u32 != self.info.width || frame.rows() as u32 != self.info.height {
            return Err(Error::video(
                path,
                format!(
                    "is {}×{} but the folder's first frame is {}×{}",
                    frame.cols(),
                    frame.rows(),
                    self.info.width,
                    self.info.height
                ),
            ));
        }
        Ok(frame)
    }
}

/// A decoded frame as tightly packed RGBA bytes (for display).
pub fn to_rgba(frame: &Mat) -> Result<(u32, u32, Vec<u8>)> {
    let mut rgba = Mat::default();
    imgproc::cvt_color_def(frame, &mut rgba, imgproc::COLOR_BGR2RGBA)?;
    let bytes = rgba.data_bytes()?.to_vec();
    Ok((rgba.cols() as u32, rgba.rows() as u32, bytes))
}

/// A problem found when checking the project's sources against `project.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceReport {
    pub camera: String,
    pub info: Option<SourceInfo>,
    pub problems: Vec<String>,
}

/// Opens every camera's source and compares it with what `project.toml` says (size, fps) and
/// with the other cameras (frame counts after offsets).
pub fn check_sources(project: &Project) -> Vec<SourceReport> {
    let mut reports = Vec::new();
    for cam in &project.spec.cameras {
        let mut problems = Vec::new();
        let info = match open_camera(project, cam) {
            Ok(src) => {
                let info = src.info().clone();
                if info.width != cam.width || info.height != cam.height {
                    problems.push(format!(
                        "the source is {}×{} but project.toml says {}×{}",
                        info.width, info.height, cam.width, cam.height
                    ));
                }
                if info.fps > 0.0 && (info.fps - cam.fps).abs() > 0.01 * cam.fps {
                    problems
                        .push(format!("the source runs at {:.3} fps but project.toml says {:.3}", info.fps, cam.fps));
                }
                Some(info)
            }
            Err(e) => {
                problems.push(format!("{e:#}"));
                None
            }
        };
        reports.push(SourceReport { camera: cam.name.clone(), info, problems });
    }
    // Frame counts after offsets.
    let usable: Vec<(usize, i64)> = reports
        .iter()
        .zip(&project.spec.cameras)
        .filter_map(|(r, c)| r.info.as_ref().map(|i| (i.frame_count, c.frame_offset)))
        .collect();
    if let Some(min_len) = usable.iter().map(|(n, off)| *n as i64 - off).min() {
        for (r, c) in reports.iter_mut().zip(&project.spec.cameras) {
            if let Some(info) = &r.info {
                let len = info.frame_count as i64 - c.frame_offset;
                if len != min_len {
                    r.problems.push(format!(
                        "has {} synchronized frames while the shortest camera has {min_len}; frames past {min_len} are not used",
                        len
                    ));
                }
            }
        }
    }
    reports
}
