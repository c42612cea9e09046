//! Multi-camera refinement: bundle adjustment of every camera's pose (and optionally its focal
//! length and principal point) together with the positions of landmarks seen in several views.
//! Known 3D points (calibration points) stay fixed and anchor the world frame. Solved by
//! Levenberg–Marquardt (`levenberg-marquardt` crate).

use crate::config::{CalibrationConfig, TriangulationConfig};
use crate::geometry::{lsq, triangulate, Camera, ViewObservation};
use crate::{Error, Result};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use serde::Serialize;
use std::collections::BTreeMap;

/// One clicked pixel of a named point in one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub camera_index: usize,
    pub name: String,
    pub pixel: Point2<f64>,
}

/// Per-observation residual after adjustment.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ObservationResidual {
    pub camera: String,
    pub name: String,
    pub error_before_px: f64,
    pub error_after_px: f64,
}

/// What the adjustment did.
#[derive(Debug, Clone, Serialize)]
pub struct BundleReport {
    pub rms_before_px: f64,
    pub rms_after_px: f64,
    pub per_camera_rms_after_px: BTreeMap<String, f64>,
    pub residuals: Vec<ObservationResidual>,
    /// Landmarks whose positions were estimated (seen in ≥ 2 views).
    pub estimated_points: BTreeMap<String, [f64; 3]>,
    /// Observations left out: a name seen in one view only with no known position.
    pub unused: Vec<String>,
    pub evaluations: usize,
}

const POSE: usize = 6;
const INTR: usize = 4;

fn project(cam: &Camera, p: &Point3<f64>) -> Point2<f64> {
    let pc = cam.point_in_camera(p);
    if pc.z <= 1e-9 {
        return Point2::new(f64::NAN, f64::NAN);
    }
    cam.pixel_from_normalized(&Vector2::new(pc.x / pc.z, pc.y / pc.z))
}

