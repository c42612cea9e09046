//! `aviary new` and `aviary check`.

use crate::calib::CalibrationSet;
use crate::project::{load_world_points_for, CameraSpec, ImagePoints, Project};
use crate::video::{check_sources, open_source, VideoFile};
use serde::Serialize;
use std::path::Path;

pub fn new_project(dir: &Path, name: Option<String>, cameras: &[String]) -> anyhow::Result<()> {
    let name = name.unwrap_or_else(|| {
        dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "project".into())
    });
    let mut specs = Vec::new();
    for arg in cameras {
        let (cam_name, path) = match arg.split_once('=') {
            Some((n, p)) if !n.is_empty() && !n.contains('/') => (n.to_string(), p.to_string()),
            _ => {
                let p = Path::new(arg);
                (p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| arg.clone()), arg.clone())
            }
        };
        let source = open_source(Path::new(&path))?;
        let info = source.info();
        let abs = std::fs::canonicalize(&path).unwrap_or_else(|_| Path::new(&path).to_path_buf());
        specs.push(CameraSpec {
            name: cam_name,
            source: abs.to_string_lossy().to_string(),
            frame_offset: 0,
            fps: if info.fps > 0.0 { info.fps } else { 30.0 },
            width: info.width,
            height: info.height,
            in_runs: true,
        });
    }
    let mut project = Project::create(dir, &name)?;
    project.spec.cameras = specs;
    project.save()?;
    println!("created project '{}' with {} camera(s) in {}", name, project.spec.cameras.len(), dir.display());
    Ok(())
}

#[derive(Serialize)]
struct CameraCheck {
    camera: String,
    frame_count: Option<usize>,
    decoded_frames: Option<usize>,
    fps: Option<f64>,
    size: Option<[u32; 2]>,
    problems: Vec<String>,
}

#[derive(Serialize)]
struct CheckReport {
    project: String,
    cameras: Vec<CameraCheck>,
    files: Vec<String>,
    ok: bool,
}

pub fn check(path: &Path, count_frames: bool, json: bool) -> anyhow::Result<()> {
    let project = Project::open(path)?;
    let layout = project.layout();
    let mut files = Vec::new();
    let mut file_problems = Vec::new();
    let mut note = |what: &str, r: crate::Result<()>| match r {
        Ok(()) => files.push(format!("{what}: ok")),
        Err(e) => file_problems.push(format!("{e:#}")),
    };
    let camera_names: Vec<String> = project.spec.cameras.iter().map(|c| c.name.clone()).collect();
    note(
        "landmarks",
        ImagePoints::load_for(&layout.landmarks, &camera_names, &project.spec.landmark_names).map(|_| ()),
    );
    note("calibration clicks", ImagePoints::load_for(&layout.calibration_clicks, &camera_names, &[]).map(|_| ()));
    note("calibration points", load_world_points_for(&project).map(|_| ()));
    if layout.calibration.exists() {
        note("calibration", CalibrationSet::load(&layout.calibration).map(|_| ()));
    }
    let mut cameras = Vec::new();
    for report in check_sources(&project) {
        let mut problems = report.problems.clone();
        let mut decoded = None;
        if count_frames {
            if let Some(info) = &report.info {
                if info.path.is_file() {
                    match VideoFile::open(&info.path).and_then(|mut v| v.count_decodable_frames()) {
                        Ok(n) => {
                            decoded = Some(n);
                            if n != info.frame_count {
                                problems
                                    .push(format!("the container says {} frames but {} decode", info.frame_count, n));
                            }
                        }
                        Err(e) => problems.push(format!("{e:#}")),
                    }
                }
            }
        }
        cameras.push(CameraCheck {
            camera: report.camera.clone(),
            frame_count: report.info.as_ref().map(|i| i.frame_count),
            decoded_frames: decoded,
            fps: report.info.as_ref().map(|i| i.fps),
            size: report.info.as_ref().map(|i| [i.width, i.height]),
            problems,
        });
    }
    files.extend(file_problems.iter().cloned());
    let ok = file_problems.is_empty() && cameras.iter().all(|c| c.problems.is_empty());
    let report = CheckReport { project: project.spec.name.clone(), cameras, files, ok };
    if json {
        super::print_json(&report)?;
    } else {
        println!("project '{}' ({})", report.project, project.root.display());
        for c in &report.cameras {
            let status = if c.problems.is_empty() { "ok".to_string() } else { c.problems.join("; ") };
            println!(
                "  camera {:<12} frames {:>7}  {}",
                c.camera,
                c.frame_count.map(|n| n.to_string()).unwrap_or("-".into()),
                status
            );
        }
        for f in &report.files {
            println!("  {f}");
        }
    }
    if !ok {
        anyhow::bail!("the project has problems (listed above)");
    }
    Ok(())
}
