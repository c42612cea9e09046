//! Runs of the engine as the app sees them: the project's past run folders ([`RunEntry`]), one
//! run loaded for viewing ([`LoadedRun`]: trajectories, ID-switch candidates, summary, per-frame
//! statistics, the project's ground truth and the metrics of the corrected trajectories), and
//! the state of a run in progress ([`RunStatus`]). Reading run folders and evaluating are file
//! IO and computation: the app calls [`list_runs`], [`load_run`] and
//! [`CorrectedEvaluationRequest::evaluate`] on its worker thread only.

use crate::pipeline::FrameStatsRow;
use crate::project::layout::RunLayout;
use crate::track::corrections::{
    apply_corrections, corrections_path, evaluate_corrected, load_corrections, Correction,
};
use crate::track::output::{read_switch_candidates, PointRecord, TrajectoryRow};
use crate::track::switches::ReviewEvent;
use crate::track::IdSwitchCandidate;
use crate::Result;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// One run folder of the project.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEntry {
    /// The folder's name (`run-YYYYMMDD-HHMMSS`).
    pub id: String,
    pub dir: PathBuf,
    /// Frame range from its summary, when readable.
    pub frames: Option<[usize; 2]>,
    pub tracks: Option<u64>,
    /// Whether the run finished (its trajectories exist).
    pub complete: bool,
}

/// The run folders under `runs_dir`, newest first (a missing folder gives none).
pub fn list_runs(runs_dir: &Path) -> Result<Vec<RunEntry>> {
    if !runs_dir.exists() {
        return Ok(Vec::new());
    }
    let entries =
        std::fs::read_dir(runs_dir).map_err(|source| crate::Error::Read { path: runs_dir.to_path_buf(), source })?;
    let mut runs = Vec::new();
    for entry in entries.flatten() {
        let mut dir = entry.path();
        if !dir.is_dir() {
            continue;
        }
        let mut id = entry.file_name().to_string_lossy().to_string();
        // A batch folder (`aviary batch` or the app's local batch): its stitched run.
        if dir.join("manifest.json").is_file() {
            dir = dir.join("stitched");
            id.push_str(" (stitched)");
            if !dir.is_dir() {
                continue;
            }
        }
        let layout = RunLayout::new(&dir);
        let summary: Option<serde_json::Value> =
            std::fs::read(&layout.summary).ok().and_then(|b| serde_json::from_slice(&b).ok());
        let frames = summary.as_ref().and_then(|s| {
            let f = s.get("frames")?.as_array()?;
            Some([f.first()?.as_u64()? as usize, f.get(1)?.as_u64()? as usize])
        });
        let tracks = summary.as_ref().and_then(|s| s.get("tracking")?.get("tracks")?.as_u64());
        runs.push(RunEntry { id, dir, frames, tracks, complete: layout.trajectories.exists() });
    }
    runs.sort_by(|a, b| b.id.cmp(&a.id));
    Ok(runs)
}

/// One track's points, in frame order.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSeries {
    pub track_id: u64,
    pub rows: Vec<TrajectoryRow>,
}

impl TrackSeries {
    pub fn first_frame(&self) -> i64 {
        self.rows.first().map(|r| r.frame).unwrap_or(0)
    }

    pub fn last_frame(&self) -> i64 {
        self.rows.last().map(|r| r.frame).unwrap_or(0)
    }

    /// The point at `frame`, if the track has one.
    pub fn at(&self, frame: i64) -> Option<&TrajectoryRow> {
        self.rows.binary_search_by_key(&frame, |r| r.frame).ok().map(|i| &self.rows[i])
    }
}

/// Groups trajectory rows by track (tracks by id, points by frame).
pub fn group_tracks(rows: &[TrajectoryRow]) -> Vec<TrackSeries> {
    let mut by_id: BTreeMap<u64, Vec<TrajectoryRow>> = BTreeMap::new();
    for r in rows {
        by_id.entry(r.track_id).or_default().push(r.clone());
    }
    by_id
        .into_iter()
        .map(|(track_id, mut rows)| {
            rows.sort_by_key(|r| r.frame);
            TrackSeries { track_id, rows }
        })
        .collect()
}

