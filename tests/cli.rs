//! The `aviary` binary end to end: output, files written, and exit codes for bad input.

use crate::common::{calib_ref, enclosure_rig, repo, tempdir};
use aviary::calib::CalibrationSet;
use aviary::geometry::LensModel;
use aviary::project::points::{enclosure_corners, save_world_points, ENCLOSURE_DIMENSIONS_M};
use aviary::project::{CameraSpec, ImagePoint, ImagePoints, Project};
use std::process::Command;

fn aviary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aviary"))
}

fn run(cmd: &mut Command) -> (i32, String, String) {
    let out = cmd.output().expect("run aviary");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn calibrate_intrinsics_from_images_prints_json_and_writes_the_camera() {
    let dir = tempdir();
    let out_file = dir.path().join("left.yml");
    let (code, stdout, stderr) = run(aviary()
        .args(["calibrate", "intrinsics", "--pattern", "9x6", "--square", "0.025", "--json", "--images"])
        .arg(calib_ref().join("images"))
        .arg("--out")
        .arg(&out_file));
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!((v["rms_px"].as_f64().unwrap() - 0.4087).abs() < 0.01);
    let cam = &CalibrationSet::load(&out_file).unwrap().cameras[0];
    assert!((cam.k[(0, 0)] - 536.07).abs() < 0.5);
}

#[test]
fn extrinsics_and_refine_solve_a_project_from_clicked_corners() {
    let dir = tempdir();
    let rig = enclosure_rig(LensModel::Standard);
    let mut p = Project::create(dir.path(), "rig").unwrap();
    p.spec.cameras = rig
        .iter()
        .map(|c| CameraSpec {
            name: c.name.clone(),
            source: format!("{}.mp4", c.name),
            frame_offset: 0,
            fps: 30.0,
            width: 1920,
            height: 1080,
            in_runs: true,
        })
        .collect();
    p.save().unwrap();
    let layout = p.layout();
    let (w, l, h) = ENCLOSURE_DIMENSIONS_M;
    let corners = enclosure_corners(w, l, h);
    save_world_points(&layout.calibration_points, &corners).unwrap();
    let mut clicks = ImagePoints::default();
    for cam in &rig {
        for wp in &corners {
            if let Some(q) = cam.project(&wp.position()).filter(|q| cam.contains(q)) {
                clicks.set(&cam.name, &wp.name, ImagePoint::Placed { x_px: q.x + 0.2, y_px: q.y - 0.1 });
            }
        }
    }
    clicks.save(&layout.calibration_clicks).unwrap();
    // Intrinsics known, poses unknown.
    let unknown_pose: Vec<_> = rig
        .iter()
        .map(|c| {
            let mut c = c.clone();
            c.rvec = nalgebra::Vector3::zeros();
            c.tvec = nalgebra::Vector3::zeros();
            c
        })
        .collect();
    CalibrationSet { cameras: unknown_pose }.save(&layout.calibration).unwrap();
    for cam in &rig {
        let (code, stdout, stderr) =
            run(aviary().args(["calibrate", "extrinsics"]).arg(dir.path()).args(["--camera", &cam.name, "--json"]));
        assert_eq!(code, 0, "{stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert!(v["rms_px"].as_f64().unwrap() < 1.0);
        assert!(v["residuals"].as_array().unwrap().len() >= 4);
    }
    let solved = CalibrationSet::load(&layout.calibration).unwrap();
    for (s, t) in solved.cameras.iter().zip(&rig) {
        assert!((s.centre_in_world() - t.centre_in_world()).norm() < 0.02, "{}", s.name);
    }
    let (code, stdout, stderr) = run(aviary().args(["calibrate", "refine"]).arg(dir.path()));
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("RMS"), "{stdout}");
    // A camera that is not in the project.
    let (code, _, stderr) = run(aviary().args(["calibrate", "extrinsics"]).arg(dir.path()).args(["--camera", "nope"]));
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no camera named 'nope'"), "{stderr}");
}

#[test]
fn bad_input_exits_non_zero_with_a_message_naming_the_file() {
    let dir = tempdir();
    std::fs::write(dir.path().join("project.toml"), "schema_version = 1\n[[cameras]]\nname = 3\n").unwrap();
    let (code, _, stderr) = run(aviary().arg("check").arg(dir.path()));
    assert_eq!(code, 1);
    assert!(stderr.contains("project.toml") && stderr.contains("line 3"), "{stderr}");
    let (code, _, stderr) = run(aviary().args(["calibrate", "intrinsics", "--pattern", "nine", "--images", "."]));
    assert_eq!(code, 2);
    assert!(stderr.contains("--pattern"), "{stderr}");
    let (code, _, _) = run(aviary().args(["no-such-command"]));
    assert_eq!(code, 2);
}

#[test]
fn check_reports_the_bundled_real_project_as_healthy() {
    let (code, stdout, stderr) = run(aviary().arg("check").arg(repo().join("projects/encl4")).arg("--json"));
    assert_eq!(code, 0, "{stdout}{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["cameras"].as_array().unwrap().len(), 5);
    assert!(v["cameras"].as_array().unwrap().iter().all(|c| c["frame_count"] == 100));
}

#[test]
fn new_creates_a_project_from_videos() {
    let dir = tempdir();
    let target = dir.path().join("study");
    let (code, _, stderr) = run(aviary()
        .arg("new")
        .arg(&target)
        .arg("--camera")
        .arg(format!("top={}", repo().join("projects/encl4/video/GoPro1.mp4").display())));
    assert_eq!(code, 0, "{stderr}");
    let p = Project::open(&target).unwrap();
    assert_eq!(p.spec.cameras[0].name, "top");
    assert_eq!((p.spec.cameras[0].width, p.spec.cameras[0].height), (1920, 1080));
}

#[test]
fn convert_between_formats() {
    let dir = tempdir();
    let out = dir.path().join("cal.json");
    let (code, _, stderr) = run(aviary()
        .args(["calibrate", "convert"])
        .arg(crate::common::shared().join("reference/anipose/calibration_7cam.toml"))
        .arg(&out));
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(CalibrationSet::load(&out).unwrap().cameras.len(), 7);
}

#[test]
fn run_cameras_picks_the_cameras_of_one_run_and_names_unknown_ones() {
    let dir = tempdir();
    let project = dir.path().join("scene");
    crate::common::detections_scene(&project, 3, 3, 1.0);
    let (code, _, stderr) = run(aviary().arg("run").arg(&project).args(["--fast", "--cameras", "cam1,cam9"]));
    assert_ne!(code, 0);
    assert!(stderr.contains("cam9") && stderr.contains("cam1, cam2"), "{stderr}");
    let out = dir.path().join("r");
    let (code, stdout, stderr) =
        run(aviary().arg("run").arg(&project).args(["--fast", "--cameras", "cam2,cam4"]).arg("--out").arg(&out));
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("cameras left out of this run: cam1, cam3, cam5"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["cameras"], serde_json::json!(["cam2", "cam4"]));
    // One run only: the project file keeps every camera in runs.
    assert!(aviary::project::Project::open(&project).unwrap().cameras_out_of_runs().is_empty());
}

/// Refining encl4's two calibrated views (the others are not calibrated and are left out, by
/// name): the four floor joints both views see come out within 8 cm of the frame's nominal
/// post positions, and the adjustment does not make the fit worse.
#[test]
fn refine_adjusts_the_calibrated_cameras_of_encl4_and_names_the_others() {
    let dir = tempdir();
    let src = repo().join("projects/encl4");
    for f in ["project.toml", "calibration.json", "calibration_points.csv", "calibration_clicks.csv", "landmarks.csv"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    let (code, stdout, stderr) = run(aviary().args(["calibrate", "refine"]).arg(dir.path()).arg("--json"));
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("left out of the adjustment: GoPro1, GoPro2, GoPro4"), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let (before, after) = (report["rms_before_px"].as_f64().unwrap(), report["rms_after_px"].as_f64().unwrap());
    assert!(after <= before && after < 13.0, "RMS {before} → {after} px");
    let (w, l, _) = aviary::project::points::ENCLOSURE_DIMENSIONS_M;
    let nominal = [
        ("left-bottom2", [0.0, l / 3.0, 0.0]),
        ("left-bottom3", [0.0, 2.0 * l / 3.0, 0.0]),
        ("right-bottom2", [w, l / 3.0, 0.0]),
        ("right-bottom3", [w, 2.0 * l / 3.0, 0.0]),
    ];
    let points = report["estimated_points"].as_object().unwrap();
    assert_eq!(points.len(), 4, "{points:?}");
    for (name, truth) in nominal {
        let p: Vec<f64> = points[name].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let d = ((p[0] - truth[0]).powi(2) + (p[1] - truth[1]).powi(2) + (p[2] - truth[2]).powi(2)).sqrt();
        assert!(d < 0.08, "{name} at {p:?}, {d:.3} m from its nominal place");
    }
    // The refined cameras were written; the uncalibrated ones are still absent.
    let set = aviary::calib::CalibrationSet::load(&dir.path().join("calibration.json")).unwrap();
    assert_eq!(set.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), ["GoPro3", "GoPro5"]);
}

/// `aviary proxy` makes the cameras' seeking proxies, says so, reports them ready, and leaves a
/// ready one alone unless `--force`; a camera that is not in the project is a clear error.
#[test]
fn proxy_makes_reports_and_keeps_seeking_proxies() {
    let dir = crate::common::tempdir();
    let clip = dir.path().join("clip.mp4");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "lavfi", "-i", "testsrc2=size=160x120:rate=30", "-frames:v", "20"])
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p"])
        .arg(&clip)
        .status()
        .expect("ffmpeg runs");
    assert!(status.success());
    let project = dir.path().join("p");
    let (code, _, err) = run(aviary().arg("new").arg(&project).arg("--camera").arg(format!("cam={}", clip.display())));
    assert_eq!(code, 0, "{err}");
    let (code, out, _) = run(aviary().arg("proxy").arg(&project).arg("--status"));
    assert_eq!((code, out.trim()), (0, "cam: none"));
    let (code, out, err) = run(aviary().arg("proxy").arg(&project));
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("cam: made") && out.contains("20 frames"), "{out}");
    let (_, out, _) = run(aviary().arg("proxy").arg(&project).arg("--status"));
    assert!(out.starts_with("cam: ready"), "{out}");
    let (_, out, _) = run(aviary().arg("proxy").arg(&project));
    assert!(out.contains("ready already"), "{out}");
    let (_, out, _) = run(aviary().arg("proxy").arg(&project).arg("--force"));
    assert!(out.contains("cam: made"), "{out}");
    let (code, _, err) = run(aviary().arg("proxy").arg(&project).arg("--camera").arg("nope"));
    assert_ne!(code, 0);
    assert!(err.contains("no camera named 'nope'"), "{err}");
}
