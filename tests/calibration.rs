//! Calibration against OpenCV's reference numbers (../shared/reference/calib) and synthetic truth.

use crate::common::{calib_ref, enclosure_rig, tempdir, Rng};
use aviary::calib::bundle::{adjust, Observation};
use aviary::calib::extrinsics::{estimate_focal_and_pose, solve_pose, PointCorrespondence};
use aviary::calib::intrinsics::{calibrate, corners_from_images, read_corner_csv, Chessboard};
use aviary::config::CalibrationConfig;
use aviary::geometry::LensModel;
use aviary::project::points::enclosure_corners;
use nalgebra::{Point2, Point3, Vector3};
use serde_json::Value;
use std::collections::BTreeMap;

fn expected() -> Value {
    let text = std::fs::read_to_string(calib_ref().join("expected/opencv_left_calibration.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn board() -> Chessboard {
    Chessboard::parse("9x6", 0.025).unwrap()
}

#[test]
fn chessboard_images_reproduce_opencv_reference_within_tolerance() {
    let exp = expected();
    let flags0 = &exp["left_calibrateCamera_flags0"];
    let d = corners_from_images(&calib_ref().join("images"), &board(), &CalibrationConfig::default()).unwrap();
    let (views, size, missing) = (d.views, d.image_size, d.missing);
    assert!(missing.is_empty(), "board not found in {missing:?}");
    assert_eq!(views.len(), 13);
    assert_eq!(size, (640, 480));
    let result = calibrate(&views, size, missing).unwrap();
    let rms_ref = flags0["rms_returned_by_calibrateCamera"].as_f64().unwrap();
    assert!((result.rms_px - 0.4087).abs() < 0.01, "RMS {} (reference {rms_ref})", result.rms_px);
    let k = &flags0["K"];
    for (r, c) in [(0, 0), (1, 1), (0, 2), (1, 2)] {
        let want = k[r][c].as_f64().unwrap();
        assert!((result.k[r][c] - want).abs() < 0.5, "K[{r}][{c}] = {} vs {want}", result.k[r][c]);
    }
}

#[test]
fn corner_csvs_reproduce_opencv_reference_to_1e_6() {
    let exp = expected();
    let flags0 = &exp["left_calibrateCamera_flags0"];
    let mut files: Vec<_> =
        std::fs::read_dir(calib_ref().join("corners")).unwrap().flatten().map(|e| e.path()).collect();
    files.sort();
    let views: Vec<_> = files.iter().map(|f| read_corner_csv(f).unwrap()).collect();
    assert_eq!(views.len(), 13);
    let result = calibrate(&views, (640, 480), Vec::new()).unwrap();
    let rms_ref = flags0["rms_returned_by_calibrateCamera"].as_f64().unwrap();
    assert!((result.rms_px - rms_ref).abs() < 1e-6, "RMS {} vs {rms_ref}", result.rms_px);
    for r in 0..3 {
        for c in 0..3 {
            let want = flags0["K"][r][c].as_f64().unwrap();
            assert!((result.k[r][c] - want).abs() < 1e-6, "K[{r}][{c}] = {} vs {want}", result.k[r][c]);
        }
    }
    for (i, want) in flags0["dist(k1,k2,p1,p2,k3)"].as_array().unwrap().iter().enumerate() {
        let want = want.as_f64().unwrap();
        assert!((result.dist[i] - want).abs() < 1e-6, "dist[{i}] = {} vs {want}", result.dist[i]);
    }
    for (i, want) in flags0["per_view_rms_px"].as_array().unwrap().iter().enumerate() {
        let want = want.as_f64().unwrap();
        assert!((result.per_view_rms_px[i] - want).abs() < 1e-5, "view {i}: {} vs {want}", result.per_view_rms_px[i]);
    }
}

#[test]
fn pnp_on_a_real_view_matches_opencv_solvepnp() {
    let exp = expected();
    let flags0 = &exp["left_calibrateCamera_flags0"];
    let pnp = &exp["solvePnP_real_left01.jpg"];
    let view = read_corner_csv(&calib_ref().join("corners/left01.csv")).unwrap();
    let k = nalgebra::Matrix3::from_fn(|r, c| flags0["K"][r][c].as_f64().unwrap());
    let mut cam = aviary::geometry::Camera::new("left", 640, 480, k);
    cam.dist = flags0["dist(k1,k2,p1,p2,k3)"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let points: Vec<PointCorrespondence> = view
        .object_points
        .iter()
        .zip(&view.image_points)
        .enumerate()
        .map(|(i, (o, p))| PointCorrespondence {
            name: format!("c{i}"),
            point_in_world: Point3::from(*o),
            pixel: Point2::new(p[0], p[1]),
        })
        .collect();
    let sol = solve_pose(&cam, &points).unwrap();
    for i in 0..3 {
        let rv = pnp["rvec"][i].as_f64().unwrap();
        let tv = pnp["tvec_m"][i].as_f64().unwrap();
        assert!((sol.rvec[i] - rv).abs() < 1e-5, "rvec[{i}] {} vs {rv}", sol.rvec[i]);
        assert!((sol.tvec[i] - tv).abs() < 1e-6, "tvec[{i}] {} vs {tv}", sol.tvec[i]);
    }
    let rms = pnp["reproj_rms_px"].as_f64().unwrap();
    assert!((sol.rms_px - rms).abs() < 1e-5, "rms {} vs {rms}", sol.rms_px);
}

fn corner_clicks(cam: &aviary::geometry::Camera, noise_px: f64, rng: &mut Rng) -> Vec<PointCorrespondence> {
    let (w, l, h) = aviary::project::points::ENCLOSURE_DIMENSIONS_M;
    clicks_of(cam, &enclosure_corners(w, l, h), noise_px, rng)
}

#[test]
fn pnp_recovers_synthetic_poses_from_enclosure_corners() {
    let mut rng = Rng::new(7);
    for model in [LensModel::Standard, LensModel::Fisheye] {
        for truth in enclosure_rig(model) {
            let clicks = corner_clicks(&truth, 0.0, &mut rng);
            assert!(clicks.len() >= 4, "{} sees {} corners", truth.name, clicks.len());
            let mut guess = truth.clone();
            guess.rvec = Vector3::zeros();
            guess.tvec = Vector3::zeros();
            let sol = solve_pose(&guess, &clicks).unwrap();
            assert!(sol.rms_px < 1e-6, "{} rms {}", truth.name, sol.rms_px);
            let centre = {
                let mut c = truth.clone();
                c.rvec = Vector3::from(sol.rvec);
                c.tvec = Vector3::from(sol.tvec);
                c.centre_in_world()
            };
            assert!((centre - truth.centre_in_world()).norm() < 1e-6);
        }
    }
}

#[test]
fn pnp_refuses_too_few_and_degenerate_points() {
    let mut rng = Rng::new(8);
    let cam = enclosure_rig(LensModel::Standard).remove(4);
    let clicks = corner_clicks(&cam, 0.0, &mut rng);
    let err = solve_pose(&cam, &clicks[..3]).unwrap_err().to_string();
    assert!(err.contains("at least 4"), "{err}");
    // Four points on one line (a single bar of the frame).
    let line: Vec<PointCorrespondence> = (0..5)
        .map(|i| {
            let p = Point3::new(0.0, i as f64 * 1.0, 0.0);
            let q = cam.project(&p).unwrap_or(Point2::new(100.0 + i as f64, 200.0 + 2.0 * i as f64));
            PointCorrespondence { name: format!("bar{i}"), point_in_world: p, pixel: q }
        })
        .collect();
    let err = solve_pose(&cam, &line).unwrap_err().to_string();
    assert!(err.contains("collinear"), "{err}");
    let mut nan = clicks.clone();
    nan[0].pixel.x = f64::NAN;
    assert!(solve_pose(&cam, &nan).unwrap_err().to_string().contains("non-finite"));
}

#[test]
fn bundle_adjustment_recovers_poses_and_landmarks() {
    let mut rng = Rng::new(9);
    let truth = enclosure_rig(LensModel::Standard);
    let (w, l, h) = aviary::project::points::ENCLOSURE_DIMENSIONS_M;
    let known: BTreeMap<String, Point3<f64>> =
        enclosure_corners(w, l, h).into_iter().map(|p| (p.name.clone(), p.position())).collect();
    // Landmarks on the frame's bars and floor, unknown to the solver.
    let landmarks: Vec<(String, Point3<f64>)> = (0..30)
        .map(|i| (format!("lm{i}"), Point3::new(rng.range(0.0, w), rng.range(0.0, l), rng.range(0.0, h))))
        .collect();
    let noise = 0.3;
    let mut observations = Vec::new();
    for (ci, cam) in truth.iter().enumerate() {
        for (name, p) in known.iter().map(|(n, p)| (n.clone(), *p)).chain(landmarks.iter().cloned()) {
            if let Some(q) = cam.project(&p).filter(|q| cam.contains(q)) {
                observations.push(Observation {
                    camera_index: ci,
                    name,
                    pixel: Point2::new(q.x + noise * rng.normal(), q.y + noise * rng.normal()),
                });
            }
        }
    }
    // Start from poses off by a few centimetres and ~1 degree.
    let mut cameras = truth.clone();
    for c in &mut cameras {
        c.rvec += Vector3::new(0.015, -0.01, 0.012);
        c.tvec += Vector3::new(0.04, -0.03, 0.05);
    }
    let report = adjust(&mut cameras, &known, &observations, &CalibrationConfig::default()).unwrap();
    assert!(report.rms_before_px > 10.0, "perturbation too small: {}", report.rms_before_px);
    assert!(report.rms_after_px < 0.5, "rms after {} px (noise {noise} px)", report.rms_after_px);
    for (c, t) in cameras.iter().zip(&truth) {
        let d = (c.centre_in_world() - t.centre_in_world()).norm();
        assert!(d < 0.01, "{}: centre off by {d} m", c.name);
    }
    for (name, p) in &landmarks {
        if let Some(est) = report.estimated_points.get(name) {
            let d = (Point3::from(*est) - p).norm();
            assert!(d < 0.01, "{name}: off by {d} m");
        }
    }
    assert!(report.estimated_points.len() >= 25);
}

#[test]
fn no_chessboard_in_any_image_is_a_clear_error() {
    let dir = tempdir();
    let blank = opencv::core::Mat::new_rows_cols_with_default(
        480,
        640,
        opencv::core::CV_8UC1,
        opencv::core::Scalar::all(128.0),
    )
    .unwrap();
    for i in 0..3 {
        opencv::imgcodecs::imwrite_def(dir.path().join(format!("blank{i}.png")), &blank).unwrap();
    }
    let d = corners_from_images(dir.path(), &board(), &CalibrationConfig::default()).unwrap();
    let (views, size, missing) = (d.views, d.image_size, d.missing);
    assert!(views.is_empty());
    assert_eq!(missing.len(), 3);
    let err = calibrate(&views, size, missing).unwrap_err().to_string();
    assert!(err.contains("not found in any image"), "{err}");
}

#[test]
fn bad_chessboard_pattern_is_a_usage_error() {
    assert!(Chessboard::parse("9by6", 0.025).is_err());
    assert!(Chessboard::parse("1x6", 0.025).is_err());
    assert!(Chessboard::parse("9x6", -1.0).is_err());
}

#[test]
fn chessboard_intrinsics_from_frames_of_a_video() {
    use opencv::prelude::*;
    let dir = tempdir();
    let path = dir.path().join("board.avi");
    let fourcc = opencv::videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut writer =
        opencv::videoio::VideoWriter::new(&path, fourcc, 5.0, opencv::core::Size::new(640, 480), true).unwrap();
    assert!(writer.is_opened().unwrap(), "MJPG writer unavailable");
    let mut files: Vec<_> = std::fs::read_dir(calib_ref().join("images"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    files.sort();
    for f in &files {
        let img = opencv::imgcodecs::imread(f, opencv::imgcodecs::IMREAD_COLOR).unwrap();
        writer.write(&img).unwrap();
    }
    writer.release().unwrap();
    let cfg = CalibrationConfig::default();
    let d = aviary::calib::intrinsics::corners_from_video(&path, None, &board(), &cfg, &|_, _| {}).unwrap();
    assert!(d.views.len() >= 10, "board found in {} of {} frames", d.views.len(), files.len());
    let result = calibrate(&d.views, d.image_size, d.missing).unwrap();
    // JPEG compression of the frames moves corners by a fraction of a pixel.
    assert!(result.rms_px < 0.6, "RMS {}", result.rms_px);
    assert!((result.k[0][0] - 536.07).abs() < 5.0, "fx {}", result.k[0][0]);
    assert!((result.k[0][2] - 342.37).abs() < 5.0, "cx {}", result.k[0][2]);
}

/// Pinhole cameras (square pixels, principal point at the image centre, no distortion) for the
/// focal-length estimate: the rig's five wide views of all eight corners, and a GoPro-like view
/// from above the back wall that sees only six floor points (the encl4 case: coplanar clicks).
fn pinhole_views() -> Vec<(aviary::geometry::Camera, Vec<aviary::project::WorldPoint>)> {
    let pinhole = |mut cam: aviary::geometry::Camera, f: f64| {
        let (w, h) = (cam.width as f64, cam.height as f64);
        cam.k = nalgebra::Matrix3::new(f, 0.0, (w - 1.0) / 2.0, 0.0, f, (h - 1.0) / 2.0, 0.0, 0.0, 1.0);
        cam.dist = vec![0.0; 5];
        cam
    };
    let (w, l, h) = aviary::project::points::ENCLOSURE_DIMENSIONS_M;
    // The eight corners and the long walls' posts at a third and two thirds, floor and top.
    let mut frame = enclosure_corners(w, l, h);
    for (i, y) in [l / 3.0, 2.0 * l / 3.0].into_iter().enumerate() {
        for (side, x) in [("left", 0.0), ("right", w)] {
            for (level, z) in [("floor", 0.0), ("ceiling", h)] {
                frame.push(aviary::project::WorldPoint {
                    name: format!("{level}-{side}-post{}", i + 1),
                    x_m: x,
                    y_m: y,
                    z_m: z,
                });
            }
        }
    }
    let mut views: Vec<_> =
        enclosure_rig(LensModel::Standard).into_iter().map(|c| (pinhole(c, 700.0), frame.clone())).collect();
    let floor: Vec<_> =
        frame.iter().filter(|p| p.z_m == 0.0 && (p.y_m == 0.0 || p.name.contains("post"))).cloned().collect();
    assert_eq!(floor.len(), 6);
    let back =
        crate::common::look_at("back", Point3::new(1.28, 5.4, 2.58), Point3::new(1.22, 2.0, 0.0), LensModel::Standard);
    views.push((pinhole(back, 1290.0), floor));
    views
}

fn clicks_of(
    cam: &aviary::geometry::Camera,
    points: &[aviary::project::WorldPoint],
    noise_px: f64,
    rng: &mut Rng,
) -> Vec<PointCorrespondence> {
    points
        .iter()
        .filter_map(|wp| {
            let q = cam.project(&wp.position())?;
            cam.contains(&q).then(|| PointCorrespondence {
                name: wp.name.clone(),
                point_in_world: wp.position(),
                pixel: Point2::new(q.x + noise_px * rng.normal(), q.y + noise_px * rng.normal()),
            })
        })
        .collect()
}

#[test]
fn the_focal_length_and_pose_come_back_from_clicked_known_points() {
    let mut rng = Rng::new(11);
    for (truth, points) in pinhole_views() {
        let f_true = truth.k[(0, 0)];
        let clicks = clicks_of(&truth, &points, 0.0, &mut rng);
        assert!(clicks.len() >= 6, "{} sees {} points", truth.name, clicks.len());
        eprintln!("{}: {} clicks", truth.name, clicks.len());
        let (cam, est) = estimate_focal_and_pose(&truth.name, truth.width, truth.height, &clicks).unwrap();
        assert!((est.focal_px - f_true).abs() < 1e-4 * f_true, "{}: focal {} vs {f_true}", truth.name, est.focal_px);
        assert!((cam.centre_in_world() - truth.centre_in_world()).norm() < 1e-4, "{}", truth.name);
        assert!(est.pose.rms_px < 1e-3, "{} rms {}", truth.name, est.pose.rms_px);
        let hfov = 2.0 * (truth.width as f64 / 2.0 / f_true).atan().to_degrees();
        assert!((est.hfov_deg - hfov).abs() < 1e-3);
        // With one pixel of click noise the estimate stays within its own stated uncertainty.
        for seed in 0..3 {
            let mut rng = Rng::new(100 + seed);
            let noisy = clicks_of(&truth, &points, 1.0, &mut rng);
            let (cam, est) = estimate_focal_and_pose(&truth.name, truth.width, truth.height, &noisy).unwrap();
            let err = (est.focal_px - f_true).abs();
            assert!(
                est.focal_std_px.is_finite() && est.focal_std_px < 0.05 * f_true,
                "{}: std {}",
                truth.name,
                est.focal_std_px
            );
            assert!(
                err < 4.0 * est.focal_std_px + 1e-9,
                "{}: focal off by {err} px, std {}",
                truth.name,
                est.focal_std_px
            );
            assert!((cam.centre_in_world() - truth.centre_in_world()).norm() < 0.1, "{} centre", truth.name);
            assert!(est.pose.rms_px < 2.0, "{} rms {}", truth.name, est.pose.rms_px);
        }
        // Too few clicks: a clear error naming the camera.
        let err =
            estimate_focal_and_pose(&truth.name, truth.width, truth.height, &clicks[..4]).unwrap_err().to_string();
        assert!(err.contains("at least 5") && err.contains(&truth.name), "{err}");
    }
}

/// The same estimate as OpenCV's calibrateCamera with everything but the focal length fixed
/// (principal point at the centre, aspect 1, no distortion), on the real clicks of encl4's GoPro3.
#[test]
fn the_focal_length_estimate_matches_opencv_calibrate_camera_on_real_clicks() {
    use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
    use opencv::prelude::*;
    let project = aviary::project::Project::open(&crate::common::repo().join("projects/encl4")).unwrap();
    for camera in ["GoPro3", "GoPro5"] {
        let clicks = aviary::cli::calibrate::correspondences(&project, camera).unwrap();
        assert_eq!(clicks.len(), 6);
        let (_, est) = estimate_focal_and_pose(camera, 1920, 1080, &clicks).unwrap();
        let obj: Vector<Vector<Point3f>> = std::iter::once(
            clicks
                .iter()
                .map(|c| Point3f::new(c.point_in_world.x as f32, c.point_in_world.y as f32, c.point_in_world.z as f32))
                .collect(),
        )
        .collect();
        let img: Vector<Vector<Point2f>> =
            std::iter::once(clicks.iter().map(|c| Point2f::new(c.pixel.x as f32, c.pixel.y as f32)).collect())
                .collect();
        let mut k = Mat::from_slice_2d(&[[1000.0f64, 0.0, 959.5], [0.0, 1000.0, 539.5], [0.0, 0.0, 1.0]]).unwrap();
        let mut dist = Mat::zeros(5, 1, opencv::core::CV_64F).unwrap().to_mat().unwrap();
        let mut rvecs = Vector::<Mat>::new();
        let mut tvecs = Vector::<Mat>::new();
        use opencv::calib3d::*;
        let flags = CALIB_USE_INTRINSIC_GUESS
            | CALIB_FIX_PRINCIPAL_POINT
            | CALIB_FIX_ASPECT_RATIO
            | CALIB_ZERO_TANGENT_DIST
            | CALIB_FIX_K1
            | CALIB_FIX_K2
            | CALIB_FIX_K3;
        let criteria =
            TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 200, 1e-12).unwrap();
        let rms = calibrate_camera(
            &obj,
            &img,
            Size::new(1920, 1080),
            &mut k,
            &mut dist,
            &mut rvecs,
            &mut tvecs,
            flags,
            criteria,
        )
        .unwrap();
        let f_cv = *k.at_2d::<f64>(0, 0).unwrap();
        eprintln!(
            "{camera}: focal {:.3} ± {:.1} px (OpenCV {f_cv:.3}), rms {:.4} (OpenCV {rms:.4})",
            est.focal_px, est.focal_std_px, est.pose.rms_px
        );
        assert!((est.focal_px - f_cv).abs() < 0.5, "{camera}: {} vs OpenCV {f_cv}", est.focal_px);
        assert!((est.pose.rms_px - rms).abs() < 0.01, "{camera}: rms {} vs OpenCV {rms}", est.pose.rms_px);
    }
}

/// encl4 ships the calibration of its two views with six placed floor points (GoPro3, GoPro5),
/// made by this estimate from the project's own clicks; both cameras come out where they hang —
/// above the top of the short walls, near their middle, outside the frame.
#[test]
fn the_shipped_encl4_calibration_is_the_estimate_from_its_clicks() {
    let root = crate::common::repo().join("projects/encl4");
    let project = aviary::project::Project::open(&root).unwrap();
    let set = aviary::calib::CalibrationSet::load(&root.join("calibration.json")).unwrap();
    let names: Vec<&str> = set.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["GoPro3", "GoPro5"]);
    for shipped in &set.cameras {
        let clicks = aviary::cli::calibrate::correspondences(&project, &shipped.name).unwrap();
        let (cam, _) = estimate_focal_and_pose(&shipped.name, 1920, 1080, &clicks).unwrap();
        assert!((cam.k - shipped.k).abs().max() < 1e-3, "{}: K differs from the estimate", shipped.name);
        assert!((cam.centre_in_world() - shipped.centre_in_world()).norm() < 1e-4);
        let c = shipped.centre_in_world();
        assert!(c.z > 2.3 && c.z < 3.0 && c.x > 0.9 && c.x < 1.6, "{} at {c:?}", shipped.name);
        let (_, l, _) = aviary::project::points::ENCLOSURE_DIMENSIONS_M;
        match shipped.name.as_str() {
            "GoPro3" => assert!(c.y > l && c.y < l + 1.5, "GoPro3 behind the back wall: {c:?}"),
            _ => assert!(c.y < 0.0 && c.y > -1.5, "GoPro5 before the front wall: {c:?}"),
        }
    }
}
