//! Camera model against OpenCV, and triangulation against synthetic ground truth.

use crate::common::{enclosure_rig, Rng};
use aviary::config::TriangulationConfig;
use aviary::geometry::triangulation::point_covariance;
use aviary::geometry::{triangulate, triangulate_consensus, Camera, LensModel, ViewObservation};
use nalgebra::{Point2, Point3};
use opencv::core::{Mat, Point2d, Point3d, Vector};
use opencv::prelude::*;

fn k_mat(cam: &Camera) -> Mat {
    Mat::from_slice_2d(&[
        [cam.k[(0, 0)], cam.k[(0, 1)], cam.k[(0, 2)]],
        [cam.k[(1, 0)], cam.k[(1, 1)], cam.k[(1, 2)]],
        [cam.k[(2, 0)], cam.k[(2, 1)], cam.k[(2, 2)]],
    ])
    .unwrap()
}

fn vec_mat(v: &[f64]) -> Mat {
    Mat::from_slice(v).unwrap().try_clone().unwrap()
}

fn world_points(rng: &mut Rng, n: usize) -> Vec<Point3<f64>> {
    (0..n).map(|_| Point3::new(rng.range(0.2, 2.2), rng.range(0.5, 4.0), rng.range(0.1, 2.0))).collect()
}

#[test]
fn projection_matches_opencv_standard_model() {
    let mut rng = Rng::new(1);
    for cam in enclosure_rig(LensModel::Standard) {
        let pts = world_points(&mut rng, 50);
        let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let mut out = Vector::<Point2d>::new();
        opencv::calib3d::project_points_def(
            &obj,
            &vec_mat(cam.rvec.as_slice()),
            &vec_mat(cam.tvec.as_slice()),
            &k_mat(&cam),
            &vec_mat(&cam.dist),
            &mut out,
        )
        .unwrap();
        for (p, q) in pts.iter().zip(out.iter()) {
            let ours = cam.project(p).unwrap();
            assert!((ours.x - q.x).abs() < 1e-6 && (ours.y - q.y).abs() < 1e-6, "{} vs {:?}", ours, q);
        }
    }
}

#[test]
fn projection_matches_opencv_fisheye_model() {
    let mut rng = Rng::new(2);
    for cam in enclosure_rig(LensModel::Fisheye) {
        let pts = world_points(&mut rng, 50);
        let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let mut out = Vector::<Point2d>::new();
        opencv::calib3d::fisheye_project_points_vec_def(
            &obj,
            &mut out,
            &vec_mat(cam.rvec.as_slice()),
            &vec_mat(cam.tvec.as_slice()),
            &k_mat(&cam),
            &vec_mat(&cam.dist),
        )
        .unwrap();
        for (p, q) in pts.iter().zip(out.iter()) {
            let ours = cam.project(p).unwrap();
            assert!((ours.x - q.x).abs() < 1e-6 && (ours.y - q.y).abs() < 1e-6, "{} vs {:?}", ours, q);
        }
    }
}

#[test]
fn undistortion_inverts_distortion_and_matches_opencv() {
    let mut rng = Rng::new(3);
    let cam = &enclosure_rig(LensModel::Standard)[0];
    // Pixels the lens can produce: project ideal points spread over the field of view.
    let pixels: Vec<Point2<f64>> = (0..100)
        .map(|_| cam.pixel_from_normalized(&nalgebra::Vector2::new(rng.range(-1.3, 1.3), rng.range(-0.75, 0.75))))
        .collect();
    let src: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p.x, p.y)).collect();
    let mut dst = Vector::<Point2d>::new();
    let criteria = opencv::core::TermCriteria::new(3, 100, 1e-14).unwrap();
    opencv::calib3d::undistort_points_iter(
        &src,
        &mut dst,
        &k_mat(cam),
        &vec_mat(&cam.dist),
        &Mat::default(),
        &Mat::default(),
        criteria,
    )
    .unwrap();
    for (p, q) in pixels.iter().zip(dst.iter()) {
        let n = cam.normalized_from_pixel(p);
        // Round trip through our forward model.
        let back = cam.pixel_from_normalized(&n);
        assert!((back - p).norm() < 1e-8, "round trip {back} vs {p}");
        assert!((n.x - q.x).abs() < 1e-6 && (n.y - q.y).abs() < 1e-6, "ours {n:?} vs OpenCV {q:?}");
    }
}

