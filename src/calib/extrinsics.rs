//! A camera's pose from clicked pixels of known 3D points: SQPnP on undistorted normalised
//! coordinates (any lens model), then Levenberg–Marquardt refinement of the pixel error.

use crate::geometry::camera::rvec_from_rotation;
use crate::geometry::{lsq, Camera};
use crate::{Error, Result};
use nalgebra::{DMatrix, Point2, Point3, Vector2, Vector3};
use opencv::core::{Mat, Point2d, Point3d, Vector};
use opencv::prelude::*;
use serde::Serialize;

/// One known point and where it was clicked.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCorrespondence {
    pub name: String,
    pub point_in_world: Point3<f64>,
    pub pixel: Point2<f64>,
}

/// The residual of one point after solving.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PointResidual {
    pub name: String,
    /// Observed pixel.
    pub observed_px: [f64; 2],
    /// Where the solved camera projects the point.
    pub projected_px: [f64; 2],
    /// projected − observed, pixels.
    pub residual_px: [f64; 2],
    pub error_px: f64,
}

/// A solved pose with its residuals.
#[derive(Debug, Clone, Serialize)]
pub struct PoseSolution {
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
    pub residuals: Vec<PointResidual>,
    pub rms_px: f64,
}

/// Singular values of the centred point cloud, largest first.
fn spread(points: &[Vector3<f64>]) -> [f64; 3] {
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let m = DMatrix::from_fn(points.len(), 3, |r, c| points[r][c] - mean[c]);
    let mut s: Vec<f64> = m.singular_values().iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s.resize(3, 0.0);
    [s[0], s[1], s[2]]
}

/// Refuses point sets PnP cannot solve: fewer than 4, collinear (in the world or the image),
/// or coplanar with fewer than 4 points spread in two directions.
pub fn check_geometry(points: &[PointCorrespondence]) -> Result<()> {
    if points.len() < 4 {
        return Err(Error::Calibration(format!(
            "PnP needs at least 4 clicked known points in a view; this view has {} ({})",
            points.len(),
            points.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
        )));
    }
    for p in points {
        if !p.point_in_world.coords.iter().chain(p.pixel.coords.iter()).all(|v| v.is_finite()) {
            return Err(Error::Calibration(format!("point '{}' has a non-finite coordinate", p.name)));
        }
    }
    let world: Vec<Vector3<f64>> = points.iter().map(|p| p.point_in_world.coords).collect();
    let s = spread(&world);
    if s[0] < 1e-9 {
        return Err(Error::Calibration("all known points are at the same place".into()));
    }
    if s[1] / s[0] < 1e-3 {
        return Err(Error::Calibration(
            "the known points are collinear (all on one line): the camera can rotate about that line; click points on at least two edges".into(),
        ));
    }
    let image: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::new(p.pixel.x, p.pixel.y, 0.0)).collect();
    let si = spread(&image);
    if si[0] < 1e-6 || si[1] / si[0] < 1e-3 {
        return Err(Error::Calibration("the clicked pixels are collinear; the view cannot be solved".into()));
    }
    let coplanar = s[2] / s[0] < 1e-3;
    if coplanar && points.len() < 4 {
        return Err(Error::Calibration("coplanar known points need at least 4 clicks".into()));
    }
    Ok(())
}

fn residuals(camera: &Camera, points: &[PointCorrespondence]) -> (Vec<PointResidual>, f64) {
    let mut out = Vec::new();
    let mut sum = 0.0;
    for p in points {
        let q = camera.project(&p.point_in_world).unwrap_or(Point2::new(f64::NAN, f64::NAN));
        let d = q - p.pixel;
        let e = d.norm();
        sum += e * e;
        out.push(PointResidual {
            name: p.name.clone(),
            observed_px: [p.pixel.x, p.pixel.y],
            projected_px: [q.x, q.y],
            residual_px: [d.x, d.y],
            error_px: e,
        });
    }
    let rms = (sum / points.len().max(1) as f64).sqrt();
    (out, rms)
}

/// Pushes projected − clicked (x, y) of every point, pixels, with the full lens model (NaN for a
/// point behind the camera).
fn push_pixel_residuals(c: &Camera, points: &[PointCorrespondence], out: &mut Vec<f64>) {
    for p in points {
        let pc = c.point_in_camera(&p.point_in_world);
        let q = if pc.z > 1e-9 {
            c.pixel_from_normalized(&Vector2::new(pc.x / pc.z, pc.y / pc.z))
        } else {
            Point2::new(f64::NAN, f64::NAN)
        };
        out.push(q.x - p.pixel.x);
        out.push(q.y - p.pixel.y);
    }
}

