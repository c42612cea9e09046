//! A calibrated camera: intrinsics `K`, lens distortion (OpenCV's standard model or its fisheye
//! model) and the world-to-camera pose as OpenCV's `rvec`/`tvec`.

use crate::{Error, Result};
use nalgebra::{Matrix2x3, Matrix3, Point2, Point3, Rotation3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Lens distortion model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LensModel {
    /// OpenCV's standard (Brown–Conrady) model: k1, k2, p1, p2[, k3[, k4, k5, k6]].
    #[default]
    Standard,
    /// OpenCV's fisheye (equidistant) model: k1, k2, k3, k4 — for wide GoPro lenses.
    Fisheye,
}

/// A calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Intrinsic matrix.
    pub k: Matrix3<f64>,
    /// Distortion coefficients in OpenCV's order for `model`.
    pub dist: Vec<f64>,
    pub model: LensModel,
    /// World-to-camera rotation as a Rodrigues vector, radians.
    pub rvec: Vector3<f64>,
    /// World-to-camera translation, metres.
    pub tvec: Vector3<f64>,
}

impl Camera {
    /// A camera with the given intrinsics, no distortion, at the world origin.
    pub fn new(name: &str, width: u32, height: u32, k: Matrix3<f64>) -> Self {
        Self {
            name: name.to_string(),
            width,
            height,
            k,
            dist: vec![0.0; 5],
            model: LensModel::Standard,
            rvec: Vector3::zeros(),
            tvec: Vector3::zeros(),
        }
    }