/// A finished run, read from its folder.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    pub layout: RunLayout,
    /// `trajectories.csv` as the engine wrote it.
    pub rows: Vec<TrajectoryRow>,
    /// Worst first (by review event, then score).
    pub candidates: Vec<IdSwitchCandidate>,
    /// The candidates' review events, worst first (what the review steps through).
    pub events: Vec<ReviewEvent>,
    /// `summary.json` (statistics of the run).
    pub summary: serde_json::Value,
    /// The identity corrections saved with the run (`corrections.json`).
    pub saved_corrections: Vec<Correction>,
    /// The review events marked reviewed, as saved with the run (`reviewed.json`).
    pub saved_reviewed: std::collections::BTreeSet<crate::track::corrections::ReviewedEvent>,
    /// The corrections `tracks` has applied.
    pub applied: Vec<Correction>,
    /// The trajectories by track, corrections applied.
    pub tracks: Vec<TrackSeries>,
    /// Keypoints and match fates per frame (`frame_stats.csv`; empty for a run without it,
    /// e.g. a stitched batch or a run of an older version).
    pub frame_stats: Vec<FrameStatsRow>,
    /// The project's ground truth (`gt_3d.csv`) over the run's frames, when it has one.
    pub ground_truth: Option<Arc<Vec<PointRecord>>>,
    /// The metrics of the trajectories with the corrections last evaluated.
    pub corrected_evaluation: Option<CorrectedEvaluation>,
    /// The corrections an evaluation was last asked for.
    corrected_asked: Option<Vec<Correction>>,
}

/// The metrics of a run's corrected trajectories against ground truth.
#[derive(Debug, Clone)]
pub struct CorrectedEvaluation {
    pub corrections: Vec<Correction>,
    /// The evaluation report as JSON (the paths of `summary.json`'s `evaluation`), or why it
    /// could not be computed.
    pub report: Result<serde_json::Value, String>,
}

/// What evaluating a run's corrected trajectories needs.
#[derive(Debug, Clone)]
pub struct CorrectedEvaluationRequest {
    pub run_dir: PathBuf,
    pub ground_truth: Arc<Vec<PointRecord>>,
    pub rows: Vec<TrajectoryRow>,
    pub corrections: Vec<Correction>,
    pub threshold_m: f64,
    pub fps: f64,
}

impl CorrectedEvaluationRequest {
    /// Scores the corrected trajectories (as the run scored its own).
    pub fn evaluate(&self) -> CorrectedEvaluation {
        let report = evaluate_corrected(&self.ground_truth, &self.rows, &self.corrections, self.threshold_m, self.fps);
        CorrectedEvaluation {
            corrections: self.corrections.clone(),
            report: serde_json::to_value(&report).map_err(|e| e.to_string()),
        }
    }
}

/// Matching distance of the run's own evaluation when its summary does not say, metres.
const DEFAULT_EVAL_THRESHOLD_M: f64 = 0.1;

impl LoadedRun {
    /// Shows the trajectories with these corrections (recomputed only when they changed).
    pub fn apply(&mut self, corrections: &[Correction]) {
        if self.applied != corrections {
            self.tracks = group_tracks(&apply_corrections(&self.rows, corrections));
            self.applied = corrections.to_vec();
        }
    }

    pub fn track(&self, track_id: u64) -> Option<&TrackSeries> {
        self.tracks.iter().find(|t| t.track_id == track_id)
    }

    /// The evaluation to ask for when the run has ground truth and these corrections were not
    /// evaluated yet (`None`: nothing new to evaluate).
    pub fn corrected_evaluation_request(&mut self, corrections: &[Correction]) -> Option<CorrectedEvaluationRequest> {
        let gt = self.ground_truth.clone()?;
        if corrections.is_empty() || self.corrected_asked.as_deref() == Some(corrections) {
            return None;
        }
        self.corrected_asked = Some(corrections.to_vec());
        let number = |path: &str| self.summary.pointer(path).and_then(serde_json::Value::as_f64);
        Some(CorrectedEvaluationRequest {
            run_dir: self.layout.dir.clone(),
            ground_truth: gt,
            rows: self.rows.clone(),
            corrections: corrections.to_vec(),
            threshold_m: number("/evaluation/threshold").unwrap_or(DEFAULT_EVAL_THRESHOLD_M),
            fps: number("/evaluation/fps").unwrap_or(30.0),
        })
    }

    /// Keeps an evaluation's answer when it is for the corrections last asked about.
    pub fn corrected_evaluated(&mut self, evaluation: CorrectedEvaluation) {
        if self.corrected_asked.as_ref() == Some(&evaluation.corrections) {
            self.corrected_evaluation = Some(evaluation);
        }
    }

    /// The corrected metrics, when they are for exactly these corrections.
    pub fn corrected_for(&self, corrections: &[Correction]) -> Option<&CorrectedEvaluation> {
        self.corrected_evaluation.as_ref().filter(|e| e.corrections == corrections)
    }

