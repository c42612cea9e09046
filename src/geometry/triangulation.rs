//! N-view triangulation: linear DLT on undistorted normalised coordinates, optional refinement of
//! the reprojection error, per-view residuals, and rejection of views that disagree.

use super::camera::Camera;
use super::lsq;
use crate::config::TriangulationConfig;
use nalgebra::{DMatrix, Point2, Point3};
use serde::Serialize;

/// One camera's observation of a point.
#[derive(Debug, Clone, Copy)]
pub struct ViewObservation<'a> {
    pub camera: &'a Camera,
    /// Index of the camera in the caller's list; reported back in the result.
    pub camera_index: usize,
    /// Observed (distorted) pixel.
    pub pixel: Point2<f64>,
}

/// A triangulated point with its per-view agreement.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Triangulated {
    pub point_in_world: [f64; 3],
    /// Camera indices used for the final estimate.
    pub used_views: Vec<usize>,
    /// Reprojection residual of each used view, pixels (same order as `used_views`).
    pub residuals_px: Vec<f64>,
    /// Camera indices dropped because they disagreed with the others.
    pub rejected_views: Vec<usize>,
    /// Mean reprojection residual over the used views, pixels.
    pub mean_residual_px: f64,
}

/// A view with what every step needs of it computed once: its undistorted normalised
/// coordinates and its camera's rotation (a consensus triangulation looks at each view once per
/// pair and a refinement projects through it at every iteration).
#[derive(Clone, Copy)]
struct Prepared<'a> {
    view: ViewObservation<'a>,
    normalized: nalgebra::Vector2<f64>,
    rotation: nalgebra::Matrix3<f64>,
}

fn prepare<'a>(views: &[ViewObservation<'a>]) -> Vec<Prepared<'a>> {
    views
        .iter()
        .map(|v| Prepared {
            view: *v,
            normalized: v.camera.normalized_from_pixel(&v.pixel),
            rotation: v.camera.camera_from_world_rotation(),
        })
        .collect()
}

/// Linear triangulation (DLT) of normalised, undistorted observations. Returns `None` when the
/// system is degenerate or the point lands at infinity.
pub fn dlt(views: &[ViewObservation<'_>]) -> Option<Point3<f64>> {
    dlt_prepared(&prepare(views))
}

fn dlt_prepared(views: &[Prepared<'_>]) -> Option<Point3<f64>> {
    if views.len() < 2 {
        return None;
    }
    let mut a = DMatrix::<f64>::zeros(2 * views.len(), 4);
    for (i, v) in views.iter().enumerate() {
        let xn = v.normalized;
        let r = v.rotation;
        let t = v.view.camera.tvec;
        let row = |k: usize| [r[(k, 0)], r[(k, 1)], r[(k, 2)], t[k]];
        let (p1, p2, p3) = (row(0), row(1), row(2));
        for c in 0..4 {
            a[(2 * i, c)] = xn.x * p3[c] - p1[c];
            a[(2 * i + 1, c)] = xn.y * p3[c] - p2[c];
        }
    }
    // Normalise rows so each view weighs alike.
    for mut row in a.row_iter_mut() {
        let n = row.norm();
        if n > 0.0 {
            row /= n;
        }
    }
    let svd = (a.transpose() * &a).symmetric_eigen();
    let (imin, _) = svd.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    let x = svd.eigenvectors.column(imin);
    if x[3].abs() < 1e-12 {
        return None;
    }
    let p = Point3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3]);
    p.coords.iter().all(|v| v.is_finite()).then_some(p)
}

