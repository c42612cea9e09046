//! `aviary calibrate …`: intrinsics from a chessboard, extrinsics from clicked known points,
//! bundle adjustment over all cameras, and conversion between calibration formats.

use crate::calib::bundle::{adjust, Observation};
use crate::calib::extrinsics::{estimate_focal_and_pose, solve_pose, PointCorrespondence, PoseSolution};
use crate::calib::intrinsics::{calibrate, corners_from_images, corners_from_video, Chessboard};
use crate::calib::CalibrationSet;
use crate::project::{load_world_points_for, ImagePoint, ImagePoints, Project};
use crate::Error;
use clap::Subcommand;
use nalgebra::{Point2, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Intrinsics (K, distortion) from chessboard images or frames of a video.
    Intrinsics {
        /// A folder of chessboard images.
        #[arg(long, conflicts_with = "video", required_unless_present = "video")]
        images: Option<PathBuf>,
        /// A video of a chessboard moved in front of the camera.
        #[arg(long)]
        video: Option<PathBuf>,
        /// Frame range of the video to use, `a..b`.
        #[arg(long, value_name = "A..B")]
        frames: Option<String>,
        /// Inner corners, COLSxROWS.
        #[arg(long, default_value = "9x6")]
        pattern: String,
        /// Square size, metres.
        #[arg(long, default_value_t = 0.025)]
        square: f64,
        /// Write the camera to this file (.json, .toml or .yml).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Store the intrinsics for this camera of --project.
        #[arg(long, requires = "project")]
        camera: Option<String>,
        #[arg(long)]
        project: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// A camera's pose from its clicked calibration points (solvePnP + refinement).
    Extrinsics {
        project: PathBuf,
        #[arg(long)]
        camera: String,
        /// Also estimate the focal length from the clicks (pinhole: square pixels, principal
        /// point at the image centre, no distortion; at least 5 points), for cameras filmed
        /// without a chessboard; replaces the camera's intrinsics.
        #[arg(long)]
        estimate_focal: bool,
        #[arg(long)]
        json: bool,
    },
    /// Bundle adjustment of all cameras from calibration points and landmarks seen in several views.
    Refine {
        project: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Convert a calibration between formats (by extension: .json, .toml Anipose, .yml OpenCV).
    Convert { input: PathBuf, output: PathBuf },
}

/// Parses "a..b" (end exclusive).
pub fn parse_range(text: &str) -> crate::Result<std::ops::Range<usize>> {
    let bad = || Error::Usage(format!("frame range '{text}' must look like 0..300"));
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let a: usize = a.trim().parse().map_err(|_| bad())?;
    let b: usize = b.trim().parse().map_err(|_| bad())?;
    if b <= a {
        return Err(bad());
    }
    Ok(a..b)
}

/// The frame reader a run needs (none on the SIFT-free path), the requested frame range clipped to
/// the frames every camera has, and that number of frames.
pub fn open_frames(
    project: &Project,
    pipeline: &crate::pipeline::Pipeline,
    frames: Option<&str>,
) -> crate::Result<(Option<crate::pipeline::FrameReader>, std::ops::Range<usize>, usize)> {
    let reader = if pipeline.needs_images() { Some(crate::pipeline::FrameReader::open(project)?) } else { None };
    let available = match &reader {
        Some(r) => r.frame_count(),
        None => {
            pipeline.detections.iter().filter_map(|d| d.frames.keys().next_back().map(|f| f + 1)).max().unwrap_or(0)
        }
    };
    let range = match frames {
        Some(t) => parse_range(t)?,
        None => 0..available,
    };
    Ok((reader, range.start.min(available)..range.end.min(available), available))
}

pub fn run(command: CalibrateCommand) -> anyhow::Result<()> {
    match command {
        CalibrateCommand::Intrinsics { images, video, frames, pattern, square, out, camera, project, json } => {
            intrinsics(images, video, frames, &pattern, square, out, camera, project, json)
        }
        CalibrateCommand::Extrinsics { project, camera, estimate_focal, json } => {
            extrinsics(&project, &camera, estimate_focal, json)
        }
        CalibrateCommand::Refine { project, json } => refine(&project, json),
        CalibrateCommand::Convert { input, output } => {
            let set = CalibrationSet::load(&input)?;
            set.save(&output)?;
            println!("wrote {} camera(s) to {}", set.cameras.len(), output.display());
            Ok(())
        }
    }
}

fn load_calibration(project: &Project) -> crate::Result<CalibrationSet> {
    let path = project.layout().calibration;
    if path.exists() {
        CalibrationSet::load(&path)
    } else {
        Ok(CalibrationSet::default())
    }
}

#[allow(clippy::too_many_arguments)]
fn intrinsics(
    images: Option<PathBuf>,
    video: Option<PathBuf>,
    frames: Option<String>,
    pattern: &str,
    square: f64,
    out: Option<PathBuf>,
    camera: Option<String>,
    project: Option<PathBuf>,
    json: bool,
) -> anyhow::Result<()> {
    let board = Chessboard::parse(pattern, square)?;
    let project = project.map(|p| Project::open(&p)).transpose()?;
    let config = project.as_ref().map(|p| p.spec.params.calibration.clone()).unwrap_or_default();
    let detected = match (&images, &video) {
        (Some(dir), _) => corners_from_images(dir, &board, &config)?,
        (None, Some(path)) => {
            let range = frames.as_deref().map(parse_range).transpose()?;
            let bar = indicatif::ProgressBar::new(0);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len}").expect("valid template"),
            );
            bar.set_message("looking for the chessboard");
            let result = corners_from_video(path, range, &board, &config, &|i, n| {
                bar.set_length(n as u64);
                bar.set_position(i as u64 + 1);
            })?;
            bar.finish_and_clear();
            result
        }
        (None, None) => return Err(Error::Usage("give --images DIR or --video FILE".into()).into()),
    };
    let result = calibrate(&detected.views, detected.image_size, detected.missing)?;
    let name = camera.clone().unwrap_or_else(|| "camera".into());
    if let Some(out) = &out {
        CalibrationSet { cameras: vec![result.camera(&name)] }.save(out)?;
    }
    if let (Some(project), Some(camera)) = (&project, &camera) {
        project.camera(camera)?;
        let mut set = load_calibration(project)?;
        let mut cam = result.camera(camera);
        if let Some(old) = set.camera(camera) {
            cam.rvec = old.rvec;
            cam.tvec = old.tvec;
        }
        set.upsert(cam);
        set.save(&project.layout().calibration)?;
    }
    if json {
        return super::print_json(&result);
    }
    println!(
        "views used {} / {}  (no board: {})",
        result.views_used.len(),
        result.views_used.len() + result.views_rejected.len(),
        result.views_rejected.join(", ")
    );
    println!("RMS reprojection error {:.4} px", result.rms_px);
    println!("fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3}", result.k[0][0], result.k[1][1], result.k[0][2], result.k[1][2]);
    println!("dist (k1 k2 p1 p2 k3) {:?}", result.dist);
    for (v, e) in result.views_used.iter().zip(&result.per_view_rms_px) {
        println!("  {v:<16} {e:.3} px");
    }
    Ok(())
}