/// Adjusts `cameras` in place. `known` are fixed world points by name; other names observed in
/// two or more views are estimated.
pub fn adjust(
    cameras: &mut [Camera],
    known: &BTreeMap<String, Point3<f64>>,
    observations: &[Observation],
    config: &CalibrationConfig,
) -> Result<BundleReport> {
    if cameras.is_empty() {
        return Err(Error::Calibration("no cameras to adjust".into()));
    }
    for c in cameras.iter() {
        c.validate().map_err(|(f, m)| Error::Calibration(format!("camera '{}' {f} {m}", c.name)))?;
    }
    // Which unknown names have enough views, and their initial positions.
    let mut views_by_name: BTreeMap<&str, Vec<&Observation>> = BTreeMap::new();
    for o in observations {
        if o.camera_index >= cameras.len() {
            return Err(Error::Calibration(format!(
                "observation of '{}' names camera {} of {}",
                o.name,
                o.camera_index,
                cameras.len()
            )));
        }
        views_by_name.entry(o.name.as_str()).or_default().push(o);
    }
    let tri_cfg = TriangulationConfig { max_view_residual_px: f64::INFINITY, ..TriangulationConfig::default() };
    let mut unknown: Vec<(String, Point3<f64>)> = Vec::new();
    let mut unused = Vec::new();
    for (name, obs) in &views_by_name {
        if known.contains_key(*name) {
            continue;
        }
        let views: Vec<ViewObservation<'_>> = obs
            .iter()
            .map(|o| ViewObservation { camera: &cameras[o.camera_index], camera_index: o.camera_index, pixel: o.pixel })
            .collect();
        match (views.len() >= 2).then(|| triangulate(&views, &tri_cfg)).flatten() {
            Some(t) => unknown.push((name.to_string(), Point3::from(t.point_in_world))),
            None => unused.push(name.to_string()),
        }
    }
    let unknown_index: BTreeMap<&str, usize> = unknown.iter().enumerate().map(|(i, (n, _))| (n.as_str(), i)).collect();
    let used: Vec<&Observation> = observations
        .iter()
        .filter(|o| known.contains_key(&o.name) || unknown_index.contains_key(o.name.as_str()))
        .collect();
    let anchors = used.iter().filter(|o| known.contains_key(&o.name)).count();
    if anchors < 3 {
        return Err(Error::Calibration(format!(
            "bundle adjustment needs clicked known points to fix the world frame; only {anchors} observation(s) of known points"
        )));
    }

    let per_cam = POSE + if config.refine_intrinsics { INTR } else { 0 };
    let n_cam = cameras.len();
    let mut x0 = Vec::with_capacity(n_cam * per_cam + unknown.len() * 3);
    for c in cameras.iter() {
        x0.extend(c.rvec.iter().chain(c.tvec.iter()));
        if config.refine_intrinsics {
            x0.extend([c.k[(0, 0)], c.k[(1, 1)], c.k[(0, 2)], c.k[(1, 2)]]);
        }
    }
    for (_, p) in &unknown {
        x0.extend(p.coords.iter());
    }
    let base: Vec<Camera> = cameras.to_vec();
    let refine_intrinsics = config.refine_intrinsics;
    let unpack = |x: &[f64]| -> Vec<Camera> {
        base.iter()
            .enumerate()
            .map(|(i, c)| {
                let o = i * per_cam;
                let mut c = c.clone();
                c.rvec = Vector3::new(x[o], x[o + 1], x[o + 2]);
                c.tvec = Vector3::new(x[o + 3], x[o + 4], x[o + 5]);
                if refine_intrinsics {
                    c.k[(0, 0)] = x[o + 6];
                    c.k[(1, 1)] = x[o + 7];
                    c.k[(0, 2)] = x[o + 8];
                    c.k[(1, 2)] = x[o + 9];
                }
                c
            })
            .collect()
    };
    let point_of = |x: &[f64], name: &str| -> Point3<f64> {
        match known.get(name) {
            Some(p) => *p,
            None => {
                let o = n_cam * per_cam + unknown_index[name] * 3;
                Point3::new(x[o], x[o + 1], x[o + 2])
            }
        }
    };
    let errors = |x: &[f64]| -> Vec<f64> {
        let cams = unpack(x);
        used.iter().map(|o| (project(&cams[o.camera_index], &point_of(x, &o.name)) - o.pixel).norm()).collect()
    };
    let before = errors(&x0);
    let rms = |e: &[f64]| (e.iter().map(|v| v * v).sum::<f64>() / e.len().max(1) as f64).sqrt();

    let sol = lsq::minimize(
        &x0,
        |x, out| {
            let cams = unpack(x);
            for o in &used {
                let q = project(&cams[o.camera_index], &point_of(x, &o.name));
                out.push(q.x - o.pixel.x);
                out.push(q.y - o.pixel.y);
            }
        },
        config.ba_max_iterations,
    );
    let after = errors(&sol.params);
    if !(rms(&after).is_finite() && rms(&after) <= rms(&before)) {
        return Err(Error::Calibration(format!(
            "bundle adjustment did not improve the reprojection error (RMS {:.3} px before, {:.3} px after); check for mislabelled clicks",
            rms(&before),
            rms(&after)
        )));
    }
    let adjusted = unpack(&sol.params);
    let mut per_camera: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    let mut residuals = Vec::new();
    for (i, o) in used.iter().enumerate() {
        let cam = &adjusted[o.camera_index];
        let e = per_camera.entry(cam.name.clone()).or_default();
        e.0 += after[i] * after[i];
        e.1 += 1;
        residuals.push(ObservationResidual {
            camera: cam.name.clone(),
            name: o.name.clone(),
            error_before_px: before[i],
            error_after_px: after[i],
        });
    }
    let estimated_points = unknown
        .iter()
        .map(|(n, _)| {
            let p = point_of(&sol.params, n);
            (n.clone(), [p.x, p.y, p.z])
        })
        .collect();
    cameras.clone_from_slice(&adjusted);
    Ok(BundleReport {
        rms_before_px: rms(&before),
        rms_after_px: rms(&after),
        per_camera_rms_after_px: per_camera.into_iter().map(|(k, (s, n))| (k, (s / n as f64).sqrt())).collect(),
        residuals,
        estimated_points,
        unused,
        evaluations: sol.evaluations,
    })
}
