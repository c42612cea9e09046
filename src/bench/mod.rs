//! Benchmarks of the engine, measured in one process and one run so that their ratios compare
//! like with like: (a) decoding only, (b) the pipeline with per-stage thread-CPU hooks, (c) the
//! full pipeline as `aviary run` drives it (decode, process, statistics, tracking), plus the
//! process's peak resident memory and a resident-memory curve. Also the GUI-side costs: random
//! seeks in a video and the Voronoi rebuild after a landmark drag. Numbers only — no assertions.

use crate::calib::CalibrationSet;
use crate::landmarks::{BoundedVoronoi, Landmark2d};
use crate::pipeline::run::track_frame;
use crate::pipeline::{FrameReader, Pipeline, StageTimes, StatsAccumulator};
use crate::project::{ImagePoints, Project};
use crate::track::Tracker;
use crate::video::{FrameSource, PipelineDecoding, VideoFile};
use crate::{Error, Result};
use serde::Serialize;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;

/// CPU time consumed by the calling thread, seconds.
pub fn thread_cpu_secs() -> f64 {
    cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// CPU time consumed by the whole process (all threads), seconds.
pub fn process_cpu_secs() -> f64 {
    cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn cpu_clock(clock: libc::clockid_t) -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec we pass; both clocks exist on Linux.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    if rc != 0 {
        return 0.0;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// A thread-CPU stopwatch for the stage hooks; a disabled one reads no clock and returns 0.
pub struct Lap {
    last_secs: Option<f64>,
}

impl Lap {
    pub fn start(enabled: bool) -> Self {
        Self { last_secs: enabled.then(thread_cpu_secs) }
    }

    /// Seconds since the start or the previous `take` (0 when disabled).
    pub fn take(&mut self) -> f64 {
        match &mut self.last_secs {
            Some(last) => {
                let now = thread_cpu_secs();
                let d = now - *last;
                *last = now;
                d
            }
            None => 0.0,
        }
    }
}

/// A `kB` field of /proc/self/status (`VmHWM`, `VmRSS`), in MiB; `None` off Linux.
fn proc_status_mib(field: &str) -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    let kib: f64 = line[field.len()..].trim_start_matches(':').split_whitespace().next()?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Peak resident memory of this process so far, MiB.
pub fn peak_rss_mib() -> Option<f64> {
    proc_status_mib("VmHWM")
}

/// Resident memory of this process now, MiB.
pub fn rss_mib() -> Option<f64> {
    proc_status_mib("VmRSS")
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// First project frame.
    pub start_frame: usize,
    /// Number of frames (clipped to the frames every camera has).
    pub frames: usize,
    /// Only these cameras (by name); `None` = all.
    pub cameras: Option<Vec<String>>,
    /// Sample the resident memory every this many frames of the full run (0 = never).
    pub rss_every: usize,
    /// How frames are decoded in every phase.
    pub reader: ReaderMode,
    /// What decodes them: grey through FFmpeg (as `aviary run`) or BGR through OpenCV.
    pub decoding: PipelineDecoding,
    /// Only the full run (for long memory curves): no decode-only and no stage-hook phase.
    pub full_only: bool,
    /// SIFT on the boxes live tracks claimed too (`tracking.sift_claimed_boxes`).
    pub sift_claimed_boxes: bool,
    /// SIFT on the boxes no other view's box could pair with too (`matching.sift_unpairable_boxes`).
    pub sift_unpairable_boxes: bool,
}

/// How the benchmark decodes: as `aviary run` does (read-ahead threads) or inline on the calling
/// thread with rayon across cameras (the earlier way, kept for comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ReaderMode {
    Prefetch,
    Inline,
}

enum Frames {
    Prefetch(crate::pipeline::PrefetchReader),
    Inline(FrameReader),
}

impl Frames {
    fn open(project: &Project, mode: ReaderMode, decoding: PipelineDecoding, range: Range<usize>) -> Result<Self> {
        let reader = FrameReader::open_with(project, decoding)?;
        Ok(match mode {
            ReaderMode::Prefetch => Frames::Prefetch(reader.prefetch(range, crate::pipeline::PREFETCH_DEPTH)),
            ReaderMode::Inline => Frames::Inline(reader),
        })
    }

    fn read(&mut self, frame: usize) -> Result<Vec<Option<opencv::core::Mat>>> {
        match self {
            Frames::Prefetch(p) => p.read(frame),
            Frames::Inline(r) => r.read(frame),
        }
    }

    fn recycle(&self, images: Vec<Option<opencv::core::Mat>>) {
        if let Frames::Prefetch(p) = self {
            p.recycle(images);
        }
    }
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            start_frame: 0,
            frames: 100,
            cameras: None,
            rss_every: 10,
            reader: ReaderMode::Prefetch,
            decoding: PipelineDecoding::default(),
            full_only: false,
            sift_claimed_boxes: false,
            sift_unpairable_boxes: false,
        }
    }
}

