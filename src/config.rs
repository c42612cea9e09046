//! Every engine threshold in one documented place. A project's `project.toml` holds an
//! `[params]` table with these sections; anything left out takes the default documented here.
//! The CLI and the GUI both read and edit this one struct.

use serde::{Deserialize, Serialize};

/// All engine parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EngineConfig {
    pub calibration: CalibrationConfig,
    pub triangulation: TriangulationConfig,
}

/// Chessboard intrinsics, PnP extrinsics and bundle adjustment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// cornerSubPix `winSize`: half the side of the search window, pixels. Default 11 (a 23×23
    /// window), as OpenCV's calibration sample passes `(11, 11)`.
    pub subpix_half_window_px: i32,
    /// cornerSubPix stops after this many iterations (OpenCV sample: 30).
    pub subpix_max_iterations: i32,
    /// cornerSubPix stops when a corner moves less than this, pixels (OpenCV sample: 0.001).
    pub subpix_epsilon_px: f64,
    /// When calibrating from a video, use at most this many frames, spread evenly (more frames
    /// cost calibrateCamera time quadratically without improving a well-spread set).
    pub video_max_frames: usize,
    /// PnP: a point whose reprojection residual exceeds this is flagged in reports, pixels.
    pub pnp_flag_residual_px: f64,
    /// Bundle adjustment: also refine fx, fy, cx, cy of every camera (default: only poses and
    /// landmark positions; intrinsics come from a chessboard).
    pub refine_intrinsics: bool,
    /// Bundle adjustment: iterations of Levenberg–Marquardt at most.
    pub ba_max_iterations: usize,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            subpix_half_window_px: 11,
            subpix_max_iterations: 30,
            subpix_epsilon_px: 0.001,
            video_max_frames: 40,
            pnp_flag_residual_px: 5.0,
            refine_intrinsics: false,
            ba_max_iterations: 200,
        }
    }
}

/// N-view triangulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TriangulationConfig {
    /// Refine the DLT solution by minimising reprojection error (Levenberg–Marquardt).
    pub refine: bool,
    /// A view whose reprojection residual exceeds this is dropped (worst first) while at least
    /// two views remain, pixels. The paper reports 19.8 px mean error; 15 px keeps good views.
    pub max_view_residual_px: f64,
    /// Points whose rays meet at less than this angle are ill-conditioned and rejected, degrees.
    pub min_ray_angle_deg: f64,
}

impl Default for TriangulationConfig {
    fn default() -> Self {
        Self { refine: true, max_view_residual_px: 15.0, min_ray_angle_deg: 1.0 }
    }
}
