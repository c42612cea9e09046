//! 3D multi-bird tracking: reconstruction-then-tracking, as in the paper's step 8, made robust.
//!
//! Per frame the tracker receives every detection box ([`BoxObservation`]), the triangulated birds
//! of the per-frame cross-view association ([`BirdObservation3d`]) and the boxes that could be
//! seen in one camera only ([`SingleViewObservation`], kept as 2D evidence). With
//! `tracking.claim_boxes` (the default) live tracks first claim, camera by camera, the boxes
//! their predictions project onto (a global assignment on the reprojection distance) and are
//! triangulated from what they claimed; boxes around several tracks' predictions (merged boxes)
//! update none; only birds made of unclaimed boxes go on to the steps below. Each
//! bird has a constant-acceleration Kalman filter ([`kalman`]); predictions and observations are
//! gated by Mahalanobis distance and paired by a global minimum-cost assignment ([`assignment`]),
//! 3D points first, then each camera's single-view pixels for the tracks still unmatched, scored
//! by the reprojection distance of the prediction in that camera. Tracks are tentative until
//! confirmed, coast through short occlusions and end after a few misses ([`tracker`]); offline,
//! fragments are linked across gaps by a global assignment over fragment ends ([`gap_closing`]),
//! each finished trajectory is smoothed with the observations on both sides of every frame
//! ([`smoothing`]), and frames where identities may have been swapped are listed worst first
//! ([`switches`]).
//! [`output`] writes and reads `trajectories.csv` and `id_switch_candidates.csv`.
//!
//! Memory: the online tracker holds only live tracks and, of each, its last frames
//! (`tracking.memory_tail_frames`); older points wait on disk ([`spill`]) for the finish, which
//! reads one trajectory back at a time.

pub mod assignment;
pub mod bands;
pub mod corrections;
pub mod encounters;
pub mod gap_closing;
pub mod imm;
pub mod kalman;
pub mod output;
pub mod smoothing;
pub mod spill;
pub mod switches;
pub mod tracker;
pub mod vote;

pub use output::{read_trajectories, TrajectoryRow};
pub use switches::{IdSwitchCandidate, SwitchKind};
pub use tracker::{FrameClaims, Tracker, TrackingResult, TrackingSummary};

use crate::geometry::Camera;
use nalgebra::{Matrix3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Which detection box an observation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct BoxRef {
    /// Index of the camera in the project's camera list.
    pub camera_index: usize,
    /// Index of the box among that camera's detections in this frame.
    pub box_index: usize,
}

/// A bird triangulated from two or more views.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BirdObservation3d {
    /// Position in the world, metres.
    pub position_m: Point3<f64>,
    /// Reprojection error in each used view, pixels (same order as `sources`).
    pub reprojection_px: Vec<f64>,
    /// Number of views used.
    pub n_views: usize,
    /// The boxes it was triangulated from.
    pub sources: Vec<BoxRef>,
}

impl BirdObservation3d {
    /// Mean reprojection error over the used views, pixels (`None` without any).
    pub fn mean_reprojection_px(&self) -> Option<f64> {
        (!self.reprojection_px.is_empty())
            .then(|| self.reprojection_px.iter().sum::<f64>() / self.reprojection_px.len() as f64)
    }

    /// Whether every number is finite (anything else is refused before it reaches a filter).
    pub fn is_finite(&self) -> bool {
        self.position_m.coords.iter().all(|v| v.is_finite()) && self.reprojection_px.iter().all(|v| v.is_finite())
    }
}

/// A bird seen in one camera only: 2D evidence for a track, never the start of one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SingleViewObservation {
    pub source: BoxRef,
    /// The box centre (distorted image), pixels.
    pub pixel: Point2<f64>,
    /// The ray through the pixel: camera centre in the world, metres.
    pub ray_origin_m: Point3<f64>,
    /// Unit direction of the ray in the world.
    pub ray_direction: Vector3<f64>,
}

impl SingleViewObservation {
    /// The observation of `pixel` in `camera` (which must be camera `source.camera_index`).
    pub fn new(camera: &Camera, source: BoxRef, pixel: Point2<f64>) -> Self {
        let (origin, direction) = camera.ray_in_world(&pixel);
        Self { source, pixel, ray_origin_m: origin, ray_direction: direction }
    }

