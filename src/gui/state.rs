//! The user's interface preferences, persisted between sessions in one `#[serde(default)]` struct
//! (`state.json` in the config folder: `$AVIARY_CONFIG_DIR`, else `$XDG_CONFIG_HOME/aviary`, else
//! `~/.config/aviary`). Resources (textures, the worker, the open project) live outside it.

use crate::io::{parse_json, read_text, write_atomic};
use crate::Result;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the left panel edits and what a click in a camera view does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Mode {
    /// Cameras, sources and frame offsets; clicks in a view only pan and focus.
    #[default]
    Project,
    /// Click landmarks (global names shared by every view).
    Landmarks,
    /// Click known 3D points, solve and refine camera poses, chessboard intrinsics.
    Calibration,
    /// The engine's matches of two cameras in the current frame, live with the parameters.
    Matches,
    /// Run the engine, open past runs, view trajectories in 3D, review ID switches.
    Tracks,
    /// Draw bird boxes on sampled frames and export them as a YOLO training set.
    Annotate,
}

/// How many recent projects are remembered.
pub const RECENT_LIMIT: usize = 10;

/// Persisted preferences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct State {
    /// Most recent first.
    pub recent_projects: Vec<PathBuf>,
    pub mode: Mode,
    pub show_landmarks: bool,
    pub show_detections: bool,
    /// Detections below this confidence are not drawn (0–1).
    pub min_detection_confidence: f32,
    /// Reprojected enclosure wireframe on calibrated views.
    pub show_wireframe: bool,
    /// PnP residual vectors (observed → projected) in calibration mode.
    pub show_residuals: bool,
    /// Residual vectors are drawn this many times longer than they are (they are often a few pixels).
    pub residual_scale: f32,
    /// A magnifier next to the cursor when placing points.
    pub loupe: bool,
    /// Loupe magnification: screen points per image pixel.
    pub loupe_points_per_px: f32,
    /// After placing or skipping a point, select the next name not yet handled in that view.
    pub advance_after_place: bool,
    pub show_params: bool,
    /// Decoded frames kept in memory, MiB (a 1080p frame is about 8 MiB).
    pub frame_cache_mib: usize,
    /// Frames decoded ahead of the current one, per camera.
    pub read_ahead_frames: usize,
    /// Seconds after the last edit before the recovery copy is written.
    pub autosave_secs: f32,
    /// Voronoi overlay per camera name (off when absent).
    pub voronoi: BTreeMap<String, bool>,
    /// Fill the Voronoi cells with translucent colours.
    pub voronoi_fill: bool,
    /// Frames of trajectory trail drawn behind the current frame (3D view and camera views).
    pub trail_frames: usize,
    /// Frames per camera the annotation sampler spreads over the video.
    pub annotate_sample_per_camera: usize,
    /// Show a camera's seeking proxy (PROJECT/proxies, `aviary proxy`) instead of its video
    /// when it has a ready one: seeks cost a fifth. The pipeline always reads the originals.
    pub seek_in_proxies: bool,
}

impl Default for State {
    fn default() -> Self {
        Self {
            recent_projects: Vec::new(),
            mode: Mode::Project,
            show_landmarks: true,
            show_detections: true,
            min_detection_confidence: 0.25,
            show_wireframe: true,
            show_residuals: true,
            residual_scale: 10.0,
            loupe: true,
            loupe_points_per_px: 4.0,
            advance_after_place: true,
            show_params: false,
            frame_cache_mib: 1024,
            read_ahead_frames: 6,
            autosave_secs: 3.0,
            voronoi: BTreeMap::new(),
            voronoi_fill: false,
            trail_frames: 60,
            annotate_sample_per_camera: 40,
            seek_in_proxies: true,
        }
    }
}

impl State {
    /// Moves `path` to the front of the recent projects.
    pub fn remember_project(&mut self, path: &Path) {
        let path = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        self.recent_projects.retain(|p| p != &path);
        self.recent_projects.insert(0, path);
        self.recent_projects.truncate(RECENT_LIMIT);
    }

    /// Reads `dir/state.json`; a missing file gives the defaults.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join("state.json");
        if !path.exists() {
            return Ok(Self::default());
        }
        parse_json(&path, &read_text(&path)?)
    }

    /// Writes `dir/state.json` atomically.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("plain struct serialises");
        write_atomic(&dir.join("state.json"), text.as_bytes())
    }
}

/// The folder holding the persisted preferences.
pub fn default_config_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("AVIARY_CONFIG_DIR") {
        return Some(PathBuf::from(dir));
    }
    if let Some(dir) = std::env::var_os("XDG_CONFIG_HOME").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(dir).join("aviary"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config/aviary"))
}