/// Time of one phase over the benchmark's frames.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PhaseTiming {
    pub wall_secs: f64,
    /// Process CPU (all threads).
    pub cpu_secs: f64,
    pub frames: usize,
    pub camera_frames: usize,
    pub camera_frames_per_sec: f64,
    pub wall_ms_per_frame: f64,
    pub cpu_ms_per_frame: f64,
}

impl PhaseTiming {
    fn new(wall_secs: f64, cpu_secs: f64, frames: usize, cameras: usize) -> Self {
        let per = |s: f64| if frames > 0 { 1000.0 * s / frames as f64 } else { 0.0 };
        Self {
            wall_secs,
            cpu_secs,
            frames,
            camera_frames: frames * cameras,
            camera_frames_per_sec: if wall_secs > 0.0 { (frames * cameras) as f64 / wall_secs } else { 0.0 },
            wall_ms_per_frame: per(wall_secs),
            cpu_ms_per_frame: per(cpu_secs),
        }
    }
}

/// Thread-CPU milliseconds of each stage per camera-frame (pair stages per pair-frame).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StageMs {
    pub decode: f64,
    pub masking: f64,
    pub sift: f64,
    pub matching: f64,
    pub rejection: f64,
    pub clustering: f64,
    pub triangulation: f64,
    pub tracking: f64,
}

/// One resident-memory sample of the full run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RssSample {
    pub frame: usize,
    pub rss_mib: f64,
}

/// Everything `aviary bench` measured.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub project: String,
    pub cameras: Vec<String>,
    pub frames: [usize; 2],
    pub pairs: usize,
    /// Detection boxes per camera-frame, on average.
    pub boxes_per_camera_frame: f64,
    /// Whether the full run included tracking (needs every camera calibrated).
    pub tracking: bool,
    pub sift: bool,
    pub reader: ReaderMode,
    pub decoding: PipelineDecoding,
    pub threads: usize,
    pub open_secs: f64,
    pub decode_only: PhaseTiming,
    /// The pipeline with the stage hooks on (decoding inline).
    pub staged: PhaseTiming,
    pub stage_totals: StageTimes,
    /// Per camera-frame for decode/masking/SIFT, per frame for the rest.
    pub stage_ms: StageMs,
    pub full: PhaseTiming,
    /// Full-pipeline wall time over decode-only wall time (the target: ≤ 2).
    pub full_over_decode_wall: f64,
    /// The same for process CPU.
    pub full_over_decode_cpu: f64,
    pub peak_rss_mib: Option<f64>,
    pub rss_curve: Vec<RssSample>,
    /// The full run's matching statistics (keypoints, matches, rejections and — with ground truth
    /// — precision and recall): what a speed-up must leave unchanged.
    pub matching: crate::matching::RunMatchStats,
    pub warnings: Vec<String>,
}

/// Restricts the project to the named cameras (in the given order of the project).
pub fn select_cameras(project: &mut Project, names: &[String]) -> Result<()> {
    for n in names {
        if !project.spec.cameras.iter().any(|c| &c.name == n) {
            let known: Vec<&str> = project.spec.cameras.iter().map(|c| c.name.as_str()).collect();
            return Err(Error::Usage(format!("no camera '{n}' in the project (cameras: {})", known.join(", "))));
        }
    }
    project.spec.cameras.retain(|c| names.contains(&c.name));
    Ok(())
}

