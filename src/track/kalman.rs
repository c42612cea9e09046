//! A constant-acceleration Kalman filter in 3D (state: position, velocity, acceleration — as in
//! the paper), driven by white jerk. Updates take a triangulated position (linear) or a single
//! camera's pixel (extended Kalman update through the camera's projection). Nothing non-finite
//! ever enters the state: such inputs are refused and the state stays as it was.

use crate::geometry::Camera;
use nalgebra::{Matrix2, Matrix3, Point2, Point3, SMatrix, SVector, Vector2, Vector3};

/// State: `[px, py, pz, vx, vy, vz, ax, ay, az]` in metres, m/s, m/s².
pub type State = SVector<f64, 9>;
/// State covariance.
pub type Covariance = SMatrix<f64, 9, 9>;

/// The transition and process noise of one time step.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionModel {
    pub dt_secs: f64,
    transition: Covariance,
    process_noise: Covariance,
}

impl MotionModel {
    /// `jerk_psd` is the power spectral density of the white jerk, m²/s⁵.
    pub fn new(dt_secs: f64, jerk_psd_m2_per_s5: f64) -> Self {
        let dt = dt_secs;
        let mut f = Covariance::identity();
        let mut q = Covariance::zeros();
        let q1 = jerk_psd_m2_per_s5
            * nalgebra::Matrix3::new(
                dt.powi(5) / 20.0,
                dt.powi(4) / 8.0,
                dt.powi(3) / 6.0,
                dt.powi(4) / 8.0,
                dt.powi(3) / 3.0,
                dt.powi(2) / 2.0,
                dt.powi(3) / 6.0,
                dt.powi(2) / 2.0,
                dt,
            );
        for axis in 0..3 {
            f[(axis, 3 + axis)] = dt;
            f[(axis, 6 + axis)] = dt * dt / 2.0;
            f[(3 + axis, 6 + axis)] = dt;
            for i in 0..3 {
                for j in 0..3 {
                    q[(3 * i + axis, 3 * j + axis)] = q1[(i, j)];
                }
            }
        }
        Self { dt_secs, transition: f, process_noise: q }
    }

    /// A perched bird: the position stays, up to a drift of `drift_std_m` per step; velocity and
    /// acceleration are reset to (near) zero every step (σ 0.05 m/s and 0.5 m/s²: a bird shifting
    /// its weight on a perch).
    pub fn stationary(dt_secs: f64, drift_std_m: f64) -> Self {
        let mut f = Covariance::zeros();
        let mut q = Covariance::zeros();
        for axis in 0..3 {
            f[(axis, axis)] = 1.0;
            q[(axis, axis)] = drift_std_m * drift_std_m;
            q[(3 + axis, 3 + axis)] = 0.05f64.powi(2);
            q[(6 + axis, 6 + axis)] = 0.5f64.powi(2);
        }
        Self { dt_secs, transition: f, process_noise: q }
    }
}

/// The gating quantities of one observation against a prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// Squared Mahalanobis distance of the observation.
    pub mahalanobis_sq: f64,
    /// `ln det S` of the innovation covariance; `mahalanobis_sq + ln_det` is the negative log
    /// likelihood up to a constant, the cost the global assignment minimises.
    pub ln_det: f64,
    /// Euclidean size of the residual (metres for 3D, pixels for a single view).
    pub distance: f64,
}

impl Innovation {
    pub fn cost(&self) -> f64 {
        self.mahalanobis_sq + self.ln_det
    }
}

/// A prediction projected into one camera with its innovation covariance `S` (see
/// [`Kalman3d::pixel_gate`]).
#[derive(Debug, Clone)]
pub struct PixelGate {
    pub predicted: Point2<f64>,
    chol: nalgebra::Cholesky<f64, nalgebra::U2>,
    ln_det: f64,
}

impl PixelGate {
    /// Gating quantities of a pixel of the camera (finite pixels only).
    pub fn innovation(&self, pixel: &Point2<f64>) -> Option<Innovation> {
        if !pixel.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        let residual: Vector2<f64> = pixel - self.predicted;
        let d2 = residual.dot(&self.chol.solve(&residual));
        (d2.is_finite() && self.ln_det.is_finite()).then_some(Innovation {
            mahalanobis_sq: d2,
            ln_det: self.ln_det,
            distance: residual.norm(),
        })
    }
}

