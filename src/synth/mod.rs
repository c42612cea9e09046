//! The built-in synthetic aviary: a seeded, fully known scene rendered through the cameras'
//! exact calibration, written as a ready-to-open project with ground truth for every stage of the
//! engine (calibration, landmarks, 2D boxes, simulated detections, 3D trajectories, identities).
//!
//! Real footage has no ground truth (the paper estimated its 97 % matching accuracy by hand);
//! this does. The renderer is a ray caster in pure Rust: the static scene (frame, mesh, floor,
//! furniture, outdoors) is ray-cast once per camera into colour + depth, then each frame's birds
//! are ray-cast inside their projected boxes against that depth buffer (a z-buffer), so the
//! per-frame cost is the birds'. OpenCV only encodes the videos.
//!
//! Files written (see README "Synthetic aviary" for the column meanings):
//! ```text
//! OUT/project.toml            cameras, landmark names (written last: a complete project or none)
//! OUT/video/<cam>.mp4         H.264 (or MPEG-4) video; frames/<cam>/%06d.png if no codec works
//! OUT/calibration.json        the exact cameras (fisheye model)
//! OUT/landmarks.csv           landmark pixels per camera (skipped where hidden or outside)
//! OUT/landmarks_3d.csv        name,x_m,y_m,z_m
//! OUT/calibration_points.csv  frame corners and posts, name,x_m,y_m,z_m
//! OUT/calibration_clicks.csv  their exact pixels per camera
//! OUT/gt_3d.csv               frame,bird_id,x,y,z,state
//! OUT/gt_2d_<cam>.csv         frame,bird_id,xmin,ymin,xmax,ymax,visible_fraction
//! OUT/detections/<cam>.csv    frame,xmin,ymin,xmax,ymax,confidence (simulated detector)
//! OUT/detections/<cam>_truth.csv  frame,det_index,bird_id (empty: false positive)
//! OUT/detections/<cam>_bands.csv  frame,det_index,colour (the simulated band reader)
//! OUT/birds.csv               bird_id,band_left,band_right
//! OUT/synth.toml              the SynthConfig used
//! ```

pub mod birds;
pub mod config;
pub mod detector;
pub mod raycast;
pub mod render;
pub mod rng;
pub mod scene;
pub mod texture;

pub use config::SynthConfig;

use crate::bench::{process_cpu_secs, thread_cpu_secs};
use crate::calib::CalibrationSet;
use crate::io::{write_atomic, write_csv};
use crate::project::points::save_world_points;
use crate::project::{CameraSpec, ImagePoint, ImagePoints, Project, PROJECT_FILE};
use crate::{Error, Result};
use birds::{Bird, BirdPose, BAND_COLOURS};
use detector::TruthBox;
use nalgebra::Point3;
use opencv::core::{Mat, MatTraitManual, Scalar, Size, Vector, CV_8UC3};
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};
use raycast::Ray;
use rayon::prelude::*;
use render::{BirdShape, BirdView, CameraRays, Frame, StaticView};
use scene::{Material, NamedPoint, Scene};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A generated scene in memory: the static world, the cameras and the birds' timelines.
pub struct Synth {
    pub config: SynthConfig,
    pub scene: Scene,
    pub birds: Vec<Bird>,
    pub rays: Vec<CameraRays>,
}