/// Runs the three phases on the project's SIFT path.
pub fn run(mut project: Project, options: &BenchOptions) -> Result<BenchReport> {
    if let Some(names) = &options.cameras {
        select_cameras(&mut project, names)?;
    }
    project.spec.params.matching.box_centre_association = false;
    project.spec.params.tracking.sift_claimed_boxes |= options.sift_claimed_boxes;
    project.spec.params.matching.sift_unpairable_boxes |= options.sift_unpairable_boxes;
    let opened = Instant::now();
    let mut pipeline = Pipeline::new(&project, None)?;
    let reader = FrameReader::open(&project)?;
    let open_secs = opened.elapsed().as_secs_f64();
    let available = reader.frame_count();
    drop(reader);
    let start = options.start_frame.min(available);
    let range = start..(start + options.frames).min(available);
    if range.is_empty() {
        return Err(Error::Usage(format!(
            "no frames to benchmark: the project has {available} synchronized frames, asked from frame {}",
            options.start_frame
        )));
    }
    let n_cams = project.spec.cameras.len();
    let calibration = {
        let path = project.layout().calibration;
        if path.exists() {
            CalibrationSet::load(&path)?
        } else {
            CalibrationSet::default()
        }
    };
    let cameras: Option<Vec<_>> =
        project.spec.cameras.iter().map(|c| calibration.camera(&c.name).cloned()).collect::<Option<Vec<_>>>();
    let mut warnings = pipeline.warnings.clone();
    if cameras.is_none() {
        warnings.push("not every camera is calibrated: the full run leaves tracking out".into());
    }
    let fps = project.spec.cameras.first().map(|c| c.fps).unwrap_or(30.0);
    let mut boxes = 0usize;
    for f in range.clone() {
        for c in 0..n_cams {
            if let Some(cf) = pipeline.camera_frame(c, f) {
                boxes += pipeline.detections[c].frame(cf).len();
            }
        }
    }

    // (a) decode only.
    let decode_only = if options.full_only {
        PhaseTiming::new(0.0, 0.0, 0, n_cams)
    } else {
        let mut reader = Frames::open(&project, options.reader, options.decoding, range.clone())?;
        let (t0, c0) = (Instant::now(), process_cpu_secs());
        for frame in range.clone() {
            let images = reader.read(frame)?;
            std::hint::black_box(&images);
            reader.recycle(images);
        }
        PhaseTiming::new(t0.elapsed().as_secs_f64(), process_cpu_secs() - c0, range.len(), n_cams)
    };

    // (b) the pipeline with the stage hooks.
    let mut totals = StageTimes::default();
    let staged = if options.full_only {
        PhaseTiming::new(0.0, 0.0, 0, n_cams)
    } else {
        let mut reader = Frames::open(&project, options.reader, options.decoding, range.clone())?;
        let mut tracker = match &cameras {
            Some(cams) => Some(
                Tracker::new(&project.spec.params.tracking, fps, cams.clone())?
                    .with_triangulation(&project.spec.params.triangulation),
            ),
            None => None,
        };
        let (t0, c0) = (Instant::now(), process_cpu_secs());
        for frame in range.clone() {
            let images = reader.read(frame)?;
            match (&mut tracker, &cameras) {
                (Some(t), Some(cams)) => {
                    track_frame(&mut pipeline, t, cams, frame, &images, Some(&mut totals))?;
                }
                _ => {
                    pipeline.process_timed(frame, &images, Some(&mut totals))?;
                }
            }
            reader.recycle(images);
        }
        PhaseTiming::new(t0.elapsed().as_secs_f64(), process_cpu_secs() - c0, range.len(), n_cams)
    };

    // (c) the full pipeline as `aviary run` drives it.
    let mut rss_curve = Vec::new();
    let matching;
    let full = {
        let mut reader = Frames::open(&project, options.reader, options.decoding, range.clone())?;
        let mut tracker = match &cameras {
            Some(cams) => Some(
                Tracker::new(&project.spec.params.tracking, fps, cams.clone())?
                    .with_triangulation(&project.spec.params.triangulation),
            ),
            None => None,
        };
        let mut stats = StatsAccumulator::default();
        let (t0, c0) = (Instant::now(), process_cpu_secs());
        for (i, frame) in range.clone().enumerate() {
            let images = reader.read(frame)?;
            let result = match (&mut tracker, &cameras) {
                (Some(t), Some(cams)) => track_frame(&mut pipeline, t, cams, frame, &images, None)?,
                _ => pipeline.process(frame, &images)?,
            };
            reader.recycle(images);
            stats.add(&pipeline, &result);
            if options.rss_every > 0 && i % options.rss_every == 0 {
                if let Some(rss_mib) = rss_mib() {
                    rss_curve.push(RssSample { frame, rss_mib });
                }
            }
        }
        if let Some(t) = tracker {
            std::hint::black_box(t.finish()?);
        }
        matching = stats.finish(&pipeline);
        PhaseTiming::new(t0.elapsed().as_secs_f64(), process_cpu_secs() - c0, range.len(), n_cams)
    };

    let cf = totals.camera_frames.max(1) as f64;
    let fr = totals.frames.max(1) as f64;
    let decoded = (range.len() * n_cams).max(1) as f64;
    // Decoding runs partly on FFmpeg's own threads: its CPU is the decode-only phase's process CPU.
    totals.decode_secs = decode_only.cpu_secs;
    let stage_ms = StageMs {
        decode: 1000.0 * totals.decode_secs / decoded,
        masking: 1000.0 * totals.masking_secs / cf,
        sift: 1000.0 * totals.sift_secs / cf,
        matching: 1000.0 * totals.matching_secs / fr,
        rejection: 1000.0 * totals.rejection_secs / fr,
        clustering: 1000.0 * totals.clustering_secs / fr,
        triangulation: 1000.0 * totals.triangulation_secs / fr,
        tracking: 1000.0 * totals.tracking_secs / fr,
    };
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    Ok(BenchReport {
        project: project.spec.name.clone(),
        cameras: project.spec.cameras.iter().map(|c| c.name.clone()).collect(),
        frames: [range.start, range.end],
        pairs: pipeline.pairs.len(),
        boxes_per_camera_frame: boxes as f64 / decoded,
        tracking: cameras.is_some(),
        sift: true,
        reader: options.reader,
        decoding: options.decoding,
        threads: rayon::current_num_threads(),
        open_secs,
        decode_only,
        staged,
        stage_totals: totals,
        stage_ms,
        full,
        full_over_decode_wall: ratio(full.wall_secs, decode_only.wall_secs),
        full_over_decode_cpu: ratio(full.cpu_secs, decode_only.cpu_secs),
        peak_rss_mib: peak_rss_mib(),
        rss_curve,
        matching,
        warnings,
    })
}