/// Known points clicked in one camera.
pub fn correspondences(project: &Project, camera: &str) -> crate::Result<Vec<PointCorrespondence>> {
    let world = load_world_points_for(project)?;
    let clicks = ImagePoints::load(&project.layout().calibration_clicks)?;
    let mut out = Vec::new();
    for wp in &world {
        if let Some(ImagePoint::Placed { x_px, y_px }) = clicks.get(camera, &wp.name) {
            out.push(PointCorrespondence {
                name: wp.name.clone(),
                point_in_world: wp.position(),
                pixel: Point2::new(x_px, y_px),
            });
        }
    }
    Ok(out)
}

fn extrinsics(path: &Path, camera: &str, estimate_focal: bool, json: bool) -> anyhow::Result<()> {
    let project = Project::open(path)?;
    let spec = project.camera(camera)?.clone();
    let mut set = load_calibration(&project)?;
    if estimate_focal {
        let points = correspondences(&project, camera)?;
        let (solved, estimate) = estimate_focal_and_pose(camera, spec.width, spec.height, &points)?;
        set.upsert(solved);
        set.save(&project.layout().calibration)?;
        if json {
            return super::print_json(&estimate);
        }
        println!(
            "camera {camera}: focal {:.1} ± {:.1} px (horizontal field of view {:.1} deg), principal point at the image centre, no distortion",
            estimate.focal_px, estimate.focal_std_px, estimate.hfov_deg
        );
        print_pose(&project, camera, &estimate.pose);
        return Ok(());
    }
    let Some(cam) = set.camera(camera).cloned() else {
        return Err(Error::Calibration(format!(
            "camera '{camera}' has no intrinsics yet in {}; run `aviary calibrate intrinsics --project … --camera {camera}` first",
            project.layout().calibration.display()
        ))
        .into());
    };
    if cam.width != spec.width || cam.height != spec.height {
        return Err(Error::Calibration(format!(
            "the intrinsics of '{camera}' are for {}×{} images but the camera records {}×{}",
            cam.width, cam.height, spec.width, spec.height
        ))
        .into());
    }
    let points = correspondences(&project, camera)?;
    let solution = solve_pose(&cam, &points)?;
    let mut solved = cam.clone();
    solved.rvec = Vector3::from(solution.rvec);
    solved.tvec = Vector3::from(solution.tvec);
    set.upsert(solved);
    set.save(&project.layout().calibration)?;
    if json {
        return super::print_json(&solution);
    }
    print_pose(&project, camera, &solution);
    Ok(())
}