/// Solves the pose of `camera` (its K and distortion are used, its pose ignored).
pub fn solve_pose(camera: &Camera, points: &[PointCorrespondence]) -> Result<PoseSolution> {
    check_geometry(points)?;
    camera.validate().map_err(|(f, m)| Error::Calibration(format!("camera '{}' {f} {m}", camera.name)))?;
    let obj: Vector<Point3d> =
        points.iter().map(|p| Point3d::new(p.point_in_world.x, p.point_in_world.y, p.point_in_world.z)).collect();
    let img: Vector<Point2d> = points
        .iter()
        .map(|p| {
            let n = camera.normalized_from_pixel(&p.pixel);
            Point2d::new(n.x, n.y)
        })
        .collect();
    let eye = Mat::eye(3, 3, opencv::core::CV_64F)?.to_mat()?;
    let no_dist = Mat::default();
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    let ok = opencv::calib3d::solve_pnp(
        &obj,
        &img,
        &eye,
        &no_dist,
        &mut rvec,
        &mut tvec,
        false,
        opencv::calib3d::SOLVEPNP_SQPNP,
    )?;
    if !ok {
        return Err(Error::Calibration("solvePnP found no pose for these points".into()));
    }
    let get =
        |m: &Mat| -> Result<Vector3<f64>> { Ok(Vector3::new(*m.at::<f64>(0)?, *m.at::<f64>(1)?, *m.at::<f64>(2)?)) };
    let mut cam = camera.clone();
    cam.rvec = get(&rvec)?;
    cam.tvec = get(&tvec)?;
    // Refine in pixels with the full lens model.
    let start: Vec<f64> = cam.rvec.iter().chain(cam.tvec.iter()).copied().collect();
    let base = cam.clone();
    let sol = lsq::minimize(
        &start,
        |x, out| {
            let mut c = base.clone();
            c.rvec = Vector3::new(x[0], x[1], x[2]);
            c.tvec = Vector3::new(x[3], x[4], x[5]);
            push_pixel_residuals(&c, points, out);
        },
        200,
    );
    let (_, before) = residuals(&cam, points);
    let mut refined = cam.clone();
    refined.rvec = Vector3::new(sol.params[0], sol.params[1], sol.params[2]);
    refined.tvec = Vector3::new(sol.params[3], sol.params[4], sol.params[5]);
    let (_, after) = residuals(&refined, points);
    if after.is_finite() && after <= before {
        cam = refined;
    }
    // Normalise the rotation vector to its canonical form.
    cam.rvec = rvec_from_rotation(&cam.camera_from_world_rotation());
    let (res, rms) = residuals(&cam, points);
    if points.iter().any(|p| cam.point_in_camera(&p.point_in_world).z <= 0.0) {
        return Err(Error::Calibration(
            "the solution puts some points behind the camera; check the clicked names".into(),
        ));
    }
    Ok(PoseSolution {
        rvec: [cam.rvec.x, cam.rvec.y, cam.rvec.z],
        tvec: [cam.tvec.x, cam.tvec.y, cam.tvec.z],
        residuals: res,
        rms_px: rms,
    })
}

/// A focal length estimated from clicked known points, with its uncertainty.
#[derive(Debug, Clone, Serialize)]
pub struct FocalEstimate {
    /// Focal length, pixels (fx = fy).
    pub focal_px: f64,
    /// One standard deviation of the focal length from the residuals (Gauss–Newton covariance
    /// scaled by the residual variance), pixels; large when the points cannot tell focal length
    /// from distance (a plane seen face on, points bunched in the image centre).
    pub focal_std_px: f64,
    /// The horizontal field of view this focal length gives, degrees.
    pub hfov_deg: f64,
    /// The pose and residuals with this focal length.
    pub pose: PoseSolution,
}

/// Fewest clicked known points for estimating the focal length with the pose (7 unknowns:
/// two equations per point, and one point of redundancy so the residuals say something).
pub const FOCAL_MIN_POINTS: usize = 5;