    pub fn is_finite(&self) -> bool {
        self.pixel.coords.iter().all(|v| v.is_finite())
            && self.ray_origin_m.coords.iter().all(|v| v.is_finite())
            && self.ray_direction.iter().all(|v| v.is_finite())
    }
}

/// One detection box of a frame as the tracker sees it: its centre and size in one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxObservation {
    pub source: BoxRef,
    /// The box centre (distorted image), pixels.
    pub pixel: Point2<f64>,
    /// The box's shorter side, pixels.
    pub min_side_px: f64,
    /// The box's corners (xmin, ymin) and (xmax, ymax), pixels.
    pub min_px: Point2<f64>,
    pub max_px: Point2<f64>,
}

impl BoxObservation {
    /// Whether `pixel` lies inside the box.
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= self.min_px.x && pixel.x <= self.max_px.x && pixel.y >= self.min_px.y && pixel.y <= self.max_px.y
    }
}

impl BoxObservation {
    pub fn is_finite(&self) -> bool {
        self.pixel.coords.iter().all(|v| v.is_finite()) && self.min_side_px.is_finite()
    }
}

/// Everything observed in one (synchronized) frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameObservations {
    pub frame: i64,
    pub birds: Vec<BirdObservation3d>,
    pub single_view: Vec<SingleViewObservation>,
    /// Every detection box of the frame, in every camera. When present (and
    /// `tracking.claim_boxes` is on), live tracks first claim the boxes their predictions
    /// project onto, camera by camera, and are triangulated from them; only the boxes no track
    /// explains go on to `birds` (their per-frame association) to start new tracks.
    #[serde(default)]
    pub boxes: Vec<BoxObservation>,
}

/// How a trajectory point was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointSource {
    /// Updated with a triangulated position.
    Triangulated,
    /// Updated with single-view pixels only.
    SingleView,
    /// Predicted through a missed frame.
    Coasted,
    /// Interpolated across a gap closed offline.
    Bridged,
}

/// One frame of a track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    pub frame: i64,
    pub position_m: Point3<f64>,
    pub velocity_m_per_s: Vector3<f64>,
    /// Views behind this point: the triangulation's, the number of single-view pixels used, or 0.
    pub n_views: u32,
    /// Mean reprojection error of the observation used, pixels (`None` when coasted or bridged).
    pub reproj_px: Option<f64>,
    pub source: PointSource,
    /// What updated the track at this frame (empty when coasted or bridged): kept for the
    /// offline smoother ([`smoothing`]), not written.
    #[serde(skip)]
    pub observed: Vec<Observed>,
}

/// An observation a track took at one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Observed {
    /// A triangulated position, metres, with its measurement covariance, m².
    Point { position: Point3<f64>, covariance: Matrix3<f64> },
    /// One camera's pixel (a single-view update).
    Pixel { camera_index: usize, pixel: Point2<f64> },
}

/// One bird's final trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// 1-based, in order of first frame.
    pub track_id: u64,
    /// Consecutive frames, first to last.
    pub points: Vec<TrackPoint>,
}

/// The point of `frame` in points sorted by frame.
pub fn point_at(points: &[TrackPoint], frame: i64) -> Option<&TrackPoint> {
    index_at(points, frame).map(|i| &points[i])
}

/// The index of the point at `frame` in `points` (sorted by frame), if there is one.
pub fn index_at(points: &[TrackPoint], frame: i64) -> Option<usize> {
    points.binary_search_by_key(&frame, |p| p.frame).ok()
}

impl Trajectory {
    pub fn first_frame(&self) -> i64 {
        self.points.first().map(|p| p.frame).unwrap_or(0)
    }
    pub fn last_frame(&self) -> i64 {
        self.points.last().map(|p| p.frame).unwrap_or(0)
    }
    /// Frames with an observation (triangulated or single-view).
    pub fn hits(&self) -> usize {
        self.points.iter().filter(|p| matches!(p.source, PointSource::Triangulated | PointSource::SingleView)).count()
    }
}

impl Observed {
    /// A triangulated position with `std_m` of error on every axis.
    pub fn point(position: Point3<f64>, std_m: f64) -> Self {
        Observed::Point { position, covariance: Matrix3::identity() * std_m * std_m }
    }
}
