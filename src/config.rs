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
    pub features: FeatureConfig,
    pub matching: MatchingConfig,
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

/// What SIFT describes inside each detection's mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SiftInput {
    /// The grey image under the mask (default: descriptors see the bird's texture).
    #[default]
    GreyUnderMask,
    /// The paper's code: SIFT runs on the binary mask image itself (silhouette shape only).
    MaskImage,
}

/// Masking (Canny + lateral fill inside each box) and SIFT keypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Canny lower hysteresis threshold (the paper's code: 100).
    pub canny_low: f64,
    /// Canny upper hysteresis threshold (the paper's code: 200).
    pub canny_high: f64,
    pub sift_input: SiftInput,
    /// SIFT runs on a crop around each box padded by this many pixels (context for the
    /// descriptor; keypoints must still lie in the mask). 16 px covers SIFT's smallest octaves.
    pub crop_padding_px: i32,
    /// Keep at most this many keypoints per box, strongest first (0 = no limit).
    pub max_keypoints_per_box: usize,
    /// SIFT contrast threshold (OpenCV default 0.04); lower finds more keypoints on small birds.
    pub sift_contrast_threshold: f64,
    /// SIFT edge threshold (OpenCV default 10).
    pub sift_edge_threshold: f64,
    /// SIFT octave layers (OpenCV default 3).
    pub sift_octave_layers: i32,
    /// SIFT Gaussian sigma of octave 0 (OpenCV default 1.6).
    pub sift_sigma: f64,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            canny_low: 100.0,
            canny_high: 200.0,
            sift_input: SiftInput::GreyUnderMask,
            crop_padding_px: 16,
            max_keypoints_per_box: 0,
            sift_contrast_threshold: 0.04,
            sift_edge_threshold: 10.0,
            sift_octave_layers: 3,
            sift_sigma: 1.6,
        }
    }
}

/// Which point of a match the landmark rule measures from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkReference {
    /// The keypoint's own position (the paper's code).
    #[default]
    Keypoint,
    /// The centre of the keypoint's detection box (the paper's overview).
    BoxCentre,
}

/// Cross-view matching, outlier rejection and clustering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchingConfig {
    /// Lowe's ratio test: keep a match when best / second-best distance < this (Lowe: 0.8).
    pub ratio: f64,
    /// Keep only mutual best matches (the paper's code used crossCheck=True).
    pub cross_check: bool,
    /// The paper's rule: the nearest landmark must agree in both views.
    pub landmark_rule: bool,
    pub landmark_reference: LandmarkReference,
    /// A camera pair needs at least this many landmarks placed in both views for the landmark
    /// rule; with fewer the rule is skipped for the pair and the run reports it.
    pub min_common_landmarks: usize,
    /// Beyond the paper: reject matches whose Sampson distance to the epipolar geometry exceeds
    /// `max_sampson_px` (needs calibrated cameras).
    pub epipolar_rule: bool,
    /// Sampson distance threshold, pixels (first-order distance to the epipolar line pair).
    pub max_sampson_px: f64,
    /// A box pair needs at least this many surviving matches to be a correspondence.
    pub min_votes: usize,
    /// Fast path (no SIFT): box centres are associated across views by landmark cell, epipolar
    /// distance and triangulation consistency.
    pub box_centre_association: bool,
    /// Fast path: largest Sampson distance of two box centres to pair them, pixels (box centres
    /// of one bird differ by part of a body length between views).
    pub centre_max_sampson_px: f64,
}

impl Default for MatchingConfig {
    fn default() -> Self {
        Self {
            ratio: 0.8,
            cross_check: false,
            landmark_rule: true,
            landmark_reference: LandmarkReference::Keypoint,
            min_common_landmarks: 3,
            epipolar_rule: true,
            max_sampson_px: 4.0,
            min_votes: 1,
            box_centre_association: false,
            centre_max_sampson_px: 12.0,
        }
    }
}