impl Synth {
    /// Builds the scene and simulates the birds (no rendering yet).
    pub fn new(config: &SynthConfig) -> Result<Self> {
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(Error::Usage(format!("synth: fps must be positive, got {}", config.fps)));
        }
        if !(config.duration_secs.is_finite() && config.duration_secs > 0.0) {
            return Err(Error::Usage(format!("synth: --seconds must be positive, got {}", config.duration_secs)));
        }
        let d = &config.detector;
        for (name, p) in [
            ("detector.band_read_probability", d.band_read_probability),
            ("detector.band_misread_probability", d.band_misread_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::Usage(format!("synth: {name} must be between 0 and 1, got {p}")));
            }
        }
        if config.birds > u16::MAX as usize - 1 {
            return Err(Error::Usage(format!("synth: at most {} birds", u16::MAX - 1)));
        }
        let scene = Scene::build(config)?;
        let birds = birds::simulate(config, &scene);
        let rays = scene.cameras.iter().map(CameraRays::new).collect();
        Ok(Self { config: config.clone(), scene, birds, rays })
    }

    pub fn frame_count(&self) -> usize {
        self.config.frame_count()
    }

    /// Time of a frame, seconds.
    pub fn time(&self, frame: usize) -> f64 {
        frame as f64 / self.config.fps
    }

    /// Every bird's pose at a frame.
    pub fn poses(&self, frame: usize) -> Vec<BirdPose> {
        let t = self.time(frame);
        self.birds.iter().map(|b| b.pose(t, &self.config)).collect()
    }

    /// Every bird's ellipsoids at a frame.
    pub fn bird_shapes(&self, frame: usize) -> Vec<BirdShape> {
        self.poses(frame)
            .iter()
            .zip(&self.birds)
            .enumerate()
            .map(|(i, (pose, bird))| BirdShape {
                index: i,
                parts: birds::bird_parts(pose, &bird.identity, self.config.bird.body_length_m),
                brightness: bird.identity.brightness,
            })
            .collect()
    }

    /// The static scene seen by camera `cam` (with colour when `colour`).
    pub fn render_static(&self, cam: usize, colour: bool) -> StaticView {
        let samples = if colour { self.config.render.static_samples } else { 1 };
        render::render_static(&self.scene, &self.rays[cam], samples, colour)
    }

    /// Renders one frame of one camera over its static view.
    pub fn render_frame(&self, cam: usize, static_view: &StaticView, frame: usize) -> Frame {
        let noise_seed = rng::hash_words(&[self.config.seed, 0x0015E, cam as u64, frame as u64]);
        render::render_frame(
            &self.rays[cam],
            static_view,
            &self.bird_shapes(frame),
            self.config.render.bird_samples,
            Some((self.config.render.noise_std, noise_seed)),
        )
    }

    /// Each bird's view of a frame without rendering (sparse depth test).
    pub fn views_without_render(&self, cam: usize, static_view: &StaticView, frame: usize) -> Vec<BirdView> {
        render::views_without_render(
            &self.rays[cam],
            static_view,
            &self.bird_shapes(frame),
            self.config.render.no_video_grid,
        )
    }

    /// The pixel of a named static point in a camera, when it is inside the image, the first
    /// surface the camera's ray meets is a frame bar that contains the point, and the rays half a
    /// pixel around it also meet a bar (a joint half hidden behind a twig is not clickable).
    pub fn visible_point(&self, cam: usize, point: &Point3<f64>) -> Option<nalgebra::Point2<f64>> {
        let camera = &self.scene.cameras[cam];
        let pixel = render::project_inside(camera, point)?;
        let origin = camera.centre_in_world();
        let offset = point - origin;
        let ray = Ray { origin, dir: offset.normalize() };
        let (i, _) = self.scene.intersect(&ray, offset.norm() + 0.1)?;
        let prim = &self.scene.primitives[i];
        if !(prim.material == Material::Bar && prim.shape.contains(point, 1e-9)) {
            return None;
        }
        for (dx, dy) in
            [(-0.5, -0.5), (0.0, -0.5), (0.5, -0.5), (-0.5, 0.0), (0.5, 0.0), (-0.5, 0.5), (0.0, 0.5), (0.5, 0.5)]
        {
            let around = self.rays[cam].ray(pixel.x + dx, pixel.y + dy)?;
            let (_, seen) = self.scene.depth(&around);
            if !seen.is_some_and(|k| self.scene.primitives[k].material == Material::Bar) {
                return None;
            }
        }
        Some(pixel)
    }

    /// Named points as image points of every camera (`Skipped` where not visible).
    pub fn image_points(&self, points: &[NamedPoint]) -> ImagePoints {
        let mut out = ImagePoints::default();
        for (c, cam) in self.scene.cameras.iter().enumerate() {
            for p in points {
                let point = match self.visible_point(c, &p.position) {
                    Some(q) => ImagePoint::Placed { x_px: q.x, y_px: q.y },
                    None => ImagePoint::Skipped,
                };
                out.set(&cam.name, &p.name, point);
            }
        }
        out
    }
}

/// Progress of a generation, for a progress bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub stage: String,
    pub done: usize,
    pub total: usize,
}

/// How the frames were stored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum VideoOutput {
    /// MP4 through OpenCV with this FourCC.
    Mp4 { fourcc: String },
    /// PNG frame folders (asked for, or no working codec).
    Frames,
    /// `--no-video`.
    None,
}

