//! Where a project's files live, and the layout of a run's output folder.
//!
//! ```text
//! PROJECT/
//!   project.toml               cameras, landmark names, parameters
//!   landmarks.csv              clicked landmarks (camera,name,x_px,y_px,state)
//!   calibration_points.csv     known 3D points (name,x_m,y_m,z_m)
//!   calibration_clicks.csv     their clicked pixels (camera,name,x_px,y_px,state)
//!   calibration.json           the cameras' calibration
//!   detections/<camera>.csv    frame,xmin,ymin,xmax,ymax,confidence
//!   runs/<run-id>/             one run of the engine:
//!     run.toml                 the parameters and frame range it ran with
//!     trajectories.csv         frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px
//!     tracks_2d/<camera>.csv   per-camera 2D tracks
//!     id_switch_candidates.csv frame,track_a,track_b,kind,score,event
//!     summary.json             statistics of the run
//!     frame_stats.csv          keypoints and match fates per frame
//!     corrections.json         the reviewer's identity corrections (the app)
//!     reviewed.json            the review events marked reviewed (the app)
//! ```

use super::ProjectFiles;
use std::path::{Path, PathBuf};

/// Absolute paths of a project's files.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectLayout {
    pub root: PathBuf,
    pub landmarks: PathBuf,
    pub calibration: PathBuf,
    pub calibration_points: PathBuf,
    pub calibration_clicks: PathBuf,
    pub detections_dir: PathBuf,
    pub runs_dir: PathBuf,
}

impl ProjectLayout {
    pub fn new(root: &Path, files: &ProjectFiles) -> Self {
        let j = |p: &str| root.join(p);
        Self {
            root: root.to_path_buf(),
            landmarks: j(&files.landmarks),
            calibration: j(&files.calibration),
            calibration_points: j(&files.calibration_points),
            calibration_clicks: j(&files.calibration_clicks),
            detections_dir: j(&files.detections_dir),
            runs_dir: j(&files.runs_dir),
        }
    }

    pub fn detections(&self, camera: &str) -> PathBuf {
        self.detections_dir.join(format!("{camera}.csv"))
    }

    pub fn run(&self, run_id: &str) -> RunLayout {
        RunLayout::new(&self.runs_dir.join(run_id))
    }
}

/// The files of one run's output folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLayout {
    pub dir: PathBuf,
    pub run_config: PathBuf,
    pub trajectories: PathBuf,
    pub tracks_2d_dir: PathBuf,
    pub id_switch_candidates: PathBuf,
    pub summary: PathBuf,
    /// Keypoints and match fates per frame (`pipeline::FrameStatsRow`).
    pub frame_stats: PathBuf,
}

impl RunLayout {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            run_config: dir.join("run.toml"),
            trajectories: dir.join("trajectories.csv"),
            tracks_2d_dir: dir.join("tracks_2d"),
            id_switch_candidates: dir.join("id_switch_candidates.csv"),
            summary: dir.join("summary.json"),
            frame_stats: dir.join("frame_stats.csv"),
        }
    }

    pub fn tracks_2d(&self, camera: &str) -> PathBuf {
        self.tracks_2d_dir.join(format!("{camera}.csv"))
    }
}
