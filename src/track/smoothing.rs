//! Offline smoothing of finished trajectories (a two-filter fixed-interval smoother).
//!
//! The online filter estimates a bird's position at frame k from the observations up to k; once
//! a track is finished, the observations after k are known too. For each trajectory (after gap
//! closing and encounter resolution, so on its final identity) the tracker's own motion model (the
//! perched + constant-acceleration IMM of [`ImmFilter`]) runs once forwards over the observations
//! the track took and once backwards in time (the model is time-symmetric: reversing time flips
//! the sign of the velocity and keeps position and acceleration). At every frame the forward
//! estimate after that frame's observation and the backward prediction before it (the later
//! observations only) are two independent Gaussian estimates of the same state; their product
//! (information-weighted fusion) is the smoothed estimate. A perched bird's position then
//! averages every box of its stay instead of the last few, and in flight the lag of a one-sided
//! filter goes away. Frames without an observation (coasted or bridged) get the fusion of the two
//! predictions, which replaces the straight-line interpolation of bridged gaps.
//!
//! Only positions and velocities of the written rows change; the frames, the views, the
//! reprojection errors and the point sources stay as the tracker recorded them. Rows made
//! without the observations (trajectories read back from CSV, stitched chunks) are left alone.

use super::imm::{ImmFilter, ModeModels};
use super::kalman::{Covariance, State};
use super::{Observed, Trajectory};
use crate::config::TrackingConfig;
use crate::geometry::Camera;

/// The moment-matched estimate (state, covariance) at each point, or `None` where there is none
/// (the backward pass has no prediction at the last point).
type Estimates = Vec<Option<(State, Covariance)>>;

/// Runs one filter along `order` (indices into the trajectory's points): returns, per point,
/// the estimate after its observations (`after = true`) or the prediction before them.
fn run_filter(
    t: &Trajectory,
    order: &[usize],
    after: bool,
    cfg: &TrackingConfig,
    models: &ModeModels,
    cameras: &[Camera],
) -> Estimates {
    let decay = (-models.dt_secs() / cfg.coast_acceleration_decay_secs).exp();
    let mut out: Estimates = vec![None; t.points.len()];
    let mut filter: Option<ImmFilter> = None;
    let mut last_3d = false;
    for &i in order {
        let p = &t.points[i];
        if let Some(f) = filter.as_mut() {
            if !last_3d {
                f.damp_acceleration(decay);
            }
            f.predict(models);
            if !after {
                out[i] = Some((f.combined().state, f.combined().covariance));
            }
        }
        last_3d = false;
        for obs in &p.observed {
            match (obs, filter.as_mut()) {
                (Observed::Point { position, .. }, None) => {
                    filter = Some(ImmFilter::new(
                        position,
                        cfg.position_std_m,
                        cfg.initial_velocity_std_m_per_s,
                        cfg.initial_acceleration_std_m_per_s2,
                        models,
                    ));
                    last_3d = true;
                }
                (Observed::Point { position, covariance }, Some(f)) => last_3d |= f.update_3d_cov(position, covariance),
                (Observed::Pixel { camera_index, pixel }, Some(f)) => {
                    if let Some(camera) = cameras.get(*camera_index) {
                        f.update_pixel(camera, pixel, cfg.pixel_std_px);
                    }
                }
                // A single-view pixel cannot start a filter (depth unknown): wait for a point.
                (Observed::Pixel { .. }, None) => {}
            }
        }
        if after {
            out[i] = filter.as_ref().map(|f| (f.combined().state, f.combined().covariance));
        }
    }
    out
}

/// Product of two Gaussian estimates of one state: `None` when either information matrix is
/// singular (the caller keeps the forward estimate).
fn fuse(a: &(State, Covariance), b: &(State, Covariance)) -> Option<State> {
    let ia = a.1.try_inverse()?;
    let ib = b.1.try_inverse()?;
    let cov = (ia + ib).try_inverse()?;
    let x = cov * (ia * a.0 + ib * b.0);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Smooths one trajectory in place (positions and velocities); does nothing when its points
/// carry no observations.
pub fn smooth_trajectory(t: &mut Trajectory, cfg: &TrackingConfig, models: &ModeModels, cameras: &[Camera]) {
    let n = t.points.len();
    if n < 2 || t.points.iter().all(|p| p.observed.is_empty()) {
        return;
    }
    let forward_order: Vec<usize> = (0..n).collect();
    let backward_order: Vec<usize> = (0..n).rev().collect();
    let forward = run_filter(t, &forward_order, true, cfg, models, cameras);
    let backward = run_filter(t, &backward_order, false, cfg, models, cameras);
    // Reversed time: velocity changes sign, position and acceleration do not.
    let mut flip = Covariance::identity();
    for k in 3..6 {
        flip[(k, k)] = -1.0;
    }
    for (i, p) in t.points.iter_mut().enumerate() {
        let smoothed = match (&forward[i], &backward[i]) {
            (Some(f), Some(b)) => fuse(f, &(flip * b.0, flip * b.1 * flip)).or(Some(f.0)),
            (Some(f), None) => Some(f.0),
            (None, Some(b)) => Some(flip * b.0),
            (None, None) => None,
        };
        if let Some(x) = smoothed {
            p.position_m = nalgebra::Point3::new(x[0], x[1], x[2]);
            p.velocity_m_per_s = nalgebra::Vector3::new(x[3], x[4], x[5]);
        }
    }
}

/// Smooths every trajectory with the tracker's motion model (see the module notes).
pub fn smooth_trajectories(trajectories: &mut [Trajectory], cfg: &TrackingConfig, fps: f64, cameras: &[Camera]) {
    let models = ModeModels::from_config(cfg, fps, cfg.jerk_psd_m2_per_s5);
    for t in trajectories {
        smooth_trajectory(t, cfg, &models, cameras);
    }
}