    pub fn id(&self) -> String {
        self.layout.dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default()
    }
}

/// Reads a run folder.
pub fn load_run(dir: &Path) -> Result<LoadedRun> {
    let layout = RunLayout::new(dir);
    let rows: Vec<TrajectoryRow> = crate::io::read_csv(&layout.trajectories)?;
    let mut candidates = if layout.id_switch_candidates.exists() {
        read_switch_candidates(&layout.id_switch_candidates)?
    } else {
        Vec::new()
    };
    crate::track::switches::sort_worst_first(&mut candidates);
    let events = crate::track::switches::review_events(&candidates);
    let summary = if layout.summary.exists() {
        crate::io::parse_json(&layout.summary, &crate::io::read_text(&layout.summary)?)?
    } else {
        serde_json::Value::Null
    };
    let saved_corrections = load_corrections(&corrections_path(&layout))?;
    let saved_reviewed = crate::track::corrections::load_reviewed(&crate::track::corrections::reviewed_path(&layout))?;
    let tracks = group_tracks(&apply_corrections(&rows, &saved_corrections));
    let frame_stats = if layout.frame_stats.exists() { crate::io::read_csv(&layout.frame_stats)? } else { Vec::new() };
    let ground_truth = ground_truth_of(dir, &summary)?.map(Arc::new);
    Ok(LoadedRun {
        layout,
        rows,
        candidates,
        events,
        summary,
        applied: saved_corrections.clone(),
        saved_corrections,
        saved_reviewed,
        tracks,
        frame_stats,
        ground_truth,
        corrected_evaluation: None,
        corrected_asked: None,
    })
}

/// The ground truth of the project holding the run folder `dir` (`PROJECT/gt_3d.csv`, as
/// `aviary synth` writes it), limited to the run's frames; `None` when the project has none.
fn ground_truth_of(dir: &Path, summary: &serde_json::Value) -> Result<Option<Vec<PointRecord>>> {
    let Some(root) = dir.ancestors().skip(1).find(|d| d.join(crate::project::PROJECT_FILE).is_file()) else {
        return Ok(None);
    };
    let path = root.join("gt_3d.csv");
    if !path.is_file() {
        return Ok(None);
    }
    let gt = crate::track::output::read_point_table(&path, "bird_id")?;
    let frames = summary
        .get("frames")
        .and_then(serde_json::Value::as_array)
        .and_then(|f| Some(f.first()?.as_i64()?..f.get(1)?.as_i64()?));
    Ok(Some(match frames {
        Some(range) => gt.into_iter().filter(|r| range.contains(&r.frame)).collect(),
        None => gt,
    }))
}

/// A run started from the app.
#[derive(Debug, Clone, Default)]
pub enum RunStatus {
    #[default]
    Idle,
    Running {
        frames_done: usize,
        frames_total: usize,
        /// In the identity vote's passes: passes finished, passes.
        vote_passes: Option<(usize, usize)>,
        started: std::time::Instant,
        cancel: Arc<AtomicBool>,
    },
    /// Finished: the run folder (its results load next).
    Finished(PathBuf),
    Cancelled,
    Failed(String),
}

impl RunStatus {
    pub fn is_running(&self) -> bool {
        matches!(self, RunStatus::Running { .. })
    }

    /// Seconds left, from the mean time per frame so far.
    pub fn eta_secs(&self) -> Option<f64> {
        match self {
            RunStatus::Running { frames_done, frames_total, started, .. } if *frames_done > 0 => {
                let per_frame = started.elapsed().as_secs_f64() / *frames_done as f64;
                Some(per_frame * frames_total.saturating_sub(*frames_done) as f64)
            }
            _ => None,
        }
    }
}

/// A detection started from the Run panel (boxes for cameras that have none).
#[derive(Debug, Clone, Default)]
pub enum DetectStatus {
    #[default]
    Idle,
    Running {
        /// The camera being detected now and the cameras asked for.
        camera: String,
        cameras: Vec<String>,
        frames_done: usize,
        frames_total: usize,
        cancel: Arc<AtomicBool>,
    },
    /// Finished: what each camera's detection did.
    Finished(Vec<crate::detect::CameraDetectionSummary>),
    /// Cancelled: the cameras it was asked for (their detection can go on).
    Cancelled(Vec<String>),
    Failed(String),
}

impl DetectStatus {
    pub fn is_running(&self) -> bool {
        matches!(self, DetectStatus::Running { .. })
    }
}