/// What a generation wrote, with timings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthSummary {
    pub root: PathBuf,
    pub cameras: Vec<String>,
    pub frames: usize,
    pub birds: usize,
    pub video: VideoOutput,
    /// Mean wall time of the static scene per camera, seconds (all cores).
    pub static_secs_per_camera: f64,
    /// Mean CPU time to render one frame of one camera over its static view, seconds (the
    /// rendering thread's own CPU time: what one core spends, whatever else runs).
    pub frame_render_secs: f64,
    /// CPU time of the static scene per camera, seconds (all threads of the process; includes
    /// any other work running meanwhile, which is none while it renders).
    pub static_cpu_secs_per_camera: f64,
    pub detections: usize,
    pub false_positives: usize,
    pub gt_boxes: usize,
    pub total_secs: f64,
}

#[derive(Serialize)]
struct Gt3dRow {
    frame: usize,
    bird_id: usize,
    x: f64,
    y: f64,
    z: f64,
    state: &'static str,
}

#[derive(Serialize)]
struct Gt2dRow {
    frame: usize,
    bird_id: usize,
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
    visible_fraction: f64,
}

#[derive(Serialize)]
struct DetectionTruthRow {
    frame: usize,
    det_index: usize,
    bird_id: Option<usize>,
}

#[derive(Serialize)]
struct BirdRow {
    bird_id: usize,
    band_left: &'static str,
    band_right: &'static str,
}

/// The simulated band reader on one detection: each band colour of each bird inside it (once per
/// colour) with `band_read_probability`, and a colour none of them wears with
/// `band_misread_probability`; only `readable` colours (indices into [`BAND_COLOURS`]).
fn read_bands(
    bird_ids: &[usize],
    birds: &[Bird],
    readable: &[usize],
    cfg: &config::DetectorSimConfig,
    rng: &mut rng::Rng,
) -> Vec<String> {
    let mut worn: Vec<usize> = Vec::new();
    for id in bird_ids {
        if let Some(b) = birds.iter().find(|b| b.identity.id == *id) {
            for &c in &b.identity.bands {
                if readable.contains(&c) && !worn.contains(&c) {
                    worn.push(c);
                }
            }
        }
    }
    let mut seen: Vec<usize> = worn.iter().copied().filter(|_| rng.chance(cfg.band_read_probability)).collect();
    let others: Vec<usize> = readable.iter().copied().filter(|c| !worn.contains(c)).collect();
    if !others.is_empty() && rng.chance(cfg.band_misread_probability) {
        seen.push(others[rng.below(others.len())]);
    }
    seen.into_iter().map(|c| BAND_COLOURS[c].0.to_string()).collect()
}

fn round(v: f64, decimals: i32) -> f64 {
    let s = 10f64.powi(decimals);
    (v * s).round() / s
}