/// Mean and maximum of repeated timings, milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct TimingSummary {
    pub count: usize,
    pub mean_ms: f64,
    pub max_ms: f64,
    pub min_ms: f64,
    pub samples_ms: Vec<f64>,
}

impl TimingSummary {
    fn of(samples_ms: Vec<f64>) -> Self {
        let count = samples_ms.len();
        let mean_ms = samples_ms.iter().sum::<f64>() / count.max(1) as f64;
        let max_ms = samples_ms.iter().copied().fold(0.0, f64::max);
        let min_ms = samples_ms.iter().copied().fold(f64::INFINITY, f64::min);
        Self { count, mean_ms, max_ms, min_ms, samples_ms }
    }
}

/// A small seeded generator (SplitMix64) for reproducible random frame choices.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// Which reader a seek benchmark times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SeekReader {
    /// OpenCV's `VideoCapture` (what the batch pipeline reads with).
    Opencv,
    /// The FFmpeg shim made for random access (what the app scrubs with).
    Ffmpeg,
}

/// Random-access reads of a video: `count` jumps to seeded random frames, each timed from the
/// request to the decoded frame (what the GUI's scrubbing pays on a cache miss). The same seed
/// gives both readers the same frames. `threads` is the FFmpeg reader's decoding threads (0: as
/// many as the machine has, as the app scrubs; OpenCV's reader picks its own).
pub fn seek_benchmark(video: &Path, count: usize, seed: u64, reader: SeekReader, threads: usize) -> Result<SeekBench> {
    let (mut opencv_reader, mut ffmpeg_reader) = match reader {
        SeekReader::Opencv => (Some(VideoFile::open(video)?), None),
        SeekReader::Ffmpeg => (None, Some(crate::video::FfmpegVideo::open(video, threads)?)),
    };
    let n = match (&opencv_reader, &ffmpeg_reader) {
        (Some(v), _) => v.info().frame_count,
        (_, Some(v)) => v.info().frame_count,
        _ => 0,
    };
    let mut rng = SplitMix64(seed);
    let mut wall = Vec::with_capacity(count);
    let mut cpu = Vec::with_capacity(count);
    let mut frames = Vec::with_capacity(count);
    let mut decoded = Vec::new();
    let mut frame = opencv::core::Mat::default();
    for _ in 0..count {
        let index = rng.below(n);
        let (t0, c0) = (Instant::now(), process_cpu_secs());
        if let Some(v) = ffmpeg_reader.as_mut() {
            v.read_into(index, &mut frame)?;
            decoded.push(v.last_read_cost().decoded_frames);
        } else if let Some(v) = opencv_reader.as_mut() {
            v.read_into(index, &mut frame)?;
        }
        std::hint::black_box(&frame);
        wall.push(1000.0 * t0.elapsed().as_secs_f64());
        cpu.push(1000.0 * (process_cpu_secs() - c0));
        frames.push(index);
    }
    let decoded_frames_mean = (!decoded.is_empty()).then(|| decoded.iter().sum::<u64>() as f64 / decoded.len() as f64);
    let threads = (reader == SeekReader::Ffmpeg).then_some(threads);
    Ok(SeekBench {
        reader,
        threads,
        frames,
        wall: TimingSummary::of(wall),
        cpu: TimingSummary::of(cpu),
        decoded_frames_mean,
    })
}