fn print_pose(project: &Project, camera: &str, solution: &PoseSolution) {
    let flag = project.spec.params.calibration.pnp_flag_residual_px;
    println!("camera {camera}: RMS {:.3} px over {} points", solution.rms_px, solution.residuals.len());
    for r in &solution.residuals {
        let mark = if r.error_px > flag { "  <-- check this click" } else { "" };
        println!(
            "  {:<24} {:>8.3} px  (dx {:+.2}, dy {:+.2}){mark}",
            r.name, r.error_px, r.residual_px[0], r.residual_px[1]
        );
    }
}

fn refine(path: &Path, json: bool) -> anyhow::Result<()> {
    let project = Project::open(path)?;
    let mut set = load_calibration(&project)?;
    let mut cameras = Vec::new();
    let mut left_out = Vec::new();
    for spec in &project.spec.cameras {
        match set.camera(&spec.name) {
            Some(c) => cameras.push(c.clone()),
            None => left_out.push(spec.name.as_str()),
        }
    }
    if cameras.is_empty() {
        return Err(Error::Calibration(format!(
            "no camera of the project is calibrated yet ({}); solve their extrinsics first",
            project.layout().calibration.display()
        ))
        .into());
    }
    if !left_out.is_empty() {
        eprintln!("not calibrated, left out of the adjustment: {}", left_out.join(", "));
    }
    let known: BTreeMap<String, nalgebra::Point3<f64>> =
        load_world_points_for(&project)?.into_iter().map(|p| (p.name.clone(), p.position())).collect();
    let clicks = ImagePoints::load(&project.layout().calibration_clicks)?;
    let landmarks = ImagePoints::load(&project.layout().landmarks)?;
    let mut observations = Vec::new();
    for (i, cam) in cameras.iter().enumerate() {
        for source in [&clicks, &landmarks] {
            for (name, x, y) in source.placed(&cam.name) {
                observations.push(Observation { camera_index: i, name, pixel: Point2::new(x, y) });
            }
        }
    }
    let report = adjust(&mut cameras, &known, &observations, &project.spec.params.calibration)?;
    for c in cameras {
        set.upsert(c);
    }
    set.save(&project.layout().calibration)?;
    if json {
        return super::print_json(&report);
    }
    println!(
        "RMS {:.3} px → {:.3} px ({} observations, {} evaluations)",
        report.rms_before_px,
        report.rms_after_px,
        report.residuals.len(),
        report.evaluations
    );
    for (cam, rms) in &report.per_camera_rms_after_px {
        println!("  camera {cam:<12} {rms:.3} px");
    }
    for r in &report.residuals {
        println!("  {:<12} {:<24} {:>8.3} → {:>8.3} px", r.camera, r.name, r.error_before_px, r.error_after_px);
    }
    if !report.unused.is_empty() {
        println!("  not used (seen in one view only): {}", report.unused.join(", "));
    }
    Ok(())
}