/// One bird's filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Kalman3d {
    pub state: State,
    pub covariance: Covariance,
}

fn finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

impl Kalman3d {
    /// A filter at rest at `position` with the given per-axis standard deviations.
    pub fn new(position: &Point3<f64>, position_std_m: f64, velocity_std: f64, acceleration_std: f64) -> Self {
        let mut state = State::zeros();
        state.fixed_rows_mut::<3>(0).copy_from(&position.coords);
        let mut covariance = Covariance::zeros();
        for axis in 0..3 {
            covariance[(axis, axis)] = position_std_m.powi(2);
            covariance[(3 + axis, 3 + axis)] = velocity_std.powi(2);
            covariance[(6 + axis, 6 + axis)] = acceleration_std.powi(2);
        }
        Self { state, covariance }
    }

    pub fn position(&self) -> Point3<f64> {
        Point3::from(self.state.fixed_rows::<3>(0).into_owned())
    }

    pub fn velocity(&self) -> Vector3<f64> {
        self.state.fixed_rows::<3>(3).into_owned()
    }

    pub fn acceleration(&self) -> Vector3<f64> {
        self.state.fixed_rows::<3>(6).into_owned()
    }

    /// Position covariance block.
    pub fn position_covariance(&self) -> Matrix3<f64> {
        self.covariance.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// One prediction step.
    pub fn predict(&mut self, model: &MotionModel) {
        let f = &model.transition;
        let state = f * self.state;
        let cov = f * self.covariance * f.transpose() + model.process_noise;
        if finite(&state) && finite(&cov) {
            self.state = state;
            self.covariance = symmetrise(cov);
        }
    }

    /// Scales the acceleration estimate (and its covariance rows and columns) by `factor` — used
    /// while coasting, so an old manoeuvre is not extrapolated indefinitely.
    pub fn damp_acceleration(&mut self, factor: f64) {
        if !(factor.is_finite() && (0.0..=1.0).contains(&factor)) {
            return;
        }
        let mut d = Covariance::identity();
        for axis in 6..9 {
            d[(axis, axis)] = factor;
        }
        self.state = d * self.state;
        self.covariance = symmetrise(d * self.covariance * d);
    }

    /// Gating quantities of a 3D observation; `None` for a non-finite input.
    pub fn innovation_3d(&self, observed: &Point3<f64>, std_m: f64) -> Option<Innovation> {
        self.innovation_3d_cov(observed, &(Matrix3::identity() * std_m * std_m))
    }

    /// As [`Self::innovation_3d`] with a full measurement covariance `r`.
    pub fn innovation_3d_cov(&self, observed: &Point3<f64>, r: &Matrix3<f64>) -> Option<Innovation> {
        if !observed.coords.iter().all(|v| v.is_finite()) || !r.iter().all(|v| v.is_finite()) {
            return None;
        }
        let residual = observed.coords - self.position().coords;
        let s = self.position_covariance() + r;
        let chol = s.cholesky()?;
        let d2 = residual.dot(&chol.solve(&residual));
        let ln_det = s.determinant().ln();
        (d2.is_finite() && ln_det.is_finite()).then_some(Innovation {
            mahalanobis_sq: d2,
            ln_det,
            distance: residual.norm(),
        })
    }

    /// Updates with a triangulated position. Returns false (state unchanged) when the input or
    /// the result is not finite.
    pub fn update_3d(&mut self, observed: &Point3<f64>, std_m: f64) -> bool {
        self.update_3d_cov(observed, &(Matrix3::identity() * std_m * std_m))
    }

    /// As [`Self::update_3d`] with a full measurement covariance `r`.
    pub fn update_3d_cov(&mut self, observed: &Point3<f64>, r: &Matrix3<f64>) -> bool {
        if !observed.coords.iter().all(|v| v.is_finite()) || !r.iter().all(|v| v.is_finite()) {
            return false;
        }
        let mut h = SMatrix::<f64, 3, 9>::zeros();
        for axis in 0..3 {
            h[(axis, axis)] = 1.0;
        }
        let residual = observed.coords - self.position().coords;
        self.linear_update(&h, &residual, r)
    }

    /// Projection of the predicted position in a camera and its 2×3 Jacobian (central
    /// differences, 0.1 mm); `None` behind the camera.
    fn projection(&self, camera: &Camera) -> Option<(Point2<f64>, SMatrix<f64, 2, 3>)> {
        let p = self.position();
        let q = camera.project(&p)?;
        let jac = camera.projection_jacobian(&p)?;
        (q.coords.iter().all(|v| v.is_finite()) && finite(&jac)).then_some((q, jac))
    }

    /// Gating quantities of a single-view pixel: the reprojection distance of the prediction.
    pub fn innovation_pixel(&self, camera: &Camera, pixel: &Point2<f64>, std_px: f64) -> Option<Innovation> {
        if !pixel.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.pixel_gate(camera, std_px)?.innovation(pixel)
    }

    /// The prediction as one camera sees it, for gating many pixels of that camera: its
    /// projection and innovation covariance, computed once ([`PixelGate::innovation`] gives what
    /// [`Self::innovation_pixel`] gives).
    pub fn pixel_gate(&self, camera: &Camera, std_px: f64) -> Option<PixelGate> {
        let (q, jac) = self.projection(camera)?;
        let s = jac * self.position_covariance() * jac.transpose() + Matrix2::identity() * std_px * std_px;
        let chol = s.cholesky()?;
        Some(PixelGate { predicted: q, chol, ln_det: s.determinant().ln() })
    }

    /// Extended Kalman update with one camera's pixel. Returns false (state unchanged) when it
    /// cannot be applied.
    pub fn update_pixel(&mut self, camera: &Camera, pixel: &Point2<f64>, std_px: f64) -> bool {
        if !pixel.coords.iter().all(|v| v.is_finite()) {
            return false;
        }
        let Some((q, jac)) = self.projection(camera) else {
            return false;
        };
        let mut h = SMatrix::<f64, 2, 9>::zeros();
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&jac);
        let residual: Vector2<f64> = pixel - q;
        let r = Matrix2::identity() * std_px * std_px;
        self.linear_update(&h, &residual, &r)
    }