/// Random seeks: the frames asked for and the wall and process-CPU time of each.
#[derive(Debug, Clone, Serialize)]
pub struct SeekBench {
    pub reader: SeekReader,
    /// Decoding threads asked of the FFmpeg reader (0: as many as the machine has).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    pub frames: Vec<usize>,
    pub wall: TimingSummary,
    /// CPU of all threads (FFmpeg decodes on several): a load-independent measure.
    pub cpu: TimingSummary,
    /// Frames decoded per seek (the FFmpeg reader counts them), the asked-for one included.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decoded_frames_mean: Option<f64>,
}

/// Jumps of every camera to one project frame, as the app's frame thread serves them.
#[derive(Debug, Clone, Serialize)]
pub struct CameraSeekBench {
    /// Consecutive frames from the first one every camera has (playing, as the app's read-ahead
    /// reads them), rather than seeded random jumps.
    pub playing: bool,
    /// All cameras read at once (one thread each) rather than one after another.
    pub at_once: bool,
    /// Decoding threads of each video's reader (0: as many as the machine has).
    pub threads: usize,
    /// Read from the cameras' seeking proxies (`aviary proxy`) instead of the originals.
    pub proxies: bool,
    pub cameras: usize,
    /// The project frames jumped to.
    pub frames: Vec<usize>,
    /// From the jump until every camera's frame is decoded.
    pub wall: TimingSummary,
    pub cpu: TimingSummary,
}