fn observe(cams: &[Camera], p: &Point3<f64>) -> Vec<(usize, Point2<f64>)> {
    cams.iter().enumerate().filter_map(|(i, c)| c.project(p).filter(|q| c.contains(q)).map(|q| (i, q))).collect()
}

#[test]
fn triangulation_recovers_exact_points_from_two_to_five_views() {
    let cams = enclosure_rig(LensModel::Standard);
    let mut rng = Rng::new(4);
    let cfg = TriangulationConfig::default();
    for p in world_points(&mut rng, 200) {
        let obs = observe(&cams, &p);
        for n in 2..=obs.len() {
            let views: Vec<ViewObservation> = obs[..n]
                .iter()
                .map(|(i, q)| ViewObservation { camera: &cams[*i], camera_index: *i, pixel: *q })
                .collect();
            let t = triangulate(&views, &cfg).expect("triangulates");
            let err = (Point3::from(t.point_in_world) - p).norm();
            assert!(err < 1e-6, "{n} views: error {err} m");
            assert!(t.residuals_px.iter().all(|r| *r < 1e-4));
            assert!(t.rejected_views.is_empty());
        }
    }
}

#[test]
fn triangulation_with_pixel_noise_is_accurate_and_refinement_helps() {
    let cams = enclosure_rig(LensModel::Fisheye);
    let mut rng = Rng::new(5);
    let (mut sum_dlt, mut sum_ref, mut count) = (0.0, 0.0, 0);
    for p in world_points(&mut rng, 300) {
        let obs = observe(&cams, &p);
        if obs.len() < 3 {
            continue;
        }
        let noisy: Vec<(usize, Point2<f64>)> =
            obs.iter().map(|(i, q)| (*i, Point2::new(q.x + rng.normal(), q.y + rng.normal()))).collect();
        let views: Vec<ViewObservation> =
            noisy.iter().map(|(i, q)| ViewObservation { camera: &cams[*i], camera_index: *i, pixel: *q }).collect();
        let lin = triangulate(&views, &TriangulationConfig { refine: false, ..Default::default() }).unwrap();
        let refd = triangulate(&views, &TriangulationConfig::default()).unwrap();
        sum_dlt += lin.residuals_px.iter().map(|r| r * r).sum::<f64>();
        sum_ref += refd.residuals_px.iter().map(|r| r * r).sum::<f64>();
        let err = (Point3::from(refd.point_in_world) - p).norm();
        assert!(err < 0.02, "1 px noise gave {err} m of error");
        count += 1;
    }
    assert!(count > 100);
    assert!(sum_ref <= sum_dlt + 1e-9, "refinement must not increase reprojection error: {sum_ref} > {sum_dlt}");
}

#[test]
fn triangulation_drops_a_view_that_disagrees() {
    let cams = enclosure_rig(LensModel::Standard);
    let p = Point3::new(1.0, 2.0, 1.2);
    let mut obs = observe(&cams, &p);
    assert!(obs.len() >= 4);
    let bad_cam = obs[1].0;
    obs[1].1.x += 80.0; // a mismatched bird in one view
    let views: Vec<ViewObservation> =
        obs.iter().map(|(i, q)| ViewObservation { camera: &cams[*i], camera_index: *i, pixel: *q }).collect();
    let t = triangulate(&views, &TriangulationConfig::default()).unwrap();
    assert_eq!(t.rejected_views, vec![bad_cam]);
    assert!((Point3::from(t.point_in_world) - p).norm() < 1e-6);
}

/// Views of bird A where `split[k]` is 0, of bird B where it is 1 (camera k of the rig).
fn mixed_views<'a>(cams: &'a [Camera], a: &Point3<f64>, b: &Point3<f64>, split: &[u8; 5]) -> Vec<ViewObservation<'a>> {
    let (obs_a, obs_b) = (observe(cams, a), observe(cams, b));
    assert!(obs_a.len() == 5 && obs_b.len() == 5, "every camera of the rig sees both birds");
    (0..5)
        .map(|k| {
            let (i, q) = if split[k] == 0 { obs_a[k] } else { obs_b[k] };
            ViewObservation { camera: &cams[i], camera_index: i, pixel: q }
        })
        .collect()
}