    /// Kalman update in Joseph form (keeps P symmetric positive definite).
    fn linear_update<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, 9>,
        residual: &SVector<f64, M>,
        r: &SMatrix<f64, M, M>,
    ) -> bool {
        let p = &self.covariance;
        let s = h * p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        let k = p * h.transpose() * s_inv;
        let state = self.state + k * residual;
        let i_kh = Covariance::identity() - k * h;
        let cov = i_kh * p * i_kh.transpose() + k * r * k.transpose();
        if !(finite(&state) && finite(&cov)) {
            return false;
        }
        self.state = state;
        self.covariance = symmetrise(cov);
        true
    }
}

fn symmetrise(m: Covariance) -> Covariance {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_a_constant_acceleration_path_and_refuses_nan() {
        let model = MotionModel::new(1.0 / 30.0, 50.0);
        let truth = |t: f64| Point3::new(1.0 + 2.0 * t + 0.5 * t * t, 2.0 - t, 1.0 + 0.25 * t * t);
        let mut kf = Kalman3d::new(&truth(0.0), 0.01, 3.0, 10.0);
        for i in 1..120 {
            kf.predict(&model);
            assert!(kf.update_3d(&truth(i as f64 / 30.0), 0.01));
        }
        let t = 119.0 / 30.0;
        assert!((kf.position() - truth(t)).norm() < 1e-3);
        assert!((kf.velocity() - Vector3::new(2.0 + t, -1.0, 0.5 * t)).norm() < 1e-2);
        let before = kf.clone();
        assert!(!kf.update_3d(&Point3::new(f64::NAN, 0.0, 0.0), 0.01));
        assert!(kf.innovation_3d(&Point3::new(0.0, f64::INFINITY, 0.0), 0.01).is_none());
        assert_eq!(kf, before);
    }
}