    /// Checks that every number is finite, K is invertible with positive focal lengths, and the
    /// distortion vector has a length the model accepts. `field` prefixes the names in errors.
    pub fn validate(&self) -> std::result::Result<(), (String, String)> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(self.k.as_slice()) {
            return Err(("K".into(), "contains NaN or infinity".into()));
        }
        if !finite(&self.dist) {
            return Err(("dist".into(), "contains NaN or infinity".into()));
        }
        if !finite(self.rvec.as_slice()) || !finite(self.tvec.as_slice()) {
            return Err(("rvec/tvec".into(), "contains NaN or infinity".into()));
        }
        let det = self.k.determinant();
        if det.abs() < 1e-9 || self.k[(0, 0)] <= 0.0 || self.k[(1, 1)] <= 0.0 {
            return Err(("K".into(), format!("is not invertible (det {det:.3e}; fx and fy must be > 0)")));
        }
        if self.k[(2, 0)] != 0.0 || self.k[(2, 1)] != 0.0 || (self.k[(2, 2)] - 1.0).abs() > 1e-12 {
            return Err(("K".into(), "last row must be [0, 0, 1]".into()));
        }
        let ok_len = match self.model {
            LensModel::Standard => matches!(self.dist.len(), 0 | 4 | 5 | 8),
            LensModel::Fisheye => matches!(self.dist.len(), 0 | 4),
        };
        if !ok_len {
            return Err((
                "dist".into(),
                format!(
                    "{} coefficients do not fit the {:?} model (standard: 4, 5 or 8; fisheye: 4)",
                    self.dist.len(),
                    self.model
                ),
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(("width/height".into(), "must be positive".into()));
        }
        Ok(())
    }

    /// The world-to-camera rotation matrix.
    pub fn camera_from_world_rotation(&self) -> Matrix3<f64> {
        rotation_from_rvec(&self.rvec)
    }

    /// The camera centre in world coordinates: `C = -Rᵀ t`.
    pub fn centre_in_world(&self) -> Point3<f64> {
        Point3::from(-(self.camera_from_world_rotation().transpose() * self.tvec))
    }

    /// World point to camera frame.
    pub fn point_in_camera(&self, point_in_world: &Point3<f64>) -> Vector3<f64> {
        self.camera_from_world_rotation() * point_in_world.coords + self.tvec
    }

    /// Projects a world point to distorted pixels; `None` when it is behind the camera.
    pub fn project(&self, point_in_world: &Point3<f64>) -> Option<Point2<f64>> {
        self.project_rotated(&self.camera_from_world_rotation(), point_in_world)
    }

    /// [`Self::project`] with the camera's rotation matrix already built (the same pixels).
    pub fn project_rotated(&self, rotation: &Matrix3<f64>, point_in_world: &Point3<f64>) -> Option<Point2<f64>> {
        let pc = rotation * point_in_world.coords + self.tvec;
        if pc.z <= 1e-9 {
            return None;
        }
        Some(self.pixel_from_normalized(&Vector2::new(pc.x / pc.z, pc.y / pc.z)))
    }

    /// The 2×3 Jacobian of [`Self::project`] at `point_in_world` (central differences of 0.1 mm),
    /// pixels per metre; `None` when a nearby point does not project.
    pub fn projection_jacobian(&self, point_in_world: &Point3<f64>) -> Option<Matrix2x3<f64>> {
        let step = 1e-4;
        let rotation = self.camera_from_world_rotation();
        let mut jac = Matrix2x3::zeros();
        for axis in 0..3 {
            let (mut plus, mut minus) = (*point_in_world, *point_in_world);
            plus[axis] += step;
            minus[axis] -= step;
            let (a, b) = (self.project_rotated(&rotation, &plus)?, self.project_rotated(&rotation, &minus)?);
            jac.set_column(axis, &((a - b) / (2.0 * step)));
        }
        Some(jac)
    }

    /// Applies distortion and K to an ideal normalised image point (x/z, y/z).
    pub fn pixel_from_normalized(&self, xn: &Vector2<f64>) -> Point2<f64> {
        let d = self.distort(xn);
        let k = &self.k;
        Point2::new(k[(0, 0)] * d.x + k[(0, 1)] * d.y + k[(0, 2)], k[(1, 1)] * d.y + k[(1, 2)])
    }

    fn coef(&self, i: usize) -> f64 {
        self.dist.get(i).copied().unwrap_or(0.0)
    }

    /// Distorts an ideal normalised point (the lens's forward model).
    pub fn distort(&self, xn: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (xn.x, xn.y);
        match self.model {
            LensModel::Standard => {
                let (k1, k2, p1, p2, k3) = (self.coef(0), self.coef(1), self.coef(2), self.coef(3), self.coef(4));
                let (k4, k5, k6) = (self.coef(5), self.coef(6), self.coef(7));
                let r2 = x * x + y * y;
                let r4 = r2 * r2;
                let r6 = r4 * r2;
                let radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
                Vector2::new(
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                )
            }
            LensModel::Fisheye => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    return Vector2::new(x, y);
                }
                let theta = r.atan();
                let t2 = theta * theta;
                let theta_d = theta
                    * (1.0
                        + self.coef(0) * t2
                        + self.coef(1) * t2 * t2
                        + self.coef(2) * t2.powi(3)
                        + self.coef(3) * t2.powi(4));
                Vector2::new(x * theta_d / r, y * theta_d / r)
            }
        }
    }

    /// Pixel to ideal normalised coordinates (inverse of K and of the distortion), solved by
    /// Newton iterations on the forward model; accurate to 1e-12 within the image.
    pub fn normalized_from_pixel(&self, pixel: &Point2<f64>) -> Vector2<f64> {
        let k = &self.k;
        let yd = (pixel.y - k[(1, 2)]) / k[(1, 1)];
        let xd = (pixel.x - k[(0, 2)] - k[(0, 1)] * yd) / k[(0, 0)];
        let target = Vector2::new(xd, yd);
        if self.dist.iter().all(|c| *c == 0.0) {
            return target;
        }
        // Start from the radial fixed-point iteration OpenCV uses, then polish with damped Newton
        // steps (a step is halved until the error drops, so it never jumps to a folded branch).
        let mut xn = target;
        for _ in 0..20 {
            let d = self.distort(&xn);
            let r = xn.norm();
            let rd = d.norm();
            if r < 1e-12 || rd < 1e-12 {
                break;
            }
            let next = target * (r / rd);
            if !next.iter().all(|v| v.is_finite()) {
                break;
            }
            xn = next;
        }
        let mut err = (self.distort(&xn) - target).norm();
        for _ in 0..50 {
            if err < 1e-15 {
                break;
            }
            let f = self.distort(&xn) - target;
            let h = 1e-7;
            let j0 =
                (self.distort(&(xn + Vector2::new(h, 0.0))) - self.distort(&(xn - Vector2::new(h, 0.0)))) / (2.0 * h);
            let j1 =
                (self.distort(&(xn + Vector2::new(0.0, h))) - self.distort(&(xn - Vector2::new(0.0, h)))) / (2.0 * h);
            let Some(inv) = nalgebra::Matrix2::from_columns(&[j0, j1]).try_inverse() else {
                break;
            };
            let step = inv * f;
            let mut scale = 1.0;
            let mut improved = false;
            while scale > 1e-4 {
                let candidate = xn - step * scale;
                let e = (self.distort(&candidate) - target).norm();
                if e < err {
                    xn = candidate;
                    err = e;
                    improved = true;
                    break;
                }
                scale *= 0.5;
            }
            if !improved {
                break;
            }
        }
        xn
    }

    /// Undistorts a pixel: the pixel an ideal pinhole camera with the same K would see.
    pub fn undistort_pixel(&self, pixel: &Point2<f64>) -> Point2<f64> {
        let xn = self.normalized_from_pixel(pixel);
        let k = &self.k;
        Point2::new(k[(0, 0)] * xn.x + k[(0, 1)] * xn.y + k[(0, 2)], k[(1, 1)] * xn.y + k[(1, 2)])
    }

    /// The world-space ray through a pixel: (origin, unit direction).
    pub fn ray_in_world(&self, pixel: &Point2<f64>) -> (Point3<f64>, Vector3<f64>) {
        let xn = self.normalized_from_pixel(pixel);
        let dir_cam = Vector3::new(xn.x, xn.y, 1.0).normalize();
        let dir_world = self.camera_from_world_rotation().transpose() * dir_cam;
        (self.centre_in_world(), dir_world)
    }

    /// Whether a pixel lies inside the image.
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= -0.5 && pixel.y >= -0.5 && pixel.x < self.width as f64 - 0.5 && pixel.y < self.height as f64 - 0.5
    }
}

/// Rodrigues vector → rotation matrix.
pub fn rotation_from_rvec(rvec: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::from_scaled_axis(*rvec).into_inner()
}

/// Rotation matrix → Rodrigues vector.
pub fn rvec_from_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    Rotation3::from_matrix_unchecked(*r).scaled_axis()
}

/// Checks a camera and turns a failure into an error naming `path` and the camera's field.
pub fn validate_camera(camera: &Camera, path: &std::path::Path) -> Result<()> {
    camera
        .validate()
        .map_err(|(field, message)| Error::invalid(path, format!("camera '{}' {field}", camera.name), message))
}