/// A pinhole camera (square pixels, principal point at the image centre, no distortion) whose
/// focal length comes from the clicked known points together with its pose — the way a camera
/// is calibrated when no chessboard was filmed ("six known points" of the enclosure frame).
/// The focal length is started from the best of a sweep of fields of view (each solved by
/// [`solve_pose`]) and refined with the pose by Levenberg–Marquardt on the pixel error.
pub fn estimate_focal_and_pose(
    name: &str,
    width: u32,
    height: u32,
    points: &[PointCorrespondence],
) -> Result<(Camera, FocalEstimate)> {
    check_geometry(points)?;
    if points.len() < FOCAL_MIN_POINTS {
        return Err(Error::Calibration(format!(
            "estimating the focal length with the pose needs at least {FOCAL_MIN_POINTS} clicked known points in the view; {name} has {}",
            points.len()
        )));
    }
    if width == 0 || height == 0 {
        return Err(Error::Calibration(format!("camera '{name}' has no image size")));
    }
    let (w, h) = (width as f64, height as f64);
    let camera_with = |f: f64| {
        let k = nalgebra::Matrix3::new(f, 0.0, (w - 1.0) / 2.0, 0.0, f, (h - 1.0) / 2.0, 0.0, 0.0, 1.0);
        Camera::new(name, width, height, k)
    };
    // Sweep 20°…160° of horizontal field of view; keep the best pose.
    let mut best: Option<(f64, f64, PoseSolution)> = None;
    for step in 0..=70 {
        let hfov = (20.0 + 2.0 * step as f64).to_radians();
        let f = (w / 2.0) / (hfov / 2.0).tan();
        if let Ok(sol) = solve_pose(&camera_with(f), points) {
            if sol.rms_px.is_finite() && best.as_ref().is_none_or(|b| sol.rms_px < b.1) {
                best = Some((f, sol.rms_px, sol));
            }
        }
    }
    let Some((f0, _, start_pose)) = best else {
        return Err(Error::Calibration(format!(
            "no focal length between 20 and 160 degrees of field of view gives a pose for {name}'s clicks; check the clicked names"
        )));
    };
    // Parameters: log focal, rvec, tvec (log keeps the focal length positive).
    let residual = |x: &[f64], out: &mut Vec<f64>| {
        let mut c = camera_with(x[0].exp());
        c.rvec = Vector3::new(x[1], x[2], x[3]);
        c.tvec = Vector3::new(x[4], x[5], x[6]);
        push_pixel_residuals(&c, points, out);
    };
    let start: Vec<f64> = std::iter::once(f0.ln()).chain(start_pose.rvec).chain(start_pose.tvec).collect();
    let sol = lsq::minimize(&start, residual, 500);
    let mut start_cost = Vec::new();
    residual(&start, &mut start_cost);
    let start_cost: f64 = start_cost.iter().map(|r| r * r).sum();
    let params = if sol.cost.is_finite() && sol.cost <= start_cost { sol.params } else { start };
    let focal = params[0].exp();
    if !(focal.is_finite() && focal > 1.0) {
        return Err(Error::Calibration(format!("the focal length of {name} did not converge")));
    }
    let std = focal_std(&params, &residual, points.len()) * focal;
    // The final pose with this focal length, by the same solver a fixed-intrinsics view uses.
    let camera = camera_with(focal);
    let pose = solve_pose(&camera, points)?;
    let mut solved = camera;
    solved.rvec = Vector3::from(pose.rvec);
    solved.tvec = Vector3::from(pose.tvec);
    let hfov_deg = 2.0 * (w / 2.0 / focal).atan().to_degrees();
    Ok((solved, FocalEstimate { focal_px: focal, focal_std_px: std, hfov_deg, pose }))
}

/// One standard deviation of the first parameter (log focal) from the Gauss–Newton covariance
/// σ²·(JᵀJ)⁻¹ with σ² the residual variance; infinite when JᵀJ is singular or nothing is left
/// over to estimate σ.
fn focal_std(params: &[f64], residual: &dyn Fn(&[f64], &mut Vec<f64>), n_points: usize) -> f64 {
    let mut r0 = Vec::new();
    residual(params, &mut r0);
    let dof = r0.len() as f64 - params.len() as f64;
    if dof <= 0.0 || r0.len() != 2 * n_points || r0.iter().any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    let Some(jac) = lsq::numeric_jacobian(residual, params, &vec![1e-6; params.len()], r0.len()) else {
        return f64::INFINITY;
    };
    let sigma2 = r0.iter().map(|v| v * v).sum::<f64>() / dof;
    match (jac.transpose() * &jac).try_inverse() {
        Some(cov) if cov[(0, 0)].is_finite() && cov[(0, 0)] >= 0.0 => (sigma2 * cov[(0, 0)]).sqrt(),
        _ => f64::INFINITY,
    }
}