/// Generates a complete project in `out_dir` (created if needed; refused if it already holds a
/// project). `progress` is called as work advances.
pub fn generate(out_dir: &Path, config: &SynthConfig, progress: &(dyn Fn(&Progress) + Sync)) -> Result<SynthSummary> {
    let started = Instant::now();
    if out_dir.join(PROJECT_FILE).exists() {
        return Err(Error::Usage(format!(
            "a project already exists at {}; choose another folder or delete it",
            out_dir.join(PROJECT_FILE).display()
        )));
    }
    std::fs::create_dir_all(out_dir).map_err(|source| Error::Write { path: out_dir.to_path_buf(), source })?;
    let synth = Synth::new(config)?;
    let n_frames = synth.frame_count();
    let cameras: Vec<String> = synth.scene.cameras.iter().map(|c| c.name.clone()).collect();
    let scale = config.width_px as f64 / 1920.0;

    let video = if config.render_video && config.render.png_frames {
        VideoOutput::Frames
    } else if config.render_video {
        match probe_codec(out_dir, config)? {
            Some(fourcc) => VideoOutput::Mp4 { fourcc },
            None => VideoOutput::Frames,
        }
    } else {
        VideoOutput::None
    };

    let mut static_secs = 0.0;
    let mut static_cpu = 0.0;
    let mut frame_secs_sum = 0.0;
    let mut frame_secs_n = 0usize;
    let mut sources = Vec::new();
    let mut all_views: Vec<Vec<Vec<BirdView>>> = Vec::new();
    for (c, name) in cameras.iter().enumerate() {
        let stage = format!("camera {name}");
        progress(&Progress { stage: stage.clone(), done: 0, total: n_frames });
        let t0 = Instant::now();
        let cpu0 = process_cpu_secs();
        let static_view = synth.render_static(c, config.render_video);
        static_secs += t0.elapsed().as_secs_f64();
        static_cpu += process_cpu_secs() - cpu0;
        let mut views = Vec::with_capacity(n_frames);
        if config.render_video {
            let mut sink = match &video {
                VideoOutput::Mp4 { fourcc } => Sink::open_video(out_dir, name, config, fourcc_of(fourcc))?,
                _ => Sink::open_frames(out_dir, name)?,
            };
            let chunk = (rayon::current_num_threads() * 2).max(2);
            for start in (0..n_frames).step_by(chunk) {
                let end = (start + chunk).min(n_frames);
                let rendered: Vec<(Frame, f64)> = (start..end)
                    .into_par_iter()
                    .map(|f| {
                        let t = thread_cpu_secs();
                        let frame = synth.render_frame(c, &static_view, f);
                        (frame, thread_cpu_secs() - t)
                    })
                    .collect();
                for (i, (frame, secs)) in rendered.into_iter().enumerate() {
                    frame_secs_sum += secs;
                    frame_secs_n += 1;
                    sink.write(start + i, &frame.bgr, config)?;
                    views.push(frame.views);
                }
                progress(&Progress { stage: stage.clone(), done: end, total: n_frames });
            }
            sources.push(sink.finish()?);
        } else {
            let chunk = 256;
            for start in (0..n_frames).step_by(chunk) {
                let end = (start + chunk).min(n_frames);
                let part: Vec<Vec<BirdView>> =
                    (start..end).into_par_iter().map(|f| synth.views_without_render(c, &static_view, f)).collect();
                views.extend(part);
                progress(&Progress { stage: stage.clone(), done: end, total: n_frames });
            }
            sources.push(format!("video/{name}.mp4"));
        }
        all_views.push(views);
    }

    // Ground truth and simulated detections.
    let mut gt3d = Vec::with_capacity(n_frames * synth.birds.len());
    for f in 0..n_frames {
        for (b, pose) in synth.poses(f).iter().enumerate() {
            gt3d.push(Gt3dRow {
                frame: f,
                bird_id: synth.birds[b].identity.id,
                x: round(pose.position.x, 5),
                y: round(pose.position.y, 5),
                z: round(pose.position.z, 5),
                state: pose.activity.name(),
            });
        }
    }
    write_csv(&out_dir.join("gt_3d.csv"), &gt3d)?;
    drop(gt3d);

    let project_layout = crate::project::ProjectLayout::new(out_dir, &Default::default());
    let (mut n_det, mut n_fp, mut n_gt) = (0, 0, 0);
    let unreadable = crate::track::bands::colour_list(&config.detector.band_unreadable_colours);
    let readable: Vec<usize> =
        (0..BAND_COLOURS.len()).filter(|&i| !unreadable.iter().any(|u| u == BAND_COLOURS[i].0)).collect();
    for (c, name) in cameras.iter().enumerate() {
        let mut gt2d = Vec::new();
        let mut dets = crate::detect::DetectionTable::default();
        let mut truth = Vec::new();
        let mut band_readings = crate::track::bands::BandReadings::default();
        for (f, views) in all_views[c].iter().enumerate() {
            let boxes: Vec<TruthBox> = views
                .iter()
                .filter_map(|v| {
                    v.box_px.map(|b| TruthBox {
                        bird_id: synth.birds[v.index].identity.id,
                        box_px: b,
                        visible_fraction: v.visible_fraction,
                    })
                })
                .collect();
            for t in &boxes {
                gt2d.push(Gt2dRow {
                    frame: f,
                    bird_id: t.bird_id,
                    xmin: round(t.box_px[0], 3),
                    ymin: round(t.box_px[1], 3),
                    xmax: round(t.box_px[2], 3),
                    ymax: round(t.box_px[3], 3),
                    visible_fraction: round(t.visible_fraction, 4),
                });
            }
            let mut rng = rng::Rng::stream(config.seed, &[0xDE7EC7, c as u64, f as u64]);
            let detections =
                detector::detect(&boxes, &config.detector, (config.width_px, config.height_px), scale, &mut rng);
            for (k, d) in detections.iter().enumerate() {
                dets.frames.entry(f).or_default().push(crate::detect::Detection {
                    xmin: round(d.box_px[0], 2),
                    ymin: round(d.box_px[1], 2),
                    xmax: round(d.box_px[2], 2),
                    ymax: round(d.box_px[3], 2),
                    confidence: round(d.confidence, 3),
                });
                if d.bird_ids.is_empty() {
                    n_fp += 1;
                    truth.push(DetectionTruthRow { frame: f, det_index: k, bird_id: None });
                }
                for id in &d.bird_ids {
                    truth.push(DetectionTruthRow { frame: f, det_index: k, bird_id: Some(*id) });
                }
            }
            // The band reader, on a stream of its own (the detections do not depend on it).
            let mut band_rng = rng::Rng::stream(config.seed, &[0xBA4D5, c as u64, f as u64]);
            for (k, d) in detections.iter().enumerate() {
                let seen = read_bands(&d.bird_ids, &synth.birds, &readable, &config.detector, &mut band_rng);
                if !seen.is_empty() {
                    band_readings.boxes.insert((f, k), seen);
                }
            }
        }
        n_det += dets.frames.values().map(|v| v.len()).sum::<usize>();
        n_gt += gt2d.len();
        write_csv(&out_dir.join(format!("gt_2d_{name}.csv")), &gt2d)?;
        dets.save(&project_layout.detections(name))?;
        write_csv(&project_layout.detections_dir.join(format!("{name}_truth.csv")), &truth)?;
        band_readings.save(&project_layout.detections_dir.join(format!("{name}_bands.csv")))?;
    }

    // Calibration, landmarks, calibration points.
    CalibrationSet { cameras: synth.scene.cameras.clone() }.save(&project_layout.calibration)?;
    synth.image_points(&synth.scene.landmarks).save(&project_layout.landmarks)?;
    save_world_points(&out_dir.join("landmarks_3d.csv"), &scene::to_world_points(&synth.scene.landmarks))?;
    save_world_points(&project_layout.calibration_points, &scene::to_world_points(&synth.scene.calibration_points))?;
    synth.image_points(&synth.scene.calibration_points).save(&project_layout.calibration_clicks)?;
    let bird_rows: Vec<BirdRow> = synth
        .birds
        .iter()
        .map(|b| BirdRow {
            bird_id: b.identity.id,
            band_left: BAND_COLOURS[b.identity.bands[0]].0,
            band_right: BAND_COLOURS[b.identity.bands[1]].0,
        })
        .collect();
    write_csv(&out_dir.join("birds.csv"), &bird_rows)?;
    let config_text = toml::to_string_pretty(config)
        .map_err(|e| Error::Write { path: out_dir.join("synth.toml"), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(&out_dir.join("synth.toml"), config_text.as_bytes())?;

    // The project description last: a folder with project.toml is complete.
    let name = out_dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "synthetic".into());
    let mut spec_cameras = Vec::new();
    for (cam, source) in synth.scene.cameras.iter().zip(&sources) {
        spec_cameras.push(CameraSpec {
            name: cam.name.clone(),
            source: source.clone(),
            frame_offset: 0,
            fps: config.fps,
            width: cam.width,
            height: cam.height,
            in_runs: true,
        });
    }
    let mut project = Project::create(out_dir, &name)?;
    project.spec.cameras = spec_cameras;
    project.spec.landmark_names = synth.scene.landmarks.iter().map(|l| l.name.clone()).collect();
    project.save()?;

    Ok(SynthSummary {
        root: out_dir.to_path_buf(),
        cameras,
        frames: n_frames,
        birds: synth.birds.len(),
        video,
        static_secs_per_camera: static_secs / synth.scene.cameras.len() as f64,
        static_cpu_secs_per_camera: static_cpu / synth.scene.cameras.len() as f64,
        frame_render_secs: if frame_secs_n > 0 { frame_secs_sum / frame_secs_n as f64 } else { 0.0 },
        detections: n_det,
        false_positives: n_fp,
        gt_boxes: n_gt,
        total_secs: started.elapsed().as_secs_f64(),
    })
}

fn fourcc_of(code: &str) -> i32 {
    let c: Vec<char> = code.chars().collect();
    videoio::VideoWriter::fourcc(c[0], c[1], c[2], c[3]).unwrap_or(0)
}

/// The FourCCs tried, best first: H.264, then MPEG-4 part 2.
const FOURCCS: [&str; 2] = ["avc1", "mp4v"];

/// Finds a codec that writes an MP4 OpenCV can read back at this size, or `None`.
fn probe_codec(out_dir: &Path, config: &SynthConfig) -> Result<Option<String>> {
    let probe = out_dir.join(".codec-probe.mp4");
    let size = Size::new(config.width_px as i32, config.height_px as i32);
    let mut found = None;
    for code in FOURCCS {
        let _ = std::fs::remove_file(&probe);
        let ok = (|| -> Result<bool> {
            let mut writer = match videoio::VideoWriter::new_with_backend(
                &probe,
                videoio::CAP_FFMPEG,
                fourcc_of(code),
                config.fps,
                size,
                true,
            ) {
                Ok(w) => w,
                Err(_) => return Ok(false),
            };
            if !writer.is_opened()? {
                return Ok(false);
            }
            let frame = Mat::new_rows_cols_with_default(size.height, size.width, CV_8UC3, Scalar::all(90.0))?;
            for _ in 0..3 {
                writer.write(&frame)?;
            }
            writer.release()?;
            let mut video = match crate::video::VideoFile::open(&probe) {
                Ok(v) => v,
                Err(_) => return Ok(false),
            };
            Ok(crate::video::FrameSource::read(&mut video, 0).is_ok())
        })()
        .unwrap_or(false);
        let _ = std::fs::remove_file(&probe);
        if ok {
            found = Some(code.to_string());
            break;
        }
    }
    Ok(found)
}

/// Where rendered frames go: an MP4 written under a temporary name, or a PNG folder.
enum Sink {
    Video { writer: videoio::VideoWriter, partial: PathBuf, path: PathBuf, source: String },
    Frames { partial: PathBuf, dir: PathBuf, source: String },
}

impl Sink {
    fn open_video(out_dir: &Path, name: &str, config: &SynthConfig, fourcc: i32) -> Result<Self> {
        let dir = out_dir.join("video");
        std::fs::create_dir_all(&dir).map_err(|source| Error::Write { path: dir.clone(), source })?;
        let partial = dir.join(format!(".{name}.partial.mp4"));
        let size = Size::new(config.width_px as i32, config.height_px as i32);
        let writer =
            videoio::VideoWriter::new_with_backend(&partial, videoio::CAP_FFMPEG, fourcc, config.fps, size, true)?;
        if !writer.is_opened()? {
            return Err(Error::video(&partial, "OpenCV cannot open the video writer"));
        }
        Ok(Sink::Video { writer, partial, path: dir.join(format!("{name}.mp4")), source: format!("video/{name}.mp4") })
    }

    fn open_frames(out_dir: &Path, name: &str) -> Result<Self> {
        let frames = out_dir.join("frames");
        let partial = frames.join(format!(".{name}.partial"));
        let _ = std::fs::remove_dir_all(&partial);
        std::fs::create_dir_all(&partial).map_err(|source| Error::Write { path: partial.clone(), source })?;
        Ok(Sink::Frames { partial, dir: frames.join(name), source: format!("frames/{name}/%06d.png") })
    }

    fn write(&mut self, index: usize, bgr: &[u8], config: &SynthConfig) -> Result<()> {
        let mut mat = Mat::new_rows_cols_with_default(
            config.height_px as i32,
            config.width_px as i32,
            CV_8UC3,
            Scalar::all(0.0),
        )?;
        mat.data_bytes_mut()?.copy_from_slice(bgr);
        match self {
            Sink::Video { writer, .. } => writer.write(&mat)?,
            Sink::Frames { partial, .. } => {
                let file = partial.join(format!("{index:06}.png"));
                if !imgcodecs::imwrite(&file, &mat, &Vector::new())? {
                    return Err(Error::video(&file, "OpenCV could not write the PNG frame"));
                }
            }
        }
        Ok(())
    }

    /// Closes the sink, moves it to its final name and returns the camera's `source`.
    fn finish(self) -> Result<String> {
        match self {
            Sink::Video { mut writer, partial, path, source } => {
                writer.release()?;
                std::fs::rename(&partial, &path).map_err(|source| Error::Write { path: path.clone(), source })?;
                Ok(source)
            }
            Sink::Frames { partial, dir, source } => {
                let _ = std::fs::remove_dir_all(&dir);
                std::fs::rename(&partial, &dir).map_err(|source| Error::Write { path: dir.clone(), source })?;
                Ok(source)
            }
        }
    }
}

/// Whether a pixel of a rendered static view shows a frame bar (for checks and tests).
pub fn is_bar(synth: &Synth, view: &StaticView, x: usize, y: usize) -> bool {
    let p = view.primitive[y * view.width + x];
    p != u32::MAX && synth.scene.primitives[p as usize].material == Material::Bar
}

/// The image of a frame as an OpenCV BGR matrix (to save or analyse).
pub fn to_mat(bgr: &[u8], width: u32, height: u32) -> Result<Mat> {
    let mut mat = Mat::new_rows_cols_with_default(height as i32, width as i32, CV_8UC3, Scalar::all(0.0))?;
    mat.data_bytes_mut()?.copy_from_slice(bgr);
    Ok(mat)
}