/// `count` seeded jumps of every camera of `project` to the same project frame (each camera's
/// frame offset applied), timed until the last camera's frame is decoded — what the app pays
/// before all its views show a new frame on a cache miss; with `playing`, `count` consecutive
/// frames instead (what its read-ahead pays while playing). `at_once` reads the cameras in
/// parallel ([`read_each_at_once`](crate::video::read_each_at_once)), else one after another.
pub fn camera_seek_benchmark(
    project: &Project,
    count: usize,
    seed: u64,
    playing: bool,
    at_once: bool,
    threads: usize,
    proxies: bool,
) -> Result<CameraSeekBench> {
    let mut sources = Vec::new();
    for cam in &project.spec.cameras {
        let source = project.resolve(&cam.source);
        let (opened, proxy) = crate::video::proxy::open_for_viewing(
            &source,
            proxies.then(|| crate::video::proxy::ready_proxy(&project.root, &cam.name, &source)).flatten(),
            threads,
        )?;
        if proxies && proxy.is_none() {
            return Err(Error::Usage(format!("camera {} has no ready proxy (`aviary proxy`)", cam.name)));
        }
        sources.push(opened);
    }
    // Project frames every camera has.
    let offsets: Vec<i64> = project.spec.cameras.iter().map(|c| c.frame_offset).collect();
    let first = offsets.iter().map(|&o| (-o).max(0)).max().unwrap_or(0);
    let end = sources.iter().zip(&offsets).map(|(s, &o)| s.info().frame_count as i64 - o).min().unwrap_or(0);
    if end <= first {
        return Err(Error::Usage("the cameras share no frame (frame counts and offsets)".into()));
    }
    let mut rng = SplitMix64(seed);
    let (mut wall, mut cpu, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..count {
        let frame =
            if playing { first + (k as i64 % (end - first)) } else { first + rng.below((end - first) as usize) as i64 };
        let reads: Vec<(&mut dyn FrameSource, usize)> = sources
            .iter_mut()
            .zip(&offsets)
            .map(|(s, &o)| (s.as_mut() as &mut dyn FrameSource, (frame + o) as usize))
            .collect();
        let (t0, c0) = (Instant::now(), process_cpu_secs());
        let read: Vec<Result<opencv::core::Mat>> = if at_once {
            crate::video::read_each_at_once(reads, |_, frame| frame)
        } else {
            reads.into_iter().map(|(source, index)| source.read(index)).collect()
        };
        wall.push(1000.0 * t0.elapsed().as_secs_f64());
        cpu.push(1000.0 * (process_cpu_secs() - c0));
        for r in read {
            std::hint::black_box(r?);
        }
        frames.push(frame as usize);
    }
    Ok(CameraSeekBench {
        playing,
        at_once,
        threads,
        proxies,
        cameras: sources.len(),
        frames,
        wall: TimingSummary::of(wall),
        cpu: TimingSummary::of(cpu),
    })
}

/// Voronoi rebuild per camera after a simulated landmark drag: each of `count` rebuilds moves one
/// seeded random landmark by up to ±20 px and builds the bounded diagram anew.
#[derive(Debug, Clone, Serialize)]
pub struct VoronoiBench {
    pub camera: String,
    pub landmarks: usize,
    pub rebuild: TimingSummary,
}

pub fn voronoi_benchmark(project: &Project, count: usize, seed: u64) -> Result<Vec<VoronoiBench>> {
    let points = ImagePoints::load(&project.layout().landmarks)?;
    let mut rng = SplitMix64(seed);
    let mut out = Vec::new();
    for cam in &project.spec.cameras {
        let mut landmarks: Vec<Landmark2d> =
            points.placed(&cam.name).into_iter().map(|(name, x_px, y_px)| Landmark2d { name, x_px, y_px }).collect();
        if landmarks.len() < 2 {
            continue;
        }
        let mut samples = Vec::with_capacity(count);
        for _ in 0..count {
            let i = rng.below(landmarks.len());
            let dx = rng.below(41) as f64 - 20.0;
            let dy = rng.below(41) as f64 - 20.0;
            let l = &mut landmarks[i];
            l.x_px = (l.x_px + dx).clamp(0.0, cam.width as f64 - 1.0);
            l.y_px = (l.y_px + dy).clamp(0.0, cam.height as f64 - 1.0);
            let t0 = Instant::now();
            std::hint::black_box(BoundedVoronoi::new(&landmarks, cam.width, cam.height)?);
            samples.push(1000.0 * t0.elapsed().as_secs_f64());
        }
        out.push(VoronoiBench {
            camera: cam.name.clone(),
            landmarks: landmarks.len(),
            rebuild: TimingSummary::of(samples),
        });
    }
    Ok(out)
}