#[test]
fn consensus_triangulation_keeps_one_bird_where_two_are_mixed() {
    let cams = enclosure_rig(LensModel::Standard);
    let cfg = TriangulationConfig::default();
    let a = Point3::new(1.0, 2.0, 1.2);
    let near = |t: &aviary::geometry::Triangulated, b: &Point3<f64>| {
        let p = Point3::from(t.point_in_world);
        (p - a).norm().min((p - b).norm())
    };
    // A track that claimed boxes of two birds 12 cm apart: cameras 1–3 see bird A, 4–5 bird B.
    let b = a + nalgebra::Vector3::new(1.0, 0.0, 1.0).normalize() * 0.12;
    let mixed = mixed_views(&cams, &a, &b, &[0, 0, 0, 1, 1]);
    let t = triangulate_consensus(&mixed, &cfg).expect("three views agree");
    assert!((Point3::from(t.point_in_world) - a).norm() < 1e-6, "bird A, not a point between the birds");
    assert_eq!(t.used_views, vec![0, 1, 2]);
    let mut rejected = t.rejected_views.clone();
    rejected.sort_unstable();
    assert_eq!(rejected, vec![3, 4]);
    // All views together, dropping the worst one at a time, land between the birds here.
    let greedy = triangulate(&mixed, &cfg).expect("triangulates");
    assert!(near(&greedy, &b) > 0.03, "greedy rejection {} m off both birds", near(&greedy, &b));

    // Over birds 12–20 cm apart in 8 directions, with 5 ways of splitting the views (3 + 2):
    // the consensus point lies on one of the birds far more often, and is off by less.
    let dirs = [
        (1., 0., 0.),
        (0., 1., 0.),
        (0., 0., 1.),
        (1., 1., 0.),
        (1., 0., 1.),
        (0., 1., 1.),
        (1., -1., 0.),
        (1., 1., 1.),
    ];
    let splits = [[0, 0, 0, 1, 1], [0, 1, 0, 1, 0], [1, 1, 0, 0, 0], [0, 0, 1, 1, 0], [1, 0, 0, 0, 1]];
    let (mut off_greedy, mut off_consensus) = (Vec::new(), Vec::new());
    for d in [0.12, 0.15, 0.2] {
        for (x, y, z) in dirs {
            let b = a + nalgebra::Vector3::new(x, y, z).normalize() * d;
            for split in &splits {
                let views = mixed_views(&cams, &a, &b, split);
                off_greedy.push(near(&triangulate(&views, &cfg).unwrap(), &b));
                off_consensus.push(near(&triangulate_consensus(&views, &cfg).unwrap(), &b));
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let over_1cm = |v: &[f64]| v.iter().filter(|e| **e > 0.01).count();
    let report = format!(
        "mean distance to the nearer bird: greedy {:.4} m, consensus {:.4} m; over 1 cm: {} / {} of {}",
        mean(&off_greedy),
        mean(&off_consensus),
        over_1cm(&off_greedy),
        over_1cm(&off_consensus),
        off_greedy.len()
    );
    println!("{report}");
    assert!(mean(&off_consensus) < 0.5 * mean(&off_greedy), "{report}");
    assert!(over_1cm(&off_consensus) * 3 < over_1cm(&off_greedy) * 2, "{report}");

    // Exact views of one bird: the same answer as `triangulate`, nothing rejected.
    let clean = mixed_views(&cams, &a, &a, &[0; 5]);
    let t = triangulate_consensus(&clean, &cfg).unwrap();
    assert!((Point3::from(t.point_in_world) - a).norm() < 1e-6);
    assert!(t.rejected_views.is_empty());
    // Two views whose rays miss each other by more than the residual limit: no point (the
    // all-view triangulation keeps a two-view point whatever its residual).
    let mut two = vec![clean[0], clean[1]];
    two[1].pixel.y += 3.0 * cfg.max_view_residual_px;
    assert!(triangulate(&two, &cfg).is_some_and(|t| t.residuals_px.iter().any(|r| *r > cfg.max_view_residual_px)));
    assert!(triangulate_consensus(&two, &cfg).is_none());
}

/// The covariance a point's views predict matches the scatter of points triangulated from
/// noisy pixels (2 000 draws of 2 px per axis): elongated along the rays for two views at a
/// narrow angle, tight for five.
#[test]
fn a_triangulated_point_s_covariance_matches_its_scatter_under_pixel_noise() {
    let cams = enclosure_rig(LensModel::Standard);
    let cfg = TriangulationConfig::default();
    let p = Point3::new(1.0, 2.0, 1.2);
    let obs = observe(&cams, &p);
    assert_eq!(obs.len(), 5);
    let std_px = 2.0;
    let mut rng = Rng::new(9);
    // Cameras 1 and 5 stand on the same end wall: their rays meet at about 30°.
    for (which, expect_elongated) in [(vec![0usize, 4], true), (vec![0, 1, 2, 3, 4], false)] {
        let views: Vec<ViewObservation> = which
            .iter()
            .map(|&k| ViewObservation { camera: &cams[obs[k].0], camera_index: obs[k].0, pixel: obs[k].1 })
            .collect();
        let predicted = point_covariance(&views, &p, std_px).expect("a covariance");
        let n = 2000;
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            let noisy: Vec<ViewObservation> = views
                .iter()
                .map(|v| ViewObservation {
                    pixel: Point2::new(v.pixel.x + std_px * rng.normal(), v.pixel.y + std_px * rng.normal()),
                    ..*v
                })
                .collect();
            samples.push(Point3::from(triangulate(&noisy, &cfg).unwrap().point_in_world).coords);
        }
        let mean = samples.iter().sum::<nalgebra::Vector3<f64>>() / n as f64;
        let scatter = samples.iter().map(|x| (x - mean) * (x - mean).transpose()).sum::<nalgebra::Matrix3<f64>>()
            / (n - 1) as f64;
        // Along each of the predicted principal axes, the sampled variance within 15 %.
        let eig = predicted.symmetric_eigen();
        for k in 0..3 {
            let axis = eig.eigenvectors.column(k);
            let sampled = (axis.transpose() * scatter * axis)[(0, 0)];
            let ratio = sampled / eig.eigenvalues[k];
            assert!((ratio - 1.0).abs() < 0.15, "views {which:?}, axis {k}: sampled / predicted variance {ratio}");
        }
        let (lo, hi) = (eig.eigenvalues.min(), eig.eigenvalues.max());
        println!("views {which:?}: principal std {:.2} / {:.2} mm", 1e3 * lo.sqrt(), 1e3 * hi.sqrt());
        assert_eq!(hi / lo > 10.0, expect_elongated, "views {which:?}: principal variances {lo} … {hi}");
    }
}

#[test]
fn triangulation_refuses_degenerate_input() {
    let cams = enclosure_rig(LensModel::Standard);
    let p = Point3::new(1.0, 2.0, 1.2);
    let q = cams[0].project(&p).unwrap();
    let one = [ViewObservation { camera: &cams[0], camera_index: 0, pixel: q }];
    assert!(triangulate(&one, &TriangulationConfig::default()).is_none(), "one view cannot triangulate");
    // The same camera twice: parallel rays.
    let twice = [one[0], ViewObservation { camera: &cams[0], camera_index: 1, pixel: q }];
    assert!(triangulate(&twice, &TriangulationConfig::default()).is_none(), "parallel rays must be refused");
}

#[test]
fn invalid_cameras_are_reported() {
    let mut cam = enclosure_rig(LensModel::Standard).remove(0);
    cam.k[(0, 0)] = 0.0;
    let (field, msg) = cam.validate().unwrap_err();
    assert_eq!(field, "K");
    assert!(msg.contains("not invertible"), "{msg}");
    let mut cam = enclosure_rig(LensModel::Standard).remove(0);
    cam.dist[1] = f64::NAN;
    assert_eq!(cam.validate().unwrap_err().0, "dist");
    let mut cam = enclosure_rig(LensModel::Fisheye).remove(0);
    cam.dist.push(0.1);
    assert!(cam.validate().unwrap_err().1.contains("do not fit"));
}