fn residuals(views: &[Prepared<'_>], p: &Point3<f64>) -> Vec<f64> {
    views
        .iter()
        .map(|v| match v.view.camera.project_rotated(&v.rotation, p) {
            Some(q) => (q - v.view.pixel).norm(),
            None => f64::INFINITY,
        })
        .collect()
}

fn refine(views: &[Prepared<'_>], start: Point3<f64>) -> Point3<f64> {
    let sol = lsq::minimize(
        start.coords.as_slice(),
        |p, out| {
            let p = Point3::new(p[0], p[1], p[2]);
            for v in views {
                let pc = v.rotation * p.coords + v.view.camera.tvec;
                let q = if pc.z > 1e-9 {
                    v.view.camera.pixel_from_normalized(&nalgebra::Vector2::new(pc.x / pc.z, pc.y / pc.z))
                } else {
                    Point2::new(f64::NAN, f64::NAN)
                };
                out.push(q.x - v.view.pixel.x);
                out.push(q.y - v.view.pixel.y);
            }
        },
        50,
    );
    let refined = Point3::new(sol.params[0], sol.params[1], sol.params[2]);
    let before: f64 = residuals(views, &start).iter().map(|r| r * r).sum();
    if sol.cost.is_finite() && sol.cost <= before {
        refined
    } else {
        start
    }
}

/// Covariance of a point triangulated from `views` when each view's pixel has an error of
/// `std_px` per axis: the inverse of Σ Jᵢᵀ Jᵢ / σ² over the views' 2×3 projection Jacobians at `p`
/// (central differences, 0.1 mm). Two views at a narrow angle give a covariance elongated along
/// the rays. `None` when a view cannot project `p` or the information is singular.
pub fn point_covariance(views: &[ViewObservation<'_>], p: &Point3<f64>, std_px: f64) -> Option<nalgebra::Matrix3<f64>> {
    let mut info = nalgebra::Matrix3::<f64>::zeros();
    for v in views {
        let jac = v.camera.projection_jacobian(p)?;
        info += jac.transpose() * jac / (std_px * std_px);
    }
    let cov = info.try_inverse()?;
    cov.iter().all(|x| x.is_finite()).then_some((cov + cov.transpose()) * 0.5)
}

/// Largest angle between any two views' rays to `p`, degrees.
fn max_ray_angle_deg(views: &[ViewObservation<'_>], p: &Point3<f64>) -> f64 {
    let dirs: Vec<_> = views.iter().map(|v| (p - v.camera.centre_in_world()).normalize()).collect();
    let mut best = 0.0f64;
    for i in 0..dirs.len() {
        for j in i + 1..dirs.len() {
            best = best.max(dirs[i].dot(&dirs[j]).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    best
}

/// Triangulates from the largest set of views that agree: every pair of views is triangulated
/// (linear), the views within `config.max_view_residual_px` of each pair's point are counted, and
/// the pair with the most such views (then the smallest summed residual) decides which views are
/// used; the point is then estimated from those views, as [`triangulate`] does. Unlike
/// [`triangulate`], which drops the worst view of an all-view estimate one at a time, two views of
/// one bird and two of a neighbour cannot pull the estimate between them, and a result whose
/// worst used view still exceeds the residual limit (two views that do not meet) is `None`.
pub fn triangulate_consensus(views: &[ViewObservation<'_>], config: &TriangulationConfig) -> Option<Triangulated> {
    if views.len() <= 2 {
        return triangulate(views, config).filter(|t| t.residuals_px.iter().all(|r| *r <= config.max_view_residual_px));
    }
    let views = prepare(views);
    let mut best: Option<(usize, f64, Vec<usize>)> = None;
    for i in 0..views.len() {
        for j in i + 1..views.len() {
            let Some(p) = dlt_prepared(&[views[i], views[j]]) else { continue };
            let res = residuals(&views, &p);
            if res[i] > config.max_view_residual_px || res[j] > config.max_view_residual_px {
                continue;
            }
            let inliers: Vec<usize> = (0..views.len()).filter(|&k| res[k] <= config.max_view_residual_px).collect();
            let sum: f64 = inliers.iter().map(|&k| res[k]).sum();
            let better = match &best {
                None => true,
                Some((n, s, _)) => inliers.len() > *n || (inliers.len() == *n && sum < *s),
            };
            if better {
                best = Some((inliers.len(), sum, inliers));
            }
        }
    }
    let (_, _, inliers) = best?;
    let chosen: Vec<Prepared<'_>> = inliers.iter().map(|&k| views[k]).collect();
    let mut tri = triangulate_prepared(chosen, config)?;
    if tri.residuals_px.iter().any(|r| *r > config.max_view_residual_px) {
        return None;
    }
    let outside = (0..views.len()).filter(|k| !inliers.contains(k)).map(|k| views[k].view.camera_index);
    tri.rejected_views.splice(0..0, outside);
    Some(tri)
}

/// Triangulates from 2..N views. While the worst view's residual exceeds
/// `config.max_view_residual_px` and more than two views remain, that view is dropped and the
/// point re-estimated. Returns `None` when fewer than two usable views remain, the point lies
/// behind a camera, or the rays are nearly parallel.
pub fn triangulate(views: &[ViewObservation<'_>], config: &TriangulationConfig) -> Option<Triangulated> {
    triangulate_prepared(prepare(views), config)
}

fn triangulate_prepared(mut active: Vec<Prepared<'_>>, config: &TriangulationConfig) -> Option<Triangulated> {
    let mut rejected = Vec::new();
    loop {
        let mut p = dlt_prepared(&active)?;
        if config.refine {
            p = refine(&active, p);
        }
        let res = residuals(&active, &p);
        let (worst, worst_res) = res.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, r)| (i, *r))?;
        if worst_res > config.max_view_residual_px && active.len() > 2 {
            rejected.push(active[worst].view.camera_index);
            active.remove(worst);
            continue;
        }
        let used: Vec<ViewObservation<'_>> = active.iter().map(|v| v.view).collect();
        if !worst_res.is_finite() || max_ray_angle_deg(&used, &p) < config.min_ray_angle_deg {
            return None;
        }
        let mean = res.iter().sum::<f64>() / res.len() as f64;
        return Some(Triangulated {
            point_in_world: [p.x, p.y, p.z],
            used_views: used.iter().map(|v| v.camera_index).collect(),
            residuals_px: res,
            rejected_views: rejected,
            mean_residual_px: mean,
        });
    }
}
